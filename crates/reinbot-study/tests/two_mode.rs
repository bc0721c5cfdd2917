//! Return conditioning, tested where it must matter: from the same kind of start and with the
//! same instructions, 12 demonstrations open the drawer and 20 run the closing motion, which
//! achieves nothing (the `two_mode` recipe). Imitation (GR-1) learns the mixture, so it runs the
//! closing motion in most episodes. ReinboT whose action decoder reads the return (`value`
//! conditioning: the true return in training, its own upper-expectile prediction when acting)
//! must pick the motion that succeeds.

use std::path::Path;

use reinbot_core::{Preset, RewardMode, Variant};
use reinbot_study::{Row, Study, StudyConfig, run_seeded_study, run_study};

fn config() -> StudyConfig {
    StudyConfig {
        recipe: reinbot_data::collect::BuiltInRecipe::TwoMode.into(),
        preset: Preset::Tiny,
        // At 1,500 steps value conditioning opened the drawer in every episode on 8 of 9 seeds
        // and in 70% on seed 1; at 3,000 on all nine (`reinbot-lab run two_mode --steps`).
        pretrain_steps: 3000,
        finetune_steps: 0,
        batch: 16,
        chains: 40,
        chain_len: 1,
        envs: 10,
        cameras: reinbot_core::CameraChoice::NoVision,
        gifs: 0,
        rewards: reinbot_reward::reward::RewardConfig::default(),
        ..StudyConfig::default()
    }
}

/// The last validation R² of the RTG head that a run wrote to its `metrics.jsonl`.
fn held_out_r2(run: &Path) -> f64 {
    let text = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    text.lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["kind"] == "val")
        .filter_map(|v| v["loss"]["rtg_r2"].as_f64())
        .next_back()
        .expect("validation lines with rtg_r2")
}

#[test]
fn value_conditioning_picks_the_succeeding_mode_where_imitation_cannot() {
    let tmp = tempfile::tempdir().unwrap();
    let names = [
        "GR-1 (all data)",
        "ReinboT (sparse, hidden)",
        "ReinboT (sparse, value)",
    ];
    let rows: Vec<Row> = Study::load("two_mode")
        .unwrap()
        .rows
        .into_iter()
        .filter(|r| names.contains(&r.name.as_str()))
        .collect();
    assert_eq!(rows.len(), names.len());
    let outcome =
        run_seeded_study("two-mode test", &rows, &config(), &[0, 1, 2], tmp.path()).unwrap();
    eprintln!("{}", outcome.markdown);
    let row = |name: &str| {
        let row = outcome.rows.iter().find(|r| r.name == name).unwrap();
        assert_eq!(row.pooled.chains, 120);
        (row.pooled.avg_seq_len, row.per_seed.clone())
    };
    let ((gr1, gr1_seeds), (hidden, _), (value, value_seeds)) =
        (row(names[0]), row(names[1]), row(names[2]));
    // Every row is compared with GR-1 seed by seed, in the table and in table.json.
    assert_eq!(outcome.baseline, names[0]);
    let versus = outcome.rows[2]
        .versus_baseline
        .expect("a difference per non-baseline row");
    let by_seed: Vec<f64> = value_seeds
        .iter()
        .zip(&gr1_seeds)
        .map(|(v, g)| v - g)
        .collect();
    assert!((versus.mean - by_seed.iter().sum::<f64>() / 3.0).abs() < 1e-12);
    assert_eq!(versus.ahead, by_seed.iter().filter(|d| **d > 0.0).count());
    assert!(outcome.rows[0].versus_baseline.is_none());
    assert!(outcome.markdown.contains("Δ vs GR-1 (all data)"));
    // The paper's `hidden` conditioning is reported, not asserted: its decoder reads a function
    // of the observation only, so which motion it settles on moves from seed to seed as GR-1's
    // does (here: 0.20 / 0.17 / 0.75 on seeds 0-2 against GR-1's 0.20 / 0.70 / 0.45).
    eprintln!(
        "success over 3 × 40 episodes: GR-1 {gr1:.3} {gr1_seeds:?}, hidden {hidden:.3}, \
         value {value:.3} {value_seeds:?}"
    );
    // Value conditioning opens the drawer under every seed ...
    assert!(
        value_seeds.iter().all(|&v| v >= 0.9),
        "value conditioning per seed: {value_seeds:?}"
    );
    // ... and over the same 120 seeded episodes at least 30 points more often than imitation.
    assert!(
        value - gr1 >= 0.3,
        "value {value:.3} against GR-1 {gr1:.3} (per seed {gr1_seeds:?})"
    );

    // The RTG head is a function of the observation: at m = 0.5 (the conditional mean) its
    // prediction on held-out windows explains at least half the variance of the return.
    let mean = Row::new("ReinboT m = 0.5", Variant::Reinbot, RewardMode::DenseFull)
        .with(|t| t.expectile = Some(0.5));
    let seed0 = tmp.path().join("seed-0");
    run_study("two-mode R²", &[mean], &config(), &seed0).unwrap();
    let r2 = held_out_r2(&seed0.join("reinbot-m-0-5/pretrain"));
    eprintln!("held-out R² of the RTG head at m = 0.5: {r2:.3}");
    assert!(r2 >= 0.5, "R² {r2:.3}");
}

//! Advantage weighting, tested where it must matter: in the `detours` recipe most demos of
//! opening the drawer back away before most of their moves and then come back, so from the
//! same states the data hold both the move and the step away from it, within the same episodes,
//! and every demo succeeds. With the study's time to act, imitation (GR-1) copies the dawdling
//! and often runs out of time, where GR-1 on the clean demos alone does not; ReinboT whose
//! action loss weighs each step by exp(β·(g − ĝ)) against its own RTG head, under the study's
//! discounted return, must keep the moves and drop the detours. The row is the one with value
//! conditioning, which opened the drawer in every episode of seeds 0–9 (without it: 0.84,
//! 0.40 on its worst seed; docs/STUDIES.md).

use reinbot_core::Preset;
use reinbot_reward::reward::RewardConfig;
use reinbot_study::{Row, Study, StudyConfig, run_seeded_study};

/// The study's data, episode length and rewards at the two-mode test's size.
fn config(study: &Study) -> StudyConfig {
    StudyConfig {
        recipe: reinbot_data::collect::BuiltInRecipe::Detours.into(),
        preset: Preset::Tiny,
        pretrain_steps: 3000,
        finetune_steps: 0,
        batch: 16,
        chains: 40,
        ep_len: study.ep_len.expect("the study sets its episode length"),
        chain_len: 1,
        envs: 10,
        cameras: reinbot_core::CameraChoice::NoVision,
        gifs: 0,
        rewards: RewardConfig::preset(study.rewards.expect("the study sets its rewards")),
        ..StudyConfig::default()
    }
}

#[test]
fn advantage_weighting_keeps_the_moves_that_imitation_averages_with_detours() {
    let tmp = tempfile::tempdir().unwrap();
    let names = [
        "GR-1 (clean demos)",
        "GR-1 (all data)",
        "ReinboT (dense, full, value, advantage)",
    ];
    let study = Study::load("detours").unwrap();
    let cfg = config(&study);
    let rows: Vec<Row> = study
        .rows
        .into_iter()
        .filter(|r| names.contains(&r.name.as_str()))
        .collect();
    assert_eq!(rows.len(), names.len());
    let outcome = run_seeded_study("detours test", &rows, &cfg, &[0, 1, 2], tmp.path()).unwrap();
    eprintln!("{}", outcome.markdown);
    let row = |name: &str| {
        let row = outcome.rows.iter().find(|r| r.name == name).unwrap();
        assert_eq!(row.pooled.chains, 120);
        let steps = row.pooled.env_steps as f64 / 120.0;
        (row.pooled.avg_seq_len, row.per_seed.clone(), steps)
    };
    let (clean, clean_seeds, clean_steps) = row(names[0]);
    let (gr1, gr1_seeds, gr1_steps) = row(names[1]);
    let (advantage, advantage_seeds, advantage_steps) = row(names[2]);
    eprintln!(
        "success (steps per episode) over 3 × 40 episodes: GR-1 clean {clean:.3} \
         {clean_seeds:?} ({clean_steps:.1}), GR-1 all {gr1:.3} {gr1_seeds:?} ({gr1_steps:.1}), \
         ReinboT + advantage {advantage:.3} {advantage_seeds:?} ({advantage_steps:.1})"
    );
    // The detours cost imitation at least 30% of what the clean demos give it ...
    assert!(
        gr1 <= 0.7 * clean,
        "GR-1 on all data {gr1:.3} against {clean:.3} on the clean demos"
    );
    // ... and the advantage-weighted loss opens the drawer in 90% of every seed's episodes,
    assert!(
        advantage_seeds.iter().all(|&s| s >= 0.9),
        "ReinboT + advantage per seed: {advantage_seeds:?}"
    );
    // ... taking fewer steps to do it than imitation of the same data.
    assert!(
        advantage_steps < gr1_steps,
        "steps per episode: ReinboT + advantage {advantage_steps:.1}, GR-1 {gr1_steps:.1}"
    );
}

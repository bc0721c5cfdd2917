//! The main job through the library at tiny size: a two-row study collects and rewards its
//! dataset, trains ReinboT and GR-1, evaluates both and writes its table; a second run reuses
//! the dataset and the trained rows.

use reinbot_core::{ChunkExecution, Preset};
use reinbot_study::{Study, StudyConfig, run_study};

#[test]
fn a_two_row_study_trains_evaluates_and_writes_its_table() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("study");
    let cfg = StudyConfig {
        recipe: reinbot_data::collect::BuiltInRecipe::Tiny.into(),
        preset: Preset::Tiny,
        pretrain_steps: 6,
        finetune_steps: 3,
        batch: 4,
        chains: 3,
        ep_len: 20,
        // The tiny recipe's three tasks make no chain of five.
        chain_len: 1,
        envs: 3,
        execution: ChunkExecution::Ensemble,
        cameras: reinbot_core::CameraChoice::NoVision,
        gifs: 1,
        ..StudyConfig::default()
    };
    let rows = Study::load("demo").unwrap().rows;
    let outcome = run_study("test study", &rows, &cfg, &out).unwrap();
    let names: Vec<&str> = outcome.rows.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["ReinboT (dense, full)", "GR-1 (all data)"]);
    for (_, r) in &outcome.rows {
        assert_eq!(r.chains, 3);
        assert!((0.0..=5.0).contains(&r.avg_seq_len));
    }
    // ReinboT predicts a return at every planning step; GR-1 has no RTG head.
    assert!(!outcome.rows[0].1.predicted_rtg.is_empty());
    assert!(outcome.rows[1].1.predicted_rtg.is_empty());
    assert!(
        outcome.markdown.contains("| ReinboT (dense, full) |"),
        "{}",
        outcome.markdown
    );
    for f in [
        "table.md",
        "table.json",
        "data/meta/reinbot_reward.json",
        "reinbot-dense-full/results.json",
        "reinbot-dense-full/rtg_predicted_vs_data.png",
        "reinbot-dense-full/finetune/model/model.safetensors",
        "gr-1-all-data/pretrain/model/model.safetensors",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    assert_eq!(json["preset"], "tiny");
    assert_eq!(json["execution"], "ensemble");
    assert_eq!(json["rows"].as_array().unwrap().len(), 2);

    // Run again: the dataset and the models are reused, so the results are the same.
    let weights = out.join("gr-1-all-data/finetune/model/model.safetensors");
    let before = std::fs::metadata(&weights).unwrap().modified().unwrap();
    let again = run_study("test study", &rows[1..], &cfg, &out).unwrap();
    assert_eq!(
        std::fs::metadata(&weights).unwrap().modified().unwrap(),
        before
    );
    assert_eq!(again.rows[0].1.avg_seq_len, outcome.rows[1].1.avg_seq_len);
    assert_eq!(again.rows[0].1.chain_sr, outcome.rows[1].1.chain_sr);
}

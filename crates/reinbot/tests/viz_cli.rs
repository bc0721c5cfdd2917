//! `reinbot viz` and `reinbot eval --rrd` (built with `--features rerun`, as the README's test
//! command builds the CLI), their recordings read back by rerun-sdk 0.36.3 itself.
#![cfg(feature = "rerun")]

use std::path::Path;
use std::process::Command;

mod common;

use burn::prelude::*;
use reinbot_model::{ModelConfig, checkpoint};

fn reinbot(args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_reinbot"))
        .args(args)
        .output()
        .expect("run reinbot");
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// What rerun-sdk finds in an .rrd file (clients/rerun/check_rrd.py).
fn read_back(rrd: &Path) -> serde_json::Value {
    let python = common::python_venv("rerun-venv", &["rerun-sdk==0.36.3"]);
    let out = Command::new(python)
        .arg(common::repo().join("clients/rerun/check_rrd.py"))
        .arg(rrd)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn viz_records_a_rewarded_episode_for_the_viewer() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    let ds_s = ds.to_str().unwrap();
    reinbot(&["collect", "--recipe", "tiny", "--out", ds_s]);
    reinbot(&["reward", ds_s, "--workers", "1"]);
    let rrd = dir.path().join("ep.rrd");
    let out = reinbot(&[
        "viz",
        ds_s,
        "--episode",
        "1",
        "--out",
        rrd.to_str().unwrap(),
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let frames = summary["frames"].as_u64().unwrap();
    assert!(frames > 10);
    let got = read_back(&rrd);
    for entity in [
        "/cameras/static",
        "/cameras/gripper",
        "/observation/state",
        "/action",
        "/reward/components",
        "/rtg/dense_full",
    ] {
        assert_eq!(
            got["frame_rows"][entity], frames,
            "{entity}: {}",
            got["frame_rows"]
        );
    }
    assert!(got["frame_rows"]["/subgoals/detected"].as_u64().unwrap() >= 1);
}

#[test]
fn eval_rrd_records_the_first_chains_with_the_policys_predictions() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model");
    let cfg = ModelConfig::for_preset(reinbot_model::Preset::Tiny);
    let net = cfg.init(&Device::flex()).unwrap();
    let processor = cfg.identity_processor();
    checkpoint::save(
        &net,
        &serde_json::to_value(&processor).unwrap(),
        &[],
        &model,
    )
    .unwrap();
    let rrd = dir.path().join("rrd");
    let ep_len = 12;
    reinbot(&[
        "eval",
        "--checkpoint",
        model.to_str().unwrap(),
        "--chains",
        "2",
        "--envs",
        "2",
        "--ep-len",
        &ep_len.to_string(),
        "--gifs",
        "0",
        "--rrd",
        rrd.to_str().unwrap(),
        "--rrd-chains",
        "1",
        "--out",
        dir.path().join("eval").to_str().unwrap(),
    ]);
    assert!(!rrd.join("chain_001.rrd").exists());
    let got = read_back(&rrd.join("chain_000.rrd"));
    // An untrained policy fails its first subtask: ep_len steps, one outcome.
    for entity in [
        "/cameras/static",
        "/observation/state",
        "/action",
        "/policy/rtg",
        "/policy/action_chunk",
    ] {
        assert_eq!(
            got["frame_rows"][entity], ep_len,
            "{entity}: {}",
            got["frame_rows"]
        );
    }
    assert_eq!(got["frame_rows"]["/subtasks"], 1);
}

//! A recording of a rewarded episode, as `reinbot viz` writes it, read back by the rerun SDK
//! itself (rerun-sdk 0.36.3 from PyPI, installed into target/rerun-venv on first use).

use std::path::{Path, PathBuf};
use std::process::Command;

use reinbot_core::{Image, columns};
use reinbot_data::lerobot::{DatasetWriter, WriterOptions};
use reinbot_data::{Column, Episode, EpisodeMeta, LeRobotDataset, Source};
use reinbot_viz::{RERUN_SDK_VERSION, Sink, record_dataset_episode};
use serde_json::Value;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `target/rerun-venv/bin/python`, made on first use (the CLI tests share it: the same
/// marker says it is complete).
fn rerun_python() -> PathBuf {
    let venv = repo().join("target/rerun-venv");
    let python = venv.join("bin/python");
    let done = venv.join(".installed");
    if !done.exists() {
        let _ = std::fs::remove_dir_all(&venv);
        let ok = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .expect("python3")
            .success();
        assert!(ok, "python3 -m venv {} failed", venv.display());
        let pin = format!("rerun-sdk=={RERUN_SDK_VERSION}");
        let ok = Command::new(venv.join("bin/pip"))
            .args(["install", "--quiet", &pin])
            .status()
            .expect("pip")
            .success();
        assert!(ok, "pip install {pin} failed");
        std::fs::write(&done, &pin).expect("venv marker");
    }
    python
}

fn episode(i: usize, len: usize) -> Episode {
    let meta = EpisodeMeta {
        source: Source::Expert,
        sim_task: "open_drawer".into(),
        noise: 0.0,
        success: true,
        subgoals: vec![3, len as u32 - 1],
        scene: reinbot_core::SceneName::B,
    };
    let mut ep = Episode::new("open the drawer", meta);
    let ramp = |dim: usize| Column::F32 {
        dim,
        values: (0..len * dim).map(|j| (j + i) as f32 * 0.1).collect(),
    };
    ep.columns.insert(columns::STATE.into(), ramp(12));
    ep.columns.insert(columns::ACTION.into(), ramp(5));
    ep.columns.insert(columns::COMPONENTS.into(), ramp(4));
    ep.columns.insert(columns::RTG.into(), ramp(5));
    ep.columns.insert(
        columns::IS_SUBGOAL.into(),
        Column::Bool((0..len).map(|t| t == 2 || t == len - 1).collect()),
    );
    ep.columns.insert(
        columns::SUCCESS.into(),
        Column::Bool((0..len).map(|t| t == len - 1).collect()),
    );
    for (key, w, h) in [
        (columns::STATIC_CAMERA, 12, 8),
        (columns::GRIPPER_CAMERA, 6, 4),
    ] {
        let frames = (0..len)
            .map(|t| Image {
                width: w,
                height: h,
                data: vec![(t * 10) as u8; (w * h * 3) as usize],
            })
            .collect();
        ep.images.insert(key.into(), frames);
    }
    ep
}

#[test]
fn the_rerun_sdk_reads_every_stream_of_a_recorded_episode() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let mut w = DatasetWriter::create(&root, WriterOptions::default()).unwrap();
    for (i, len) in [(0, 5), (1, 9)] {
        w.add(&episode(i, len)).unwrap();
    }
    w.finish().unwrap();
    let ds = LeRobotDataset::open(&root).unwrap();
    let rrd = dir.path().join("episode.rrd");
    let summary = record_dataset_episode(&ds, 1, &Sink::File(rrd.clone())).unwrap();
    assert_eq!(summary.frames, 9);

    let out = Command::new(rerun_python())
        .arg(repo().join("clients/rerun/check_rrd.py"))
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(got["rerun_sdk"], RERUN_SDK_VERSION);
    assert_eq!(got["recordings"], 1);
    assert_eq!(got["application_id"], serde_json::json!(["reinbot"]));
    let rows = |entity: &str| got["frame_rows"][entity].as_u64().unwrap_or(0);
    for entity in [
        "/cameras/static",
        "/cameras/gripper",
        "/observation/state",
        "/action",
        "/reward/components",
        "/reward/is_subgoal",
        "/rtg/dense_full",
        "/next/success",
    ] {
        assert_eq!(rows(entity), 9, "{entity}: {}", got["frame_rows"]);
    }
    // One marker per detected sub-goal (steps 2 and 8), one per recorded one (3 and 8).
    assert_eq!(rows("/subgoals/detected"), 2);
    assert_eq!(rows("/subgoals/recorded"), 2);
    let statics: Vec<&str> = got["static"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for entity in ["/instruction", "/observation/state", "/rtg/dense_full"] {
        assert!(
            statics.contains(&entity),
            "{entity} not static: {statics:?}"
        );
    }
    // What the summary says was logged is what the file holds.
    for entity in &summary.entities {
        let path = format!("/{entity}");
        assert!(
            rows(&path) > 0 || statics.contains(&path.as_str()),
            "{path} is not in the file"
        );
    }
}

#[test]
fn an_episode_past_the_end_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    let mut w = DatasetWriter::create(&root, WriterOptions::default()).unwrap();
    w.add(&episode(0, 4)).unwrap();
    w.finish().unwrap();
    let ds = LeRobotDataset::open(&root).unwrap();
    let rrd = dir.path().join("x.rrd");
    let err = record_dataset_episode(&ds, 3, &Sink::File(rrd.clone()))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("episode 3") && err.contains("has 1 episodes"),
        "{err}"
    );
    assert!(!rrd.exists());
}

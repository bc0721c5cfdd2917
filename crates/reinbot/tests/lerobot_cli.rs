//! A dataset written by lerobot 0.6.1 itself (PyPI `lerobot[dataset]`, installed into
//! target/lerobot-venv on first use) for a robot unlike the simulator: a 39-value state with
//! the gripper opening in [0, 1], actions `[dx, dy, dz, grip]` with a continuous grip where
//! +1 closes, one 84×84 AV1 video camera named `corner`. inspect → reward → train (tiny, with
//! the camera) → serve → the real openpi client sends native observations and gets actions in
//! the data's units.

mod common;

use std::process::Command;

use common::{ok, reinbot, text};

#[test]
fn a_lerobot_written_dataset_trains_serves_and_acts_in_its_own_conventions() {
    if !common::have_or_skip("ffmpeg", reinbot_data::video::ffmpeg_available()) {
        return;
    }
    let lerobot = common::python312_venv("lerobot-venv", &["lerobot[dataset]==0.6.1"]);
    let openpi = common::python_venv(
        "openpi-venv",
        &["openpi-client==0.1.2", "typing_extensions"],
    );
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let data_s = data.to_str().unwrap();
    ok(
        Command::new(&lerobot)
            .arg(common::repo().join("clients/lerobot/write_robot_dataset.py"))
            .arg(&data)
            .output()
            .unwrap(),
        "lerobot writes the dataset",
    );

    let shown = text(&ok(reinbot(&["dataset", "inspect", data_s]), "inspect"));
    for want in [
        "observation.images.corner        video    [84, 84, 3]",
        "av1 video",
        "gripper.state.index = 3",
        "gripper.action.kind = continuous",
        "gripper.action.open = -1 (closed = 0.7)",
        "subgoal_joints = [0, 3]",
    ] {
        assert!(shown.contains(want), "`{want}` not in\n{shown}");
    }
    ok(reinbot(&["reward", data_s]), "reward");
    let run = tmp.path().join("run");
    ok(
        reinbot(&[
            "train",
            "--dataset",
            data_s,
            "--preset",
            "tiny",
            "--out",
            run.to_str().unwrap(),
            "--steps",
            "30",
            "--batch",
            "8",
            "--cameras",
            "corner",
        ]),
        "train",
    );

    let (mut server, port, _stderr) = common::serve(&run);
    let out = Command::new(&openpi)
        .arg(common::repo().join("clients/openpi_check.py"))
        .args(["--port", &port, "--requests", "3", "--image-size", "84,84"])
        .output()
        .unwrap();
    server.kill().unwrap();
    let _ = server.wait();
    let out = ok(out, "openpi client");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let meta = &v["metadata"];
    assert_eq!(meta["state_dim"], 39, "{meta}");
    assert_eq!(meta["action_dim"], 4, "{meta}");
    assert_eq!(meta["gripper"]["action_open"], -1.0, "{meta}");
    assert_eq!(meta["gripper"]["kind"], "continuous", "{meta}");
    for row in v["last_actions"].as_array().unwrap() {
        let grip = row[3].as_f64().unwrap();
        assert!(
            (-1.0..=0.7 + 1e-6).contains(&grip),
            "grip outside the data's range: {row}"
        );
    }
}

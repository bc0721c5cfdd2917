//! Native Meta-World with a camera, learnt: the bridge records Meta-World's scripted experts
//! (clean and sloppy) in Meta-World's own conventions, through lerobot 0.6.1's writer, with the
//! `corner` camera as AV1 video; reinbot rewards it and trains a tiny ReinboT on state, camera
//! and language; `reinbot serve` serves it and the bridge drives Meta-World on held-out object
//! placements with native observations and actions, nothing converted; the served policy's own
//! rollouts then join biased expert demos as mixed-quality data. The real `metaworld`,
//! `lerobot` and `openpi-client` come from PyPI (venvs under target/ on first use).

mod common;

use std::path::PathBuf;
use std::process::Command;

use common::{ok, reinbot, text};

/// Clean and noisy demonstrations per task: `EPISODES` at each noise level.
const EPISODES: &str = "12";
const NOISE: &str = "0,0.1";
const STEPS: &str = "3000";
const EVAL_EPISODES: &str = "10";

fn metaworld_python() -> PathBuf {
    let requirements = common::repo().join("clients/metaworld/requirements.txt");
    common::python_venv("metaworld-venv", &["-r", requirements.to_str().unwrap()])
}

/// Whether MuJoCo can render offscreen through EGL here (Mesa's libEGL and its software
/// rasteriser where there is no GPU).
fn egl_renders(python: &std::path::Path) -> bool {
    Command::new(python)
        .env("MUJOCO_GL", "egl")
        .args([
            "-c",
            "import mujoco; c = mujoco.GLContext(8, 8); c.make_current(); c.free()",
        ])
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn native_metaworld_with_a_camera_learns_on_held_out_placements() {
    if !common::have_or_skip("ffmpeg", reinbot_data::video::ffmpeg_available()) {
        return;
    }
    let python = metaworld_python();
    if !common::have_or_skip("EGL (libegl1, libegl-mesa0)", egl_renders(&python)) {
        return;
    }
    let lerobot = common::python312_venv("lerobot-venv", &["lerobot[dataset]==0.6.1"]);
    let bridge = common::repo().join("clients/metaworld/bridge.py");
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let data_s = data.to_str().unwrap();
    let collect = ok(
        Command::new(&python)
            .arg(&bridge)
            .args(["collect", "--out", data_s, "--writer-python"])
            .arg(&lerobot)
            .args(["--episodes", EPISODES, "--noise", NOISE, "--seed", "1"])
            .output()
            .unwrap(),
        "bridge collect",
    );
    assert!(text(&collect).contains("wrote"), "{}", text(&collect));

    // What lerobot wrote is read in Meta-World's conventions: the grip command's +1 closes.
    let shown = text(&ok(reinbot(&["dataset", "inspect", data_s]), "inspect"));
    for want in [
        "observation.images.corner        video    [84, 84, 3]",
        "gripper.state.index = 3  (the state value named `gripper_opening`)",
        "gripper.action.kind = continuous",
        "(closed = 1)",
        "subgoal_joints = [0, 3]",
    ] {
        assert!(shown.contains(want), "`{want}` not in\n{shown}");
    }
    let reward_toml = common::repo().join("clients/metaworld/reward.toml");
    ok(
        reinbot(&["reward", data_s, "--config", reward_toml.to_str().unwrap()]),
        "reward",
    );

    let run = tmp.path().join("run");
    let train = [
        "train",
        "--dataset",
        data_s,
        "--preset",
        "tiny",
        "--out",
        run.to_str().unwrap(),
        "--steps",
        STEPS,
        "--batch",
        "16",
        "--seed",
        "1",
    ];
    let dry = text(&ok(
        reinbot(&[&train[..], &["--dry-run"]].concat()),
        "train --dry-run",
    ));
    assert!(
        dry.contains("[[model.cameras]]\nkey = \"observation.images.corner\""),
        "the camera is not in use:\n{dry}"
    );
    ok(reinbot(&train), "train");

    let (mut server, port, _stderr) = common::serve(&run);
    let report = tmp.path().join("report.json");
    let eval = Command::new(&python)
        .arg(&bridge)
        .args(["evaluate", "--port", &port, "--episodes", EVAL_EPISODES])
        .args(["--seed", "1", "--out"])
        .arg(&report)
        .output()
        .unwrap();
    // Mixed-quality data from the same bridge: a clean and a biased expert demo, and the served
    // policy's own rollouts (the paper's failure data), each labelled with where it came from.
    let mixed = tmp.path().join("mixed");
    let mixed_collect = Command::new(&python)
        .arg(&bridge)
        .args([
            "collect",
            "--out",
            mixed.to_str().unwrap(),
            "--writer-python",
        ])
        .arg(&lerobot)
        .args(["--tasks", "reach-v3", "--episodes", "1", "--noise", "0"])
        .args([
            "--bias",
            "0.6",
            "--policy-port",
            &port,
            "--policy-episodes",
            "2",
        ])
        .args(["--seed", "1"])
        .output()
        .unwrap();
    server.kill().unwrap();
    let _ = server.wait();
    ok(eval, "bridge evaluate");
    ok(mixed_collect, "bridge collect --bias --policy-port");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(mixed.join("meta/reinbot.json")).unwrap())
            .unwrap();
    let sources: Vec<&str> = meta["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["source"].as_str().unwrap())
        .collect();
    assert_eq!(sources[0], "expert", "{meta}");
    assert!(["noisy", "failed"].contains(&sources[1]), "{meta}");
    assert_eq!(sources[2..], ["rollout", "rollout"], "{meta}");
    let summary = text(&ok(
        reinbot(&[
            "reward",
            mixed.to_str().unwrap(),
            "--config",
            reward_toml.to_str().unwrap(),
            "--summary",
        ]),
        "reward the mixed data",
    ));
    assert!(
        summary
            .lines()
            .any(|l| l.starts_with("dense") && l.contains("rollout")),
        "no rollout returns in\n{summary}"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let tasks = r["tasks"].as_object().unwrap();
    assert_eq!(tasks.len(), 3, "{r}");
    for (name, t) in tasks {
        eprintln!(
            "{name}: {}/{} on held-out placements",
            t["successes"], t["episodes"]
        );
    }
    let mean = r["mean_success_rate"].as_f64().unwrap();
    assert!(mean >= 0.6, "mean success {mean} below 0.6: {r}");
}

//! The Meta-World round trip at small size, with the real `metaworld` and `openpi-client` from
//! PyPI (installed into target/metaworld-venv on first use): the bridge collects a mixed-quality
//! state-only LeRobot v3 dataset, reinbot rewards it and trains a tiny ReinboT on it, `reinbot
//! serve` serves it and the bridge evaluates it on held-out object placements.

mod common;

use std::path::PathBuf;
use std::process::Command;

use common::{ok, reinbot};

fn metaworld_python() -> PathBuf {
    let requirements = common::repo().join("clients/metaworld/requirements.txt");
    common::python_venv("metaworld-venv", &["-r", requirements.to_str().unwrap()])
}

#[test]
fn collect_reward_train_serve_and_evaluate_on_metaworld() {
    let python = metaworld_python();
    let bridge = common::repo().join("clients/metaworld/bridge.py");
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let data_s = data.to_str().unwrap();
    let collect = ok(
        Command::new(&python)
            .arg(&bridge)
            .args(["collect", "--out", data_s, "--episodes", "4"])
            .args(["--noise", "0,0.3", "--seed", "1"])
            .output()
            .unwrap(),
        "bridge collect",
    );
    assert!(String::from_utf8_lossy(&collect.stdout).contains("wrote"));

    // reinbot reads the bridge's LeRobot v3 dataset as it is.
    let info = ok(
        reinbot(&["dataset", "info", data_s, "--json"]),
        "dataset info",
    );
    let info: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(info["episodes"], 24, "{info}");

    let reward_toml = common::repo().join("clients/metaworld/reward.toml");
    ok(
        reinbot(&["reward", data_s, "--config", reward_toml.to_str().unwrap()]),
        "reward",
    );
    // The network fits the data: no cameras, the gripper found by its name (not `prev_gripper`).
    let run = tmp.path().join("run");
    let run_s = run.to_str().unwrap();
    let train = [
        "train",
        "--dataset",
        data_s,
        "--preset",
        "tiny",
        "--out",
        run_s,
    ];
    let dry = ok(
        reinbot(
            &[
                &train[..],
                &["--steps", "1500", "--batch", "16", "--dry-run"],
            ]
            .concat(),
        ),
        "train --dry-run",
    );
    let dry = String::from_utf8_lossy(&dry.stdout);
    for line in ["cameras = []", "[embodiment.gripper.state]\nindex = 3"] {
        assert!(dry.contains(line), "{line} not in\n{dry}");
    }
    ok(
        reinbot(&[&train[..], &["--steps", "1500", "--batch", "16"]].concat()),
        "train",
    );

    let (mut server, port, _stderr) = common::serve(&run);
    let report = tmp.path().join("report.json");
    let eval = Command::new(&python)
        .arg(&bridge)
        .args([
            "evaluate",
            "--port",
            &port,
            "--episodes",
            "5",
            "--seed",
            "1",
        ])
        .arg("--out")
        .arg(&report)
        .output()
        .unwrap();
    server.kill().unwrap();
    let _ = server.wait();
    ok(eval, "bridge evaluate");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let tasks = r["tasks"].as_object().unwrap();
    assert_eq!(tasks.len(), 3, "{r}");
    for (name, t) in tasks {
        assert_eq!(t["episodes"], 5, "{name}: {t}");
        let rate = t["success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate), "{name}: {t}");
    }
    // Pressing the button is the easiest of the three; the trained policy does it (a
    // network that learned nothing does not reach the button).
    assert!(
        r["tasks"]["button-press-v3"]["successes"].as_u64().unwrap() >= 1,
        "{r}"
    );
}

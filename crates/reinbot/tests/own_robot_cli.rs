//! A robot unlike the simulator, end to end: a 39-value state with the gripper opening in
//! [0, 1], actions `[dx, dy, dz, grip]` with a continuous grip where +1 closes, and one 84×84
//! camera named `corner`. inspect → reward → train (tiny, with the camera) → act on native
//! observations; and the errors where the data cannot tell.

mod common;

use std::path::Path;
use std::process::Command;

use common::reinbot;

use reinbot_core::columns::{ACTION, DONE, STATE, SUCCESS};
use reinbot_data::lerobot::{DatasetWriter, WriterOptions};
use reinbot_data::{Column, Episode, EpisodeMeta};

const CAMERA: &str = "observation.images.corner";

/// What `what` printed, after asserting that it succeeded.
fn ok(out: std::process::Output, what: &str) -> String {
    common::text(&common::ok(out, what))
}

/// Episodes of a Meta-World-like robot: the grip command moves the gripper opening the
/// other way (+1 closes), the camera shows a square where the hand is.
fn write_dataset(dir: &Path, state_names: serde_json::Value, action_names: serde_json::Value) {
    write_dataset_at(dir, state_names, action_names, 20);
}

/// [`write_dataset`] recorded at `fps` frames per second.
fn write_dataset_at(
    dir: &Path,
    state_names: serde_json::Value,
    action_names: serde_json::Value,
    fps: u32,
) {
    let opts = WriterOptions {
        fps,
        robot_type: "metaworld_like".into(),
        feature_names: [
            (STATE.to_string(), state_names),
            (ACTION.to_string(), action_names),
        ]
        .into(),
        ..Default::default()
    };
    let mut w = DatasetWriter::create(dir, opts).unwrap();
    for e in 0..6 {
        let n = 24;
        let (mut state, mut action, mut frames) = (Vec::new(), Vec::new(), Vec::new());
        let mut hand = [0.1 * e as f32, 0.0, 0.2];
        let mut opening = 1.0f32;
        for t in 0..n {
            let grip = if t < n / 2 {
                -1.0
            } else {
                0.7 - 0.05 * e as f32
            };
            let delta = [0.02, 0.01 * (e as f32 - 2.5), -0.005];
            let mut s = vec![0.0f32; 39];
            s[..3].copy_from_slice(&hand);
            s[3] = opening;
            for (i, v) in s.iter_mut().enumerate().skip(4) {
                *v = (i as f32 * 0.1 + e as f32).sin();
            }
            state.extend(s);
            action.extend([delta[0], delta[1], delta[2], grip]);
            let mut img = reinbot_core::Image::new(84, 84);
            let (px, py) = (((hand[0] + 1.0) * 30.0) as u32, (t * 3) as u32);
            for y in py..(py + 8).min(84) {
                for x in px..(px + 8).min(84) {
                    let i = ((y * 84 + x) * 3) as usize;
                    img.data[i..i + 3].copy_from_slice(&[200, (opening * 255.0) as u8, 40]);
                }
            }
            frames.push(img);
            for k in 0..3 {
                hand[k] += delta[k];
            }
            opening = (opening - 0.3 * grip).clamp(0.0, 1.0);
        }
        let mut ep = Episode::new("pick up the puck", EpisodeMeta::default());
        ep.meta.success = e % 2 == 0;
        ep.columns.insert(
            STATE.into(),
            Column::F32 {
                dim: 39,
                values: state,
            },
        );
        ep.columns.insert(
            ACTION.into(),
            Column::F32 {
                dim: 4,
                values: action,
            },
        );
        ep.columns.insert(
            DONE.into(),
            Column::Bool((0..n).map(|t| t == n - 1).collect()),
        );
        let success = ep.meta.success;
        ep.columns.insert(
            SUCCESS.into(),
            Column::Bool((0..n).map(|t| t == n - 1 && success).collect()),
        );
        ep.images.insert(CAMERA.into(), frames);
        w.add(&ep).unwrap();
    }
    w.finish().unwrap();
}

fn state_names() -> serde_json::Value {
    let mut v = vec![
        "hand_x".to_string(),
        "hand_y".into(),
        "hand_z".into(),
        "gripper_distance".into(),
    ];
    v.extend((0..35).map(|i| format!("object_{i}")));
    serde_json::json!(v)
}

fn action_names() -> serde_json::Value {
    serde_json::json!(["dx", "dy", "dz", "grip"])
}

#[test]
fn a_robot_with_its_own_conventions_trains_and_acts_in_them() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    write_dataset(&data, state_names(), action_names());
    let data_s = data.to_str().unwrap();

    let file = tmp.path().join("embodiment.toml");
    let shown = ok(
        reinbot(&[
            "dataset",
            "inspect",
            data_s,
            "--write",
            file.to_str().unwrap(),
        ]),
        "inspect",
    );
    for want in [
        "gripper.state.index = 3",
        "gripper.action.index = 3",
        "gripper.action.kind = continuous",
        "gripper.action.open = -1 (closed = 0.7)",
        "subgoal_joints = [0, 3]",
        CAMERA,
    ] {
        assert!(shown.contains(want), "`{want}` not in\n{shown}");
    }
    let e =
        reinbot_core::Embodiment::from_toml_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!((e.state_dim, e.action_dim), (39, 4));
    assert_eq!(e.gripper.action.open, -1.0);

    let said = ok(reinbot(&["reward", data_s]), "reward");
    assert!(
        said.contains("rewarding with the `ranked` preset, the default"),
        "{said}"
    );
    let run = tmp.path().join("run");
    let train = ok(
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
            "--embodiment",
            file.to_str().unwrap(),
        ]),
        "train",
    );
    assert!(train.contains("embodiment: as configured"), "{train}");

    // The checkpoint carries the embodiment: native observations in, native actions out.
    let mut policy = reinbot_model::NetworkPolicy::load(
        &run,
        1,
        reinbot_core::ChunkExecution::First,
        reinbot_core::DeviceSpec::CPU,
    )
    .unwrap();
    assert_eq!(policy.processor.embodiment, e);
    assert_eq!(policy.processor.cameras[0].0, CAMERA);
    policy.reset_slot(0, "pick up the puck");
    let frame = reinbot_core::Image::new(84, 84);
    let mut state = vec![0.0f32; 39];
    state[3] = 0.5;
    for _ in 0..3 {
        let a = policy.step(&[0], &[vec![&frame]], &[&state], &[]).unwrap();
        assert_eq!(a[0].len(), 4);
        assert!(a[0].iter().all(|v| v.is_finite()), "{:?}", a[0]);
        assert!(
            (-1.0..=0.7).contains(&a[0][3]),
            "grip outside the data's range: {:?}",
            a[0]
        );
    }
}

#[test]
fn reference_subgoals_come_from_the_successful_episodes_where_none_is_labelled_expert() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    write_dataset(&data, state_names(), action_names());
    let data_s = data.to_str().unwrap();
    let said = ok(
        reinbot(&["reward", data_s, "--rewards", "reference"]),
        "reward --rewards reference",
    );
    assert!(
        said.contains(
            "reference sub-goals (auto): 0 tasks scored against labelled expert demos, 1 against \
             their successful episodes"
        ),
        "{said}"
    );
    let meta = std::fs::read_to_string(data.join("meta/reinbot_reward.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&meta).unwrap();
    // The successes of "pick up the puck" (even episodes); the failures score against them.
    assert_eq!(v["reference_episodes"], serde_json::json!([0, 2, 4]), "{v}");
    assert_eq!(v["config"]["subgoal_source"], "reference");
    assert_eq!(
        v["config"]["weights"][3], 1.0,
        "not the `ranked` weights: {v}"
    );
}

#[test]
fn a_discount_chosen_at_another_rate_names_the_one_that_keeps_its_horizon() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    write_dataset_at(&data, state_names(), action_names(), 80);
    let said = ok(
        reinbot(&["reward", data.to_str().unwrap(), "--rewards", "discounted"]),
        "reward --rewards discounted",
    );
    // γ = 0.97 per step is 1.67 s at 20 Hz; at 80 Hz 0.97^(1/4) keeps it.
    assert!(
        said.contains("a horizon of 1.67 s at the 20 Hz it was chosen at and of 0.42 s at this data's 80 Hz; `discount = 0.9924`"),
        "{said}"
    );
}

#[test]
fn where_the_data_cannot_tell_training_names_the_field_to_set() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    for (name, state, action, want) in [
        (
            "unnamed",
            serde_json::Value::Null,
            action_names(),
            "embodiment.gripper.state.index",
        ),
        (
            "two grippers",
            {
                let mut v = state_names();
                v[10] = "gripper_force".into();
                v
            },
            action_names(),
            "several values of `observation.state` could be the gripper (3 `gripper_distance`, 10 `gripper_force`)",
        ),
    ] {
        let data = tmp.path().join(name.replace(' ', "_"));
        write_dataset(&data, state, action);
        let out = reinbot(&[
            "train",
            "--dataset",
            data.to_str().unwrap(),
            "--preset",
            "tiny",
            "--out",
            run.to_str().unwrap(),
            "--steps",
            "1",
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success(),
            "{name}: trained without an embodiment"
        );
        assert!(err.contains(want), "{name}: `{want}` not in\n{err}");
        assert!(!run.exists(), "{name}: a failed start left a run directory");
    }
    // `inspect` says so too, and exits with an error.
    let data = tmp.path().join("unnamed");
    let out = reinbot(&["dataset", "inspect", data.to_str().unwrap()]);
    assert!(!out.status.success());
}

/// lerobot's own image fixture without its `next.success` feature, copied to `dir`.
fn fixture_without_success(dir: &Path) {
    let src = common::repo().join("crates/reinbot-data/tests/data/lerobot_v3_images");
    let ok = Command::new("cp")
        .arg("-r")
        .arg(&src)
        .arg(dir)
        .status()
        .unwrap();
    assert!(ok.success());
    let info = dir.join("meta/info.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&info).unwrap()).unwrap();
    v["features"]
        .as_object_mut()
        .unwrap()
        .remove(SUCCESS)
        .unwrap();
    std::fs::write(&info, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

#[test]
fn reward_asks_how_success_is_decided_and_takes_subgoals_from_the_embodiment() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    fixture_without_success(&data);
    let data_s = data.to_str().unwrap();
    let out = reinbot(&["reward", data_s]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "rewarded without knowing success");
    assert!(err.contains("--success last_frame | never"), "{err}");

    // A config file that sets neither the joints nor the gripper gets the embodiment's.
    let config = tmp.path().join("reward.toml");
    std::fs::write(&config, "[subgoals]\nvel_eps = 0.05\n").unwrap();
    let said = ok(
        reinbot(&[
            "reward",
            data_s,
            "--config",
            config.to_str().unwrap(),
            "--success",
            "never",
        ]),
        "reward --success never",
    );
    assert!(said.contains("taken as a failure"), "{said}");
    let meta = std::fs::read_to_string(data.join("meta/reinbot_reward.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&meta).unwrap();
    let sub = &v["config"]["subgoals"];
    assert_eq!(sub["joints"], serde_json::json!([0, 7]), "{sub}");
    assert_eq!(sub["gripper"], serde_json::json!({"action": 6}), "{sub}");
    assert_eq!(v["config"]["success"], "never");
}

#[test]
fn reward_can_take_success_from_the_recorded_reward() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    fixture_without_success(&data);
    let data_s = data.to_str().unwrap();
    // Not recorded is not "every episode failed".
    let said = ok(reinbot(&["dataset", "info", data_s]), "info");
    assert!(said.contains("success not recorded"), "{said}");
    let out = reinbot(&["reward", data_s, "--success", "from_reward"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "from_reward without a threshold");
    assert!(err.contains("success_threshold"), "{err}");

    // The fixture's episodes peak at rewards 1.375, 1.75 and 4.375 (and recorded successes in
    // the first and the last): at 2.5 only the last succeeds.
    let said = ok(
        reinbot(&[
            "reward",
            data_s,
            "--success",
            "from_reward",
            "--success-threshold",
            "2.5",
        ]),
        "reward --success from_reward",
    );
    assert!(said.contains("`next.reward` is ≥ 2.5"), "{said}");
    let info = common::ok(reinbot(&["dataset", "info", data_s, "--json"]), "info");
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    let rate = v["success_rate"].as_f64().unwrap();
    assert!((rate - 1.0 / 3.0).abs() < 1e-9, "{v}");
}

//! `reinbot collect` and `reinbot dataset info` as a user runs them.

use std::process::Command;

fn reinbot(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_reinbot"))
        .args(args)
        .output()
        .expect("run reinbot")
}

#[test]
fn collect_then_info_reports_episodes_frames_and_tasks() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let o = reinbot(&[
        "collect",
        "--recipe",
        "tiny",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(c["frames_per_s"].as_f64().unwrap() > 0.0);
    let o = reinbot(&["dataset", "info", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["episodes"], c["episodes"]);
    assert_eq!(v["frames"], c["frames"]);
    assert!(
        v["tasks"]
            .as_object()
            .unwrap()
            .contains_key("open the drawer")
            || v["tasks"].as_object().unwrap().len() > 1
    );
    assert!(v["sources"]["expert"].as_u64().unwrap() > 0);
    // Collecting again over it is refused without --force, and the data survives.
    let o = reinbot(&[
        "collect",
        "--recipe",
        "tiny",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert!(
        reinbot(&["dataset", "info", out.to_str().unwrap()])
            .status
            .success()
    );
}

#[test]
fn info_on_a_directory_that_is_not_a_dataset_names_the_missing_file() {
    let dir = tempfile::tempdir().unwrap();
    let o = reinbot(&["dataset", "info", dir.path().to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("meta/info.json") && err.contains("missing"),
        "{err}"
    );
}

//! `reinbot reward` as a user runs it.

use std::process::Command;

fn reinbot(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_reinbot"))
        .args(args)
        .output()
        .expect("run reinbot")
}

fn pair(n: u32, ab: &str) -> String {
    format!(
        "{}/../reinbot-reward/tests/data/pairs/pair_{n:02}_{ab}.png",
        env!("CARGO_MANIFEST_DIR")
    )
}

#[test]
fn compare_prints_mse_ssim_and_orb() {
    let o = reinbot(&["reward", "compare", &pair(3, "a"), &pair(3, "b"), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // scikit-image: mse 0.0059..., ssim 0.4528 for this noisy pair.
    assert!((v["ssim"].as_f64().unwrap() - 0.4528).abs() < 1e-3, "{v}");
    assert!(v["mse"].as_f64().unwrap() > 0.0 && (0.0..=1.0).contains(&v["orb"].as_f64().unwrap()));
    let same = reinbot(&["reward", "compare", &pair(0, "a"), &pair(0, "a"), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&same.stdout).unwrap();
    assert_eq!(
        (v["mse"].as_f64(), v["ssim"].as_f64(), v["orb"].as_f64()),
        (Some(0.0), Some(1.0), Some(1.0))
    );
}

#[test]
fn compare_refuses_images_of_different_sizes_and_unreadable_files() {
    let o = reinbot(&["reward", "compare", &pair(0, "a"), &pair(6, "a")]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("64x64"));
    let o = reinbot(&["reward", "compare", "/nonexistent.png", &pair(0, "a")]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent.png"));
}

#[test]
fn reward_then_summary_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    assert!(
        reinbot(&["collect", "--recipe", "tiny", "--out", ds.to_str().unwrap()])
            .status
            .success()
    );
    let plots = dir.path().join("plots");
    let o = reinbot(&[
        "reward",
        ds.to_str().unwrap(),
        "--summary",
        "--json",
        "--plot",
        "0",
        "--out",
        plots.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["by_source"]["dense"]["expert"]["mean"].as_f64().unwrap() > 0.0);
    for f in ["episode_0.png", "rtg_by_source.png"] {
        assert_eq!(&std::fs::read(plots.join(f)).unwrap()[..4], b"\x89PNG");
    }
}

//! `reinbot eval` as a user runs it.

use std::process::Command;

#[test]
fn the_expert_through_eval_writes_results_json() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("eval");
    let o = Command::new(env!("CARGO_BIN_EXE_reinbot"))
        .args([
            "eval", "--expert", "--chains", "6", "--envs", "3", "--gifs", "1", "--json", "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["avg_seq_len"].as_f64().unwrap() >= 4.0, "{v}");
    assert_eq!(v["chain_sr"].as_array().unwrap().len(), 5);
    assert!(out.join("results.json").exists());
    assert!(out.join("gifs/chain_000.gif").exists());
    // Neither or both of --expert / --checkpoint is an error.
    let o = Command::new(env!("CARGO_BIN_EXE_reinbot"))
        .args(["eval"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--checkpoint"));
}

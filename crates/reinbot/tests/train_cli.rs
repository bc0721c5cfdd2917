//! `reinbot train` as a user runs it: a run that is killed while it writes a checkpoint keeps
//! its previous checkpoint and resumes from it; `model summary` and `plot` work on the result.

use std::path::Path;
use std::process::Command;

fn reinbot(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_reinbot"));
    c.args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run reinbot")
}

fn ok(o: &std::process::Output) {
    assert!(
        o.status.success(),
        "stdout: {}\nstderr: {}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn make_dataset(dir: &Path) -> String {
    let recipe = dir.join("recipe.toml");
    std::fs::write(
        &recipe,
        "seed = 3\ntasks = [\"open_drawer\", \"turn_on_led\"]\nexpert_per_task = 2\nnoisy_per_task = 1\nnoise_levels = [0.5]\nplay_chains = 1\nplay_episode_len = 40\n[sim]\nstatic_camera = [48, 48]\ngripper_camera = [32, 32]\n",
    )
    .unwrap();
    let data = dir.join("data").display().to_string();
    ok(&reinbot(
        &[
            "collect",
            "--recipe",
            &recipe.display().to_string(),
            "--out",
            &data,
        ],
        &[],
    ));
    ok(&reinbot(&["reward", &data], &[]));
    data
}

#[test]
fn a_crash_during_a_checkpoint_write_keeps_the_previous_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let data = make_dataset(tmp.path());
    let run = tmp.path().join("run").display().to_string();
    let args = [
        "train",
        "--dataset",
        &data,
        "--out",
        &run,
        "--preset",
        "tiny",
        "--steps",
        "30",
        "--batch",
        "4",
        "--checkpoint-every",
        "10",
    ];
    // Abort in the middle of writing the step-20 checkpoint.
    let o = reinbot(&args, &[("REINBOT_CRASH_IN_CHECKPOINT", "20")]);
    assert!(!o.status.success(), "the run should have been killed");
    let ckpts = Path::new(&run).join("checkpoints");
    assert!(ckpts.join("step-00000010/model.safetensors").exists());
    assert!(
        !ckpts.join("step-00000020").exists(),
        "a half-written checkpoint took the real name"
    );
    // The previous checkpoint loads, and the run resumes from it to the end.
    let o = reinbot(
        &[
            "model",
            "summary",
            "--config",
            &ckpts
                .join("step-00000010/config.json")
                .display()
                .to_string(),
            "--json",
        ],
        &[],
    );
    ok(&o);
    let mut resume = args.to_vec();
    resume.push("--resume");
    resume.push("--json");
    let o = reinbot(&resume, &[]);
    ok(&o);
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(log.contains("resuming"), "{log}");
    assert!(
        !log.contains('\x1b'),
        "log lines off a terminal carry no colour codes: {log:?}"
    );
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["steps"], 30);
    assert_eq!(
        s["losses"].as_array().unwrap().len(),
        20,
        "resumed at step 10"
    );
    assert!(Path::new(&run).join("model/model.safetensors").exists());
    ok(&reinbot(&["plot", &run], &[]));
    assert!(Path::new(&run).join("loss.png").exists());
}

#[test]
fn model_summary_reports_trainable_and_frozen_parameters() {
    let o = reinbot(&["model", "summary", "--preset", "paper", "--json"], &[]);
    ok(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let trainable = v["trainable_params"].as_f64().unwrap();
    // GR-1 publishes 46M trainable parameters; the paper preset must be within 15%.
    assert!((trainable / 46e6 - 1.0).abs() < 0.15, "{trainable}");
    // The frozen MAE ViT-B/16 is ~86M.
    assert!(v["frozen_params"].as_f64().unwrap() > 80e6);
    let o = reinbot(&["model", "summary", "--preset", "tiny"], &[]);
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("backbone"));
    let o = reinbot(&["model", "summary", "--preset", "huge"], &[]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("tiny, small, paper"));
}

#[test]
fn train_flags_reach_the_config_and_an_option_the_variant_cannot_use_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let data = make_dataset(tmp.path());
    let dry = |extra: &[&str]| {
        let mut args = vec!["train", "--dataset", &data, "--preset", "tiny", "--dry-run"];
        args.extend_from_slice(extra);
        reinbot(&args, &[])
    };
    let o = dry(&[
        "--rtg-conditioning",
        "value",
        "--without",
        "3",
        "--steps",
        "5",
    ]);
    ok(&o);
    let cfg: toml::Value = toml::from_str(&String::from_utf8_lossy(&o.stdout)).unwrap();
    assert_eq!(cfg["model"]["rtg"]["conditioning"].as_str(), Some("value"));
    assert_eq!(cfg["optim"]["max_steps"].as_integer(), Some(5));
    assert_eq!(cfg["components"][2].as_bool(), Some(false));

    for (flags, named) in [
        (
            &["--variant", "gr1", "--rtg-conditioning", "value"][..],
            "--rtg-conditioning",
        ),
        (
            &["--variant", "gr1", "--reward-mode", "sparse"][..],
            "--reward-mode",
        ),
        (
            &["--variant", "rwr", "--expectile", "0.7"][..],
            "--expectile",
        ),
        (&["--rwr-weighting", "return"][..], "--rwr-weighting"),
    ] {
        let o = dry(flags);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(named),
            "{flags:?}: {err}"
        );
    }

    let missing = tmp.path().join("no-such-data").display().to_string();
    let o = reinbot(
        &[
            "train",
            "--dataset",
            &missing,
            "--preset",
            "tiny",
            "--dry-run",
        ],
        &[],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("no-such-data"), "{err}");
}

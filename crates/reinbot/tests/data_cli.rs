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
    // `dataset bench` sizes its cache as training does: the whole dataset fits, so the warm
    // pass reads nothing more; a budget below one episode re-reads on the warm pass too.
    let bench = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["dataset", "bench", out.to_str().unwrap(), "--json"];
        args.extend(extra);
        let o = reinbot(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let auto = bench(&[]);
    assert_eq!(auto["episode_reads"], c["episodes"], "{auto}");
    assert!(
        auto["cached_mb"].as_f64().unwrap() <= auto["budget_mb"].as_f64().unwrap(),
        "{auto}"
    );
    let starved = bench(&["--budget-mb", "0"]);
    assert!(
        starved["episode_reads"].as_u64().unwrap() > c["episodes"].as_u64().unwrap(),
        "{starved}"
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

/// Every file under `a` and `b`, relative path → bytes.
fn tree(root: &std::path::Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(root).unwrap().display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn shards_of_collect_and_reward_merge_into_the_unsharded_dataset_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).display().to_string();
    let ok = |o: std::process::Output| {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    ok(reinbot(&[
        "collect",
        "--recipe",
        "tiny",
        "--out",
        &p("whole"),
    ]));
    for i in 0..2 {
        let shard = format!("{i}/2");
        ok(reinbot(&[
            "collect",
            "--recipe",
            "tiny",
            "--shard",
            &shard,
            "--out",
            &p(&format!("c{i}")),
        ]));
    }
    ok(reinbot(&[
        "dataset",
        "merge",
        &p("c0"),
        &p("c1"),
        "--out",
        &p("collected"),
    ]));
    let whole = tree(dir.path().join("whole").as_path());
    assert!(
        whole.keys().any(|k| k.starts_with("data/")),
        "{:?}",
        whole.keys()
    );
    assert_eq!(whole, tree(dir.path().join("collected").as_path()));

    // Rewards: three parts of one dataset, merged, against the pass over all of it; with
    // reference sub-goals, so each part must score its episodes against the whole dataset's
    // clean demos, as the unsharded pass does.
    let config = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/reward_reference.toml"
    );
    for i in 0..3 {
        let shard = format!("{i}/3");
        ok(reinbot(&[
            "reward",
            &p("collected"),
            "--config",
            config,
            "--shard",
            &shard,
            "--shard-out",
            &p(&format!("r{i}")),
        ]));
    }
    ok(reinbot(&[
        "dataset",
        "merge",
        &p("r0"),
        &p("r1"),
        &p("r2"),
        "--out",
        &p("rewarded"),
    ]));
    ok(reinbot(&["reward", &p("whole"), "--config", config]));
    let rewarded = tree(dir.path().join("rewarded").as_path());
    let meta: serde_json::Value =
        serde_json::from_slice(&rewarded["meta/reinbot_reward.json"]).unwrap();
    assert!(
        meta["reference_episodes"].as_array().unwrap().len() > 1,
        "{meta}"
    );
    assert_eq!(tree(dir.path().join("whole").as_path()), rewarded);

    // Parts of different datasets do not pass for a rewarded whole.
    ok(reinbot(&["reward", &p("c0")]));
    ok(reinbot(&[
        "dataset",
        "merge",
        &p("c0"),
        &p("r1"),
        "--out",
        &p("mixed"),
    ]));
    assert!(!dir.path().join("mixed/meta/reinbot_reward.json").exists());
    // A shard beyond the jobs names the problem.
    let o = reinbot(&[
        "collect",
        "--recipe",
        "tiny",
        "--shard",
        "0/500",
        "--out",
        &p("x"),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("use fewer shards"));
}

fn ffmpeg_available() -> bool {
    let ok = reinbot_data::video::ffmpeg_available();
    // CI installs ffmpeg (.ci/run); there this test must run.
    assert!(
        ok || std::env::var_os("CI").is_none(),
        "ffmpeg is missing on CI"
    );
    ok
}

#[cfg(unix)]
#[test]
fn collect_video_then_reward_keeps_the_video_files_and_convert_goes_back_to_png() {
    use std::os::unix::fs::MetadataExt;
    if !ffmpeg_available() {
        eprintln!("skipping: ffmpeg is not installed");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (video, png) = (dir.path().join("video"), dir.path().join("png"));
    let (video_s, png_s) = (video.to_str().unwrap(), png.to_str().unwrap());
    let o = reinbot(&["collect", "--recipe", "tiny", "--video", "--out", video_s]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let info = |p: &str| -> serde_json::Value {
        let o = reinbot(&["dataset", "info", p, "--json"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let before = info(video_s);
    let mp4 = video.join("videos/observation.images.static/chunk-000/file-000.mp4");
    let inode = std::fs::metadata(&mp4).unwrap().ino();
    // The reward pass adds columns; the camera files stay the same files.
    let o = reinbot(&["reward", video_s, "--workers", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::metadata(&mp4).unwrap().ino(), inode);
    let o = reinbot(&["dataset", "convert", video_s, "--out", png_s]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("PNG frames"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(!png.join("videos").exists());
    let after = info(png_s);
    for field in ["episodes", "frames", "tasks", "sources"] {
        assert_eq!(after[field], before[field], "{field}");
    }
    // --video-codec without --video is refused rather than ignored.
    let o = reinbot(&[
        "collect",
        "--recipe",
        "tiny",
        "--video-codec",
        "h264",
        "--out",
        png_s,
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--video"));
}

/// A small `calvin`-style recipe: demos in A and B, a weak policy trained on them, its rollouts.
const ROLLOUT_RECIPE: &str = r#"
tasks = ["open_drawer", "close_drawer", "move_slider_left", "move_slider_right",
         "turn_on_led", "turn_off_led", "turn_on_lightbulb", "turn_off_lightbulb"]
scenes = ["A", "B"]
expert_per_task = 1
expert_chains = 1
play_chains = 1
play_episode_len = 60

[policy_rollouts]
train_steps = 20
batch = 8
cameras = ["none"]
scene = "D"
chains = 3
noise_levels = [0.1, 0.5]
ep_len = 40
"#;

#[test]
fn a_recipe_with_policy_rollouts_trains_a_weak_policy_and_adds_its_unannotated_rollouts_in_d() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = dir.path().join("mixed.toml");
    std::fs::write(&recipe, ROLLOUT_RECIPE).unwrap();
    let out = dir.path().join("mixed");
    let collect = |extra: &[&str]| {
        let mut args = vec![
            "collect",
            "--recipe",
            recipe.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        reinbot(&args)
    };
    let o = collect(&["--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rollouts = s["rollouts"]["episodes"].as_u64().unwrap();
    // One pass of 3 chains per noise level; a chain ends at its first failed subtask.
    assert!(rollouts >= 6, "{rollouts} rollout episodes");
    assert_eq!(
        s["episodes"].as_u64().unwrap(),
        s["demos"]["episodes"].as_u64().unwrap() + rollouts
    );

    let o = reinbot(&["dataset", "info", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["sources"]["rollout"].as_u64().unwrap(), rollouts);
    assert_eq!(v["annotated"]["rollout"].as_u64().unwrap(), 0);
    assert_eq!(
        v["annotated"]["expert"], v["sources"]["expert"],
        "the clean demos keep their instructions"
    );
    let parts = v["parts"].as_array().unwrap();
    let scenes_of = |source: &str| -> Vec<&str> {
        parts
            .iter()
            .filter(|p| p["source"] == source)
            .map(|p| p["scene"].as_str().unwrap())
            .collect()
    };
    assert_eq!(scenes_of("rollout"), ["D"]);
    assert_eq!(scenes_of("expert"), ["A", "B"]);

    // The weak policy is kept beside the dataset; the parts are gone.
    assert!(dir.path().join("mixed.weak_policy/model").is_dir());
    assert!(!dir.path().join("mixed.parts").exists());
    // Again without --force: refused, and the dataset survives.
    let o = collect(&[]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert!(
        reinbot(&["dataset", "info", out.to_str().unwrap()])
            .status
            .success()
    );
    // It cannot be sharded: the policy needs all the demos.
    let o = collect(&["--force", "--shard", "0/2"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot be split"));
}

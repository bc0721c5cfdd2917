//! The `reinbot sim` commands as a user runs them.

use std::process::Command;

fn reinbot(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_reinbot"))
        .args(args)
        .output()
        .expect("run reinbot")
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = reinbot(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

#[test]
fn experts_json_maps_every_task_to_a_success_rate() {
    let v = json(&["sim", "experts", "--episodes", "2", "--json"]);
    let tasks = v["tasks"].as_object().expect("`tasks` object");
    assert!(tasks.len() >= 16);
    for (name, t) in tasks {
        let r = t["success_rate"]
            .as_f64()
            .unwrap_or_else(|| panic!("{name} has no success_rate"));
        assert!((0.0..=1.0).contains(&r));
    }
}

#[test]
fn bench_json_reports_physics_rendered_and_vectorized_rates() {
    let v = json(&["sim", "bench", "--steps", "200", "--envs", "4", "--json"]);
    for key in [
        "steps_per_s_physics",
        "steps_per_s_rendered",
        "steps_per_s_vectorized",
    ] {
        assert!(
            v[key].as_f64().is_some_and(|x| x > 0.0),
            "{key}: {}",
            v[key]
        );
    }
    assert!(v["steps_per_s_physics"].as_f64() > v["steps_per_s_rendered"].as_f64());
}

#[test]
fn render_and_demo_write_a_png_and_a_gif() {
    let dir = std::env::temp_dir().join(format!("reinbot-sim-cli-{}", std::process::id()));
    let png = dir.join("scene.png");
    let gif = dir.join("demo.gif");
    let out = reinbot(&[
        "sim",
        "render",
        "--task",
        "turn_on_led",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(&std::fs::read(&png).unwrap()[..8], b"\x89PNG\r\n\x1a\n");
    let out = reinbot(&[
        "sim",
        "demo",
        "--task",
        "turn_on_led",
        "--out",
        gif.to_str().unwrap(),
        "--scale",
        "1",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(&std::fs::read(&gif).unwrap()[..6], b"GIF89a");
    assert!(String::from_utf8_lossy(&out.stdout).contains("success"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_unknown_task_is_an_error_that_lists_the_tasks() {
    let out = reinbot(&["sim", "render", "--task", "juggle", "--out", "/dev/null"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("juggle") && err.contains("open_drawer"),
        "{err}"
    );
}

#[test]
fn a_bad_config_file_names_the_file_and_field() {
    let dir = std::env::temp_dir().join(format!("reinbot-sim-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("sim.toml");
    std::fs::write(&cfg, "substeps = 0\n").unwrap();
    let out = reinbot(&[
        "sim",
        "bench",
        "--steps",
        "10",
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("substeps"), "{err}");
    std::fs::write(&cfg, "control_hz = \"fast\"\n").unwrap();
    let out = reinbot(&[
        "sim",
        "bench",
        "--steps",
        "10",
        "--config",
        cfg.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("sim.toml") && err.contains("control_hz"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_closed_stdout_ends_a_command_quietly() {
    use std::os::unix::process::ExitStatusExt;
    // `reinbot sim tasks | head -0`: the reading end is gone before anything is written.
    let (reader, writer) = std::io::pipe().expect("a pipe");
    drop(reader);
    let out = Command::new(env!("CARGO_BIN_EXE_reinbot"))
        .args(["sim", "tasks"])
        .stdout(writer)
        .output()
        .expect("run reinbot");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        out.status.success() || out.status.signal() == Some(13),
        "ended by {:?}: {stderr}",
        out.status
    );
}

//! `--device` as a user passes it, in a build with a GPU backend (`--features reinbot/wgpu` or
//! `vulkan`; CI runs it on Mesa's llvmpipe through wgpu's OpenGL backend, docs/gpu.md):
//! `reinbot devices` lists the adapter, a run trained on the GPU has the CPU run's losses (steps
//! 1 and 4) and
//! its checkpoint evaluates on either device, and a backend the build lacks is refused before
//! anything is written.
#![cfg(feature = "wgpu")]

mod common;

use std::path::Path;

use common::{ok, reinbot, text};

fn gpu() -> &'static str {
    "wgpu"
}

fn make_dataset(dir: &Path) -> String {
    let recipe = dir.join("recipe.toml");
    std::fs::write(
        &recipe,
        "seed = 5\ntasks = [\"open_drawer\"]\nexpert_per_task = 2\nnoisy_per_task = 1\nnoise_levels = [0.5]\nplay_chains = 0\n[sim]\nstatic_camera = [32, 32]\ngripper_camera = [24, 24]\n",
    )
    .unwrap();
    let data = dir.join("data").display().to_string();
    let recipe = recipe.display().to_string();
    ok(
        reinbot(&["collect", "--recipe", &recipe, "--out", &data]),
        "collect",
    );
    ok(reinbot(&["reward", &data]), "reward");
    data
}

/// The train losses of a run, step by step, from its metrics.
fn train_losses(run: &Path) -> Vec<f64> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["kind"] == "train")
        .map(|v| v["loss"]["total"].as_f64().unwrap())
        .collect()
}

#[test]
fn a_run_trained_on_the_gpu_matches_the_cpu_and_evaluates_on_both() {
    let o = ok(reinbot(&["devices"]), "devices");
    let listed = text(&o);
    let there = listed.contains(&format!("{}:0", gpu()));
    if !common::have_or_skip(
        "a GPU device (without a GPU: Mesa's llvmpipe through EGL, docs/gpu.md)",
        there,
    ) {
        return;
    }

    let tmp = tempfile::tempdir().unwrap();
    let data = make_dataset(tmp.path());
    let train = |device: &str| {
        let run = tmp.path().join(format!("run-{}", device.replace(':', "-")));
        let run_arg = run.display().to_string();
        ok(
            reinbot(&[
                "train",
                "--dataset",
                &data,
                "--out",
                &run_arg,
                "--preset",
                "tiny",
                "--steps",
                "4",
                "--batch",
                "4",
                "--device",
                device,
            ]),
            &format!("train --device {device}"),
        );
        run
    };
    let on_cpu = train_losses(&train("cpu"));
    let gpu_run = train(gpu());
    let on_gpu = train_losses(&gpu_run);
    // Logged at the first and the last step.
    assert_eq!(on_cpu.len(), 2);
    assert_eq!(on_gpu.len(), on_cpu.len());
    for (step, (g, c)) in on_gpu.iter().zip(&on_cpu).enumerate() {
        // Four steps of float rounding on either side: looser than one step's 1e-4.
        assert!(
            (g - c).abs() <= 1e-3 * c.abs().max(1.0),
            "step {step}: loss {g} on {} against {c} on the CPU",
            gpu()
        );
    }

    let run = gpu_run.display().to_string();
    for device in ["cpu", gpu()] {
        let out = tmp
            .path()
            .join(format!("eval-{device}"))
            .display()
            .to_string();
        ok(
            reinbot(&[
                "eval",
                "--checkpoint",
                &run,
                "--chains",
                "2",
                "--envs",
                "2",
                "--ep-len",
                "10",
                "--chain-len",
                "1",
                "--tasks",
                "open_drawer",
                "--gifs",
                "0",
                "--device",
                device,
                "--out",
                &out,
            ]),
            &format!("eval --device {device}"),
        );
        assert!(Path::new(&out).join("results.json").exists());
    }
}

#[test]
fn a_backend_the_build_lacks_is_refused_before_anything_is_written() {
    if cfg!(feature = "cuda") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let data = make_dataset(tmp.path());
    let run = tmp.path().join("run");
    let o = reinbot(&[
        "train",
        "--dataset",
        &data,
        "--out",
        &run.display().to_string(),
        "--preset",
        "tiny",
        "--steps",
        "1",
        "--device",
        "cuda",
    ]);
    assert!(!o.status.success());
    let said = text(&o);
    assert!(
        said.contains("device `cuda`") && said.contains("--features cuda"),
        "{said}"
    );
    assert!(!run.exists(), "a refused run wrote {}", run.display());
}

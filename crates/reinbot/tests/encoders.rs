//! The paper's frozen encoders read from the folders `transformers` writes: a small random
//! ViT-MAE and CLIP text tower made and saved by transformers 5.24.1 itself (PyPI, in
//! target/transformers-venv on first use). `reinbot model encode-image` gives `ViTMAEModel`'s
//! last hidden state on the same PNG frames; `reinbot model embed --text-weights` gives
//! `CLIPTokenizer`'s ids and `CLIPTextModelWithProjection`'s states and features; `train
//! --preset paper` starts from the two folders, checkpoints, resumes and acts, and without them
//! says where to get the paper's.

mod common;

use std::process::Command;

use common::{ok, reinbot, text};

/// The pinned peer: transformers with the torch lerobot's tests install (pip's cache serves it).
const PEER: &[&str] = &[
    "torch==2.11.0",
    "transformers==5.24.1",
    "huggingface-hub==1.33.0",
    "pillow",
    "numpy",
];

/// The largest difference between two JSON matrices (lists of rows) of one shape.
fn worst(a: &serde_json::Value, b: &serde_json::Value) -> f64 {
    let rows =
        |v: &serde_json::Value| -> Vec<Vec<f64>> { serde_json::from_value(v.clone()).unwrap() };
    let (a, b) = (rows(a), rows(b));
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(&b)
        .flat_map(|(x, y)| {
            assert_eq!(x.len(), y.len());
            x.iter().zip(y).map(|(p, q)| (p - q).abs())
        })
        .fold(0.0, f64::max)
}

/// Runs the peer `script` (in clients/transformers) to make its model in `out`.
fn make(python: &std::path::Path, script: &str, out: &std::path::Path) {
    let o = Command::new(python)
        .arg(common::repo().join("clients/transformers").join(script))
        .arg(out)
        .output()
        .unwrap();
    ok(o, script);
}

fn json_lines(o: &std::process::Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn a_transformers_clip_text_tower_tokenizes_and_embeds_as_transformers_does() {
    let python = common::python312_venv("transformers-venv", PEER);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path();
    make(&python, "clip_text_peer.py", out);
    let expected: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(out.join("expected.json")).unwrap()).unwrap();
    let model = out.join("model");
    let model_s = model.to_str().unwrap();
    let mut args = vec!["model", "embed", "--text-weights", model_s, "--all-tokens"];
    args.extend(expected.iter().map(|e| e["text"].as_str().unwrap()));
    let got = json_lines(&ok(reinbot(&args), "embed"));
    assert_eq!(got.len(), expected.len());
    for (g, e) in got.iter().zip(&expected) {
        assert_eq!(g["ids"], e["ids"], "tokens of {:?}", e["text"]);
        let hidden = worst(&g["hidden"], &e["hidden"]);
        let pooled = worst(
            &serde_json::json!([g["embedding"]]),
            &serde_json::json!([e["embedding"]]),
        );
        assert!(
            hidden < 1e-5 && pooled < 1e-5,
            "{:?}: {hidden} {pooled}",
            e["text"]
        );
    }

    // More tokens than positions is refused, not cut.
    let long = "open the drawer ".repeat(30);
    let o = reinbot(&["model", "embed", "--text-weights", model_s, &long]);
    assert!(!o.status.success());
    assert!(text(&o).contains("at most 77"), "{}", text(&o));
}

#[test]
fn a_transformers_vit_mae_loads_and_matches_its_features() {
    let python = common::python312_venv("transformers-venv", PEER);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path();
    make(&python, "vit_mae_peer.py", out);
    let model = out.join("model");
    let model_s = model.to_str().unwrap();
    let frames: Vec<String> = (0..2)
        .map(|i| out.join(format!("frame-{i}.png")).display().to_string())
        .collect();
    let mut args = vec![
        "model",
        "encode-image",
        "--vision-weights",
        model_s,
        "--all-tokens",
    ];
    args.extend(frames.iter().map(String::as_str));
    let got = json_lines(&ok(reinbot(&args), "encode-image"));
    let expected: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(out.join("expected.json")).unwrap()).unwrap();
    assert_eq!(got.len(), 2);
    for (g, e) in got.iter().zip(&expected) {
        let tokens = g["tokens"].as_array().unwrap();
        assert_eq!(tokens.len(), 37, "CLS + 6×6 patches");
        assert_eq!(tokens[0].as_array().unwrap().len(), 48);
        let worst = worst(&g["tokens"], &e["tokens"]);
        assert!(worst < 1e-5, "largest difference from transformers {worst}");
    }

    // A frame of another size is refused with what to do, not resized behind the user's back.
    let small = out.join("small.png");
    reinbot_core::image::write_png(&small, &reinbot_core::Image::new(32, 32)).unwrap();
    let o = reinbot(&[
        "model",
        "encode-image",
        "--vision-weights",
        model_s,
        small.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let said = text(&o);
    assert!(said.contains("32x32") && said.contains("48x48"), "{said}");

    // A missing tensor is named.
    let cfg_path = model.join("config.json");
    let mut cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cfg_path).unwrap()).unwrap();
    cfg["num_hidden_layers"] = 4.into();
    std::fs::write(&cfg_path, cfg.to_string()).unwrap();
    let o = reinbot(&[
        "model",
        "encode-image",
        "--vision-weights",
        model_s,
        &frames[0],
    ]);
    assert!(!o.status.success());
    let said = text(&o);
    assert!(
        said.contains("model.safetensors") && said.contains("encoder.layer.3."),
        "{said}"
    );
}

#[test]
fn the_paper_preset_trains_resumes_and_acts_from_the_encoders_folders() {
    let python = common::python312_venv("transformers-venv", PEER);
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    make(&python, "vit_mae_peer.py", &dir.join("mae"));
    make(&python, "clip_text_peer.py", &dir.join("clip"));
    let recipe = dir.join("recipe.toml");
    std::fs::write(
        &recipe,
        "seed = 3\ntasks = [\"open_drawer\", \"turn_on_led\"]\nexpert_per_task = 1\n\
         noisy_per_task = 1\nnoise_levels = [0.5]\nplay_chains = 0\n[sim]\n\
         static_camera = [48, 48]\ngripper_camera = [32, 32]\n",
    )
    .unwrap();
    let p = |name: &str| dir.join(name).display().to_string();
    let data = p("data");
    ok(
        reinbot(&["collect", "--recipe", &p("recipe.toml"), "--out", &data]),
        "collect",
    );
    ok(reinbot(&["reward", &data]), "reward");
    let (mae, clip, run) = (p("mae/model"), p("clip/model"), p("run"));
    let base = [
        "train",
        "--preset",
        "paper",
        "--dataset",
        &data,
        "--out",
        &run,
    ];
    let with = |extra: &[&str]| {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        reinbot(&args)
    };

    // Without weights: refused before anything is written, saying where to get them.
    let o = with(&[]);
    assert!(!o.status.success());
    let said = text(&o);
    assert!(
        said.contains("--vision-weights")
            && said.contains("huggingface-cli download facebook/vit-mae-base")
            && said.contains("--random-encoders"),
        "{said}"
    );
    let o = with(&["--vision-weights", &mae]);
    assert!(!o.status.success());
    let said = text(&o);
    assert!(
        said.contains("--text-weights")
            && said.contains("huggingface-cli download openai/clip-vit-base-patch32"),
        "{said}"
    );
    assert!(!dir.join("run").exists(), "a refused run wrote its folder");

    // With them, the sizes follow the weights, and say so.
    let o = ok(
        with(&[
            "--vision-weights",
            &mae,
            "--text-weights",
            &clip,
            "--dry-run",
        ]),
        "dry run",
    );
    let printed = String::from_utf8_lossy(&o.stdout).to_string();
    let cfg: toml::Value = toml::from_str(&printed).unwrap();
    let model = &cfg["model"];
    assert_eq!(model["vision"]["width"].as_integer(), Some(48));
    assert_eq!(model["vision"]["layers"].as_integer(), Some(3));
    assert_eq!(model["text"]["feature_dim"].as_integer(), Some(24));
    for cam in model["cameras"].as_array().unwrap() {
        assert_eq!(cam["size"], toml::Value::try_from([48, 48]).unwrap());
    }
    assert!(
        text(&o).contains("vision.width = 48 (was 768)"),
        "{}",
        text(&o)
    );
    let o = ok(with(&["--random-encoders", "--dry-run"]), "random encoders");
    let random: toml::Value = toml::from_str(&String::from_utf8_lossy(&o.stdout)).unwrap();
    assert_eq!(random["random_encoders"].as_bool(), Some(true));

    // The printed config trains (the weights are its fields), checkpoints, resumes, acts.
    // Two validation windows keep the paper-size forward passes few.
    let config = dir.join("run.toml");
    let short = printed.replace("val_windows = 256", "val_windows = 2");
    std::fs::write(&config, short).unwrap();
    let config_s = config.to_str().unwrap();
    let steps = |n: &'static str| {
        let args = [
            "--steps",
            n,
            "--batch",
            "2",
            "--checkpoint-every",
            "2",
            "--json",
        ];
        let mut all = vec!["train", "--config", config_s];
        all.extend(args);
        all
    };
    let o = ok(reinbot(&steps("2")), "train");
    let on_the_fly: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        dir.join("run/checkpoints/step-00000002/model.safetensors")
            .exists()
    );
    let mut resume = steps("3");
    resume.push("--resume");
    let o = ok(reinbot(&resume), "resume");
    assert!(text(&o).contains("resuming"), "{}", text(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["steps"], 3);
    assert_eq!(
        s["losses"].as_array().unwrap().len(),
        1,
        "resumed at step 2"
    );
    let o = ok(
        reinbot(&[
            "eval",
            "--checkpoint",
            &run,
            "--chains",
            "1",
            "--envs",
            "1",
            "--chain-len",
            "1",
            "--ep-len",
            "8",
            "--gifs",
            "0",
            "--tasks",
            "open_drawer",
            "--json",
        ]),
        "eval",
    );
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["per_task"]["open_drawer"][0], 1, "one attempt: {r}");
    assert!(r["results"][0]["env_steps"].as_u64() >= Some(8), "{r}");

    // Features on disk: written once, read instead of encoding, the same losses; a store of
    // other weights is refused.
    let stored_run = p("run-stored");
    // The training losses, then the validation loss.
    let losses_of = |s: &serde_json::Value| -> Vec<f64> {
        let mut v: Vec<f64> = serde_json::from_value(s["losses"].clone()).unwrap();
        v.push(s["last_val_loss"].as_f64().unwrap());
        v
    };
    let losses_with = |dtype: &str| -> Vec<f64> {
        ok(
            reinbot(&["features", &data, "--config", config_s, "--dtype", dtype]),
            "features",
        );
        let mut args = steps("2");
        args.extend(["--out", &stored_run, "--feature-store"]);
        let o = ok(reinbot(&args), "train from the store");
        assert!(text(&o).contains("frame features from"), "{}", text(&o));
        std::fs::remove_dir_all(&stored_run).unwrap();
        losses_of(&serde_json::from_slice(&o.stdout).unwrap())
    };
    let reference = losses_of(&on_the_fly);
    // Measured: f32 identical, f16 within 1.5e-7; the two cameras' stored features swapped
    // move them by 9e-6.
    for (dtype, tolerance) in [("f32", 1e-6), ("f16", 2e-6)] {
        let losses = losses_with(dtype);
        assert_eq!(losses.len(), reference.len());
        for (a, b) in losses.iter().zip(&reference) {
            assert!(
                (a - b).abs() <= tolerance * b.abs(),
                "{dtype}: {losses:?} {reference:?}"
            );
        }
    }
    let preprocessor = dir.join("mae/model/preprocessor_config.json");
    let mut pre: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&preprocessor).unwrap()).unwrap();
    pre["image_mean"][0] = 0.4.into();
    std::fs::write(&preprocessor, pre.to_string()).unwrap();
    let mut args = steps("2");
    args.extend(["--out", &stored_run, "--feature-store"]);
    let o = reinbot(&args);
    assert!(!o.status.success());
    assert!(text(&o).contains("stale features"), "{}", text(&o));
}

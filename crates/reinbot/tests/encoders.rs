//! The paper's frozen encoders read from the folders `transformers` writes: a small random
//! ViT-MAE and CLIP text tower made and saved by transformers 5.24.1 itself (PyPI, in
//! target/transformers-venv on first use). `reinbot model encode-image` gives `ViTMAEModel`'s
//! last hidden state on the same PNG frames; `reinbot model embed --text-weights` gives
//! `CLIPTokenizer`'s ids and `CLIPTextModelWithProjection`'s states and features.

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
    ok(
        Command::new(&python)
            .arg(common::repo().join("clients/transformers/clip_text_peer.py"))
            .arg(out)
            .output()
            .unwrap(),
        "transformers makes the text tower",
    );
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
    ok(
        Command::new(&python)
            .arg(common::repo().join("clients/transformers/vit_mae_peer.py"))
            .arg(out)
            .output()
            .unwrap(),
        "transformers makes the encoder",
    );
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

//! Checkpoints round-trip exactly, are plain safetensors, and a wrong or missing tensor is an
//! error that names it.

use burn::prelude::*;
use reinbot_model::checkpoint::{self, CONFIG, WEIGHTS};
use reinbot_model::{ModelConfig, synthetic_batch};

fn rtg_of(net: &reinbot_model::ReinboT, batch: &reinbot_model::TrainBatch) -> Vec<f32> {
    let act = net.act(&net.observations(batch)).unwrap();
    let mut v = act.arm.into_data().try_to_vec::<f32>().unwrap();
    v.extend(act.rtg.unwrap().into_data().try_to_vec::<f32>().unwrap());
    v
}

#[test]
fn a_saved_network_loads_back_bit_identical() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModelConfig::for_preset(reinbot_model::Preset::Tiny);
    let device = Device::flex();
    let net = cfg.init(&device).unwrap();
    let stats = serde_json::json!({"state_mean": [0.5, 1.5]});
    let path = dir.path().join("ckpt");
    checkpoint::save(&net, &stats, &[("notes.txt", b"hi".to_vec())], &path).unwrap();
    let back = checkpoint::load(&path, &device).unwrap();
    assert_eq!(back.config(), net.config());
    let batch = synthetic_batch(&cfg, 2, 1, &device);
    assert_eq!(rtg_of(&net, &batch), rtg_of(&back, &batch));
    assert_eq!(checkpoint::load_processor(&path).unwrap(), stats);
    assert_eq!(std::fs::read(path.join("notes.txt")).unwrap(), b"hi");
    // Saving again over it replaces it whole and leaves no staging directories behind.
    checkpoint::save(&net, &stats, &[], &path).unwrap();
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["ckpt".to_string()]);
    assert!(!path.join("notes.txt").exists());
}

#[test]
fn the_weights_file_is_standard_safetensors() {
    // The format: u64 header length, a JSON header of {name: {dtype, shape, data_offsets}},
    // then the raw little-endian data. Checked by hand, as Python's reader does.
    let dir = tempfile::tempdir().unwrap();
    let cfg = ModelConfig::for_preset(reinbot_model::Preset::Tiny);
    let device = Device::flex();
    let net = cfg.init(&device).unwrap();
    checkpoint::save(&net, &serde_json::Value::Null, &[], dir.path()).unwrap();
    let bytes = std::fs::read(dir.path().join(WEIGHTS)).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let header = header.as_object().unwrap();
    let mut total = 0usize;
    let mut end_max = 0u64;
    for (name, entry) in header {
        if name == "__metadata__" {
            continue;
        }
        assert_eq!(entry["dtype"], "F32", "{name}");
        let shape: Vec<usize> = entry["shape"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_u64().unwrap() as usize)
            .collect();
        let count: usize = shape.iter().product();
        let off = entry["data_offsets"].as_array().unwrap();
        let (a, b) = (off[0].as_u64().unwrap(), off[1].as_u64().unwrap());
        assert_eq!((b - a) as usize, 4 * count, "{name}");
        end_max = end_max.max(b);
        total += count;
    }
    assert_eq!(8 + n + end_max as usize, bytes.len());
    assert_eq!(
        total,
        net.summary().trainable_params + net.summary().frozen_params
    );
    assert!(header.contains_key("backbone.blocks.0.attn.query.weight"));
}

#[test]
fn a_wrong_shape_or_missing_tensor_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let device = Device::flex();
    let cfg = ModelConfig::for_preset(reinbot_model::Preset::Tiny);
    let gr1 = cfg.clone().without_rtg();
    checkpoint::save(
        &gr1.init(&device).unwrap(),
        &serde_json::Value::Null,
        &[],
        dir.path(),
    )
    .unwrap();
    let weights = dir.path().join(WEIGHTS);
    // The ReinboT network needs the RTG decoder's tensors, which a GR-1 checkpoint lacks.
    let mut net = cfg.init(&device).unwrap();
    let err = checkpoint::load_weights(&mut net, &weights)
        .unwrap_err()
        .to_string();
    assert!(err.contains("rtg_") && err.contains("missing"), "{err}");
    // A wider state encoder does not fit the stored one.
    let mut wide = gr1.clone();
    wide.embodiment.state_arm_dim = 9;
    let mut net = wide.init(&device).unwrap();
    let err = checkpoint::load_weights(&mut net, &weights)
        .unwrap_err()
        .to_string();
    assert!(err.contains("state.arm.weight"), "{err}");
    assert!(err.contains(&weights.display().to_string()), "{err}");
    // A config file with a bad field names the file and the field.
    std::fs::write(
        dir.path().join(CONFIG),
        r#"{"preset": "tiny", "backbone": {"hidden": "wide"}}"#,
    )
    .unwrap();
    let err = checkpoint::load(dir.path(), &device)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("config.json") && err.contains("hidden"),
        "{err}"
    );
}

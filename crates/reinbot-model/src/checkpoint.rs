//! Checkpoints: a directory with `model.safetensors` (weights, readable by Python's
//! `safetensors`), `config.json` (the [`ModelConfig`]) and `processor.json` (normalisation
//! statistics and whatever else the caller needs to rebuild inputs). Written to a temporary
//! directory and renamed into place, so a crash leaves the previous checkpoint whole.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};

use crate::ModelError;
use crate::config::ModelConfig;
use crate::model::ReinboT;

pub const WEIGHTS: &str = "model.safetensors";
pub const CONFIG: &str = "config.json";
pub const PROCESSOR: &str = "processor.json";

fn file_error(path: &Path, message: impl std::fmt::Display) -> ModelError {
    ModelError::File {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

/// A sibling path for staging `dir`'s replacement.
fn staging(dir: &Path, tag: &str) -> PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "checkpoint".into());
    dir.with_file_name(format!(".{name}.{tag}.{}", std::process::id()))
}

/// Writes the checkpoint directory `dir` (replacing an old one only once the new one is
/// complete). `extra` are further files (name, bytes) to store beside the weights, e.g. an
/// optimiser state.
pub fn save(
    net: &ReinboT,
    processor: &serde_json::Value,
    extra: &[(&str, Vec<u8>)],
    dir: &Path,
) -> Result<(), ModelError> {
    let tmp = staging(dir, "tmp");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| file_error(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| file_error(&tmp, e))?;
    let weights = tmp.join(WEIGHTS);
    let mut store = SafetensorsStore::from_file(&weights)
        .metadata("format", "pt")
        .metadata("producer", "reinbot");
    net.save_into(&mut store)
        .map_err(|e| file_error(&weights, e))?;
    let json = |v: &dyn erased::Json| v.to_pretty();
    let write = |name: &str, bytes: &[u8]| {
        let p = tmp.join(name);
        std::fs::write(&p, bytes).map_err(|e| file_error(&p, e))
    };
    write(CONFIG, json(net.config()).as_bytes())?;
    write(PROCESSOR, json(processor).as_bytes())?;
    for (name, bytes) in extra {
        write(name, bytes)?;
    }
    // Swap in: old → .old, tmp → dir, remove .old. A crash between the renames leaves .old,
    // which `load` does not need; the previous checkpoint is never partly overwritten.
    let old = staging(dir, "old");
    if dir.exists() {
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| file_error(&old, e))?;
        }
        std::fs::rename(dir, &old).map_err(|e| file_error(dir, e))?;
    }
    std::fs::rename(&tmp, dir).map_err(|e| file_error(dir, e))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| file_error(&old, e))?;
    }
    Ok(())
}

mod erased {
    pub trait Json {
        fn to_pretty(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn to_pretty(&self) -> String {
            serde_json::to_string_pretty(self).expect("config serialises")
        }
    }
}

/// Reads `dir/config.json`.
pub fn load_config(dir: &Path) -> Result<ModelConfig, ModelError> {
    let path = dir.join(CONFIG);
    let text = std::fs::read_to_string(&path).map_err(|e| file_error(&path, e))?;
    parse_config(&text, &path)
}

/// A model config from `config.json` text, validated; `path` names it in errors.
pub fn parse_config(text: &str, path: &Path) -> Result<ModelConfig, ModelError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    let cfg: ModelConfig = serde_path_to_error::deserialize(de)
        .map_err(|e| file_error(path, format!("field `{}`: {}", e.path(), e.inner())))?;
    cfg.validate().map_err(|e| file_error(path, e))?;
    Ok(cfg)
}

/// Reads `dir/processor.json` (null when absent).
pub fn load_processor(dir: &Path) -> Result<serde_json::Value, ModelError> {
    let path = dir.join(PROCESSOR);
    if !path.exists() {
        return Ok(serde_json::Value::Null);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| file_error(&path, e))?;
    serde_json::from_str(&text).map_err(|e| file_error(&path, e))
}

/// The checkpoint's [`reinbot_core::Processor`], with an error that says what to do when it
/// predates the stored embodiment.
pub fn processor(dir: &Path) -> Result<reinbot_core::Processor, ModelError> {
    let path = dir.join(PROCESSOR);
    let value = load_processor(dir)?;
    if value.is_null() {
        return Err(file_error(
            &path,
            "no such file: the checkpoint is incomplete",
        ));
    }
    if value.get("embodiment").is_none() {
        return Err(file_error(
            &path,
            "no `embodiment`: the checkpoint predates reinbot storing the robot's conventions; \
             train it again with this version",
        ));
    }
    serde_json::from_value(value).map_err(|e| file_error(&path, e))
}

/// Loads weights into `net`; every tensor must be present with its shape.
pub fn load_weights(net: &mut ReinboT, path: &Path) -> Result<(), ModelError> {
    if !path.exists() {
        return Err(file_error(path, "no such file"));
    }
    let mut store = SafetensorsStore::from_file(path)
        .allow_partial(true)
        .validate(false);
    let result = net.load_from(&mut store).map_err(|e| file_error(path, e))?;
    if let Some((name, _)) = result.missing.first() {
        return Err(file_error(
            path,
            format!(
                "tensor `{name}` is missing ({} missing in all; was it saved by another model \
                 variant?)",
                result.missing.len()
            ),
        ));
    }
    if let Some(e) = result.errors.first() {
        return Err(file_error(
            path,
            format!("{e} ({} mismatched in all)", result.errors.len()),
        ));
    }
    Ok(())
}

/// Rebuilds the network saved in `dir` on `device`.
pub fn load(dir: &Path, device: &Device) -> Result<ReinboT, ModelError> {
    let cfg = load_config(dir)?;
    let mut net = cfg
        .init(device)
        .map_err(|e| file_error(&dir.join(CONFIG), e))?;
    load_weights(&mut net, &dir.join(WEIGHTS))?;
    Ok(net)
}

/// A training run's directory: the final model in `RUN/model`, periodic checkpoints in
/// `RUN/checkpoints/step-NNNNNNNN/` (each complete once its `state.json` exists).
pub const RUN_FINAL: &str = "model";
pub const RUN_CHECKPOINTS: &str = "checkpoints";
pub const RUN_STATE: &str = "state.json";

/// Checkpoints of a run, newest first.
pub fn run_checkpoints(run: &Path) -> Vec<(usize, PathBuf)> {
    let mut out: Vec<(usize, PathBuf)> = std::fs::read_dir(run.join(RUN_CHECKPOINTS))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let step = name.strip_prefix("step-")?.parse().ok()?;
            e.path().join(RUN_STATE).exists().then(|| (step, e.path()))
        })
        .collect();
    out.sort_by_key(|e| std::cmp::Reverse(e.0));
    out
}

/// A model directory from a run directory (its final model, else its newest checkpoint) or a
/// model directory itself.
pub fn model_dir(path: &Path) -> Result<PathBuf, ModelError> {
    if path.join(WEIGHTS).exists() {
        return Ok(path.to_path_buf());
    }
    if path.join(RUN_FINAL).join(WEIGHTS).exists() {
        return Ok(path.join(RUN_FINAL));
    }
    run_checkpoints(path)
        .into_iter()
        .next()
        .map(|(_, p)| p)
        .ok_or_else(|| file_error(path, "no model or checkpoint found"))
}

//! Training throughput through the real data pipeline, per preset, with a frozen ViT and its
//! per-frame feature cache on and off (the baseline, run in the same call).

use std::path::Path;

use serde::Serialize;

use crate::TrainError;
use crate::config::TrainConfig;
use crate::run::{TrainOptions, train};

#[derive(Debug, Clone, Serialize)]
pub struct TrainBench {
    pub preset: String,
    pub batch: usize,
    pub steps: usize,
    /// Trainable ViT (the default for tiny/small): every frame through the ViT and backward.
    pub samples_per_s_trainable_vit: f64,
    /// Frozen ViT, features recomputed every step.
    pub samples_per_s_frozen_uncached: f64,
    /// Frozen ViT, features computed once per frame and reused.
    pub samples_per_s_frozen_cached: f64,
    pub cache_speedup: f64,
}

/// Runs `steps` steps of each configuration on `dataset` (rewarded) and reports samples/s.
pub fn bench_train(
    dataset: &Path,
    preset: reinbot_core::Preset,
    batch: usize,
    steps: usize,
    scratch: &Path,
) -> Result<TrainBench, TrainError> {
    let ds = reinbot_data::lerobot::LeRobotDataset::open(dataset)?;
    let run = |frozen: bool, cache: bool, name: &str| -> Result<f64, TrainError> {
        let mut cfg =
            TrainConfig::for_preset(preset, dataset, &scratch.join(format!("{preset}-{name}")));
        cfg.adapt_to_dataset(&ds);
        if preset == reinbot_core::Preset::Paper {
            // The benchmark has no CLIP text tower; the learned encoder stands in.
            cfg.model.text.encoder = reinbot_model::config::TextEncoderKind::Learned;
        }
        cfg.model.vision.frozen = frozen;
        cfg.data.feature_cache = cache;
        // The cache holds unshifted frames; augmentation is off in all three for a fair race.
        cfg.data.augment = false;
        cfg.optim.batch = batch;
        cfg.optim.max_steps = Some(steps);
        cfg.checkpoint_every = usize::MAX;
        cfg.val_every = usize::MAX;
        let _ = std::fs::remove_dir_all(&cfg.out);
        let s = train(&cfg, &TrainOptions::default())?;
        let _ = std::fs::remove_dir_all(&cfg.out);
        Ok(s.samples_per_s)
    };
    let trainable = run(false, false, "trainable")?;
    let uncached = run(true, false, "uncached")?;
    let cached = run(true, true, "cached")?;
    Ok(TrainBench {
        preset: preset.name().into(),
        batch,
        steps,
        samples_per_s_trainable_vit: trainable,
        samples_per_s_frozen_uncached: uncached,
        samples_per_s_frozen_cached: cached,
        cache_speedup: cached / uncached,
    })
}

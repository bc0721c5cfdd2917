//! Training throughput through the real data pipeline, per preset, with a frozen ViT and its
//! per-frame feature cache on and off (the baseline, run in the same call).

use std::path::Path;

use serde::Serialize;

use reinbot_model::bench::{cpu_seconds, peak_rss_mib};

use crate::TrainError;
use crate::config::TrainConfig;
use crate::run::{TrainOptions, train};

#[derive(Debug, Clone, Serialize)]
pub struct TrainBench {
    pub preset: reinbot_core::Preset,
    pub batch: usize,
    pub steps: usize,
    /// Trainable ViT (the default for tiny/small): every frame through the ViT and backward.
    pub samples_per_s_trainable_vit: f64,
    /// Frozen ViT, features recomputed every step.
    pub samples_per_s_frozen_uncached: f64,
    /// Frozen ViT, features computed once per frame and reused.
    pub samples_per_s_frozen_cached: f64,
    pub cache_speedup: f64,
    /// Trainable ViT on one shard (one thread driving the step): the baseline of the shards.
    pub samples_per_s_one_shard: f64,
    /// `samples_per_s_trainable_vit / samples_per_s_one_shard`.
    pub shard_speedup: f64,
    /// CPU time over wall time of the trainable-ViT run (data pipeline included).
    pub cores_busy: f64,
    /// The process's peak resident memory after the runs (MiB).
    pub peak_rss_mib: f64,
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
    let run =
        |frozen: bool, cache: bool, shards: usize, name: &str| -> Result<(f64, f64), TrainError> {
            let mut cfg =
                TrainConfig::for_preset(preset, dataset, &scratch.join(format!("{preset}-{name}")));
            cfg.fit_to_dataset(&ds)?;
            // Speed does not depend on what the weights are: random frozen encoders stand in.
            cfg.random_encoders = true;
            cfg.model.vision.frozen = frozen;
            cfg.data.feature_cache = cache;
            // The cache holds unshifted frames; augmentation is off in all three for a fair race.
            cfg.data.augment = false;
            cfg.optim.batch = batch;
            cfg.optim.max_steps = Some(steps);
            cfg.optim.shards = shards;
            cfg.checkpoint_every = usize::MAX;
            cfg.val_every = usize::MAX;
            let _ = std::fs::remove_dir_all(&cfg.out);
            let (cpu, wall) = (cpu_seconds(), std::time::Instant::now());
            let s = train(&cfg, &TrainOptions::default())?;
            let cores = (cpu_seconds() - cpu) / wall.elapsed().as_secs_f64();
            let _ = std::fs::remove_dir_all(&cfg.out);
            Ok((s.samples_per_s, cores))
        };
    let shards = TrainConfig::for_preset(preset, dataset, scratch)
        .optim
        .shards;
    let (one_shard, _) = run(false, false, 1, "one-shard")?;
    let (trainable, cores_busy) = run(false, false, shards, "trainable")?;
    let (uncached, _) = run(true, false, shards, "uncached")?;
    let (cached, _) = run(true, true, shards, "cached")?;
    Ok(TrainBench {
        preset,
        batch,
        steps,
        samples_per_s_trainable_vit: trainable,
        samples_per_s_frozen_uncached: uncached,
        samples_per_s_frozen_cached: cached,
        cache_speedup: cached / uncached,
        samples_per_s_one_shard: one_shard,
        shard_speedup: trainable / one_shard,
        cores_busy,
        peak_rss_mib: peak_rss_mib(),
    })
}

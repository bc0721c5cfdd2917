//! Timing of one training step and of batch-1 inference, per preset, on the CPU backend.
//!
//! Inference is timed two ways in the same run: the way reinbot acts (encode only the newest
//! frame of each camera, reuse the window's cached frame tokens) and the baseline that
//! re-encodes every frame of the window each step (what the PyTorch GR-1 loop does); the
//! report gives their ratio.

use std::time::Instant;

use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use serde::Serialize;

use crate::ModelError;
use crate::batch::{FrameInput, synthetic_batch};
use crate::config::ModelConfig;

#[derive(Debug, Clone, Serialize)]
pub struct ModelBench {
    pub preset: String,
    pub trainable_params: usize,
    pub frozen_params: usize,
    pub batch: usize,
    /// Frozen ViT: training read cached ViT features instead of images.
    pub train_on_cached_features: bool,
    pub train_step_ms: f64,
    pub train_samples_per_s: f64,
    /// Encode the newest frame per camera + one `act`.
    pub infer_ms: f64,
    /// Re-encode all `history` frames per camera + one `act`.
    pub infer_reencode_ms: f64,
    pub infer_speedup: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// Times `train_steps` AdamW steps at `batch` and `infer_steps` batch-1 control steps (after
/// one warm-up each); medians in milliseconds.
pub fn bench_model(
    cfg: &ModelConfig,
    batch: usize,
    train_steps: usize,
    infer_steps: usize,
) -> Result<ModelBench, ModelError> {
    let device = Device::flex().autodiff();
    device.seed(0);
    let mut net = cfg.init(&device)?;
    let summary = net.summary();
    let mut data = synthetic_batch(cfg, batch, 1, &device);
    // A frozen ViT is run once per frame and cached by the trainer; time the cached path.
    if cfg.vision.frozen {
        data.frames = data
            .frames
            .iter()
            .enumerate()
            .map(|(c, f)| net.precompute_features(f, c))
            .collect();
    }
    let mut opt = AdamWConfig::new().with_epsilon(1e-8).init();
    let mut train = Vec::new();
    for i in 0..train_steps + 1 {
        let start = Instant::now();
        let (losses, _) = net.loss(&data)?;
        let grads = GradientsParams::from_grads(losses.total.backward(), &net);
        net = opt.step(1e-4, net, grads);
        let _ = losses.total.into_scalar::<f32>();
        if i > 0 {
            train.push(start.elapsed().as_secs_f64() * 1e3);
        }
    }
    let train_step_ms = median(train);

    // Inference on the plain backend with one window.
    let net = net.valid();
    let plain = Device::flex();
    let one = synthetic_batch(cfg, 1, 0, &plain);
    let mut obs = net.observations(&one);
    let t = cfg.backbone.history;
    let images: Vec<Tensor<5>> = one
        .frames
        .iter()
        .map(|f| match f {
            FrameInput::Images(img) => img.clone(),
            FrameInput::Features(_) => unreachable!("synthetic batches carry images"),
        })
        .collect();
    let mut cached = Vec::new();
    let mut reencode = Vec::new();
    for i in 0..infer_steps + 1 {
        // reinbot: encode the newest frame, shift the window's tokens, act.
        let start = Instant::now();
        for (c, img) in images.iter().enumerate() {
            let [_, _, ch, h, w] = img.dims();
            let newest = img.clone().slice([0..1, t - 1..t, 0..ch, 0..h, 0..w]);
            let tok = net.encode_frames(newest, c);
            let [_, _, n, hid] = tok.dims();
            let old = obs.frames[c].clone().slice([0..1, 1..t, 0..n, 0..hid]);
            obs.frames[c] = Tensor::cat(vec![old, tok], 1);
        }
        let act = net.act(&obs)?;
        let _ = act.arm.into_data();
        let a = start.elapsed().as_secs_f64() * 1e3;
        // Baseline: every frame of the window again.
        let start = Instant::now();
        let full = net.observations(&one);
        let act = net.act(&full)?;
        let _ = act.arm.into_data();
        let b = start.elapsed().as_secs_f64() * 1e3;
        if i > 0 {
            cached.push(a);
            reencode.push(b);
        }
    }
    let infer_ms = median(cached);
    let infer_reencode_ms = median(reencode);
    Ok(ModelBench {
        preset: cfg.preset.name().into(),
        trainable_params: summary.trainable_params,
        frozen_params: summary.frozen_params,
        batch,
        train_on_cached_features: cfg.vision.frozen,
        train_step_ms,
        train_samples_per_s: batch as f64 / (train_step_ms / 1e3),
        infer_ms,
        infer_reencode_ms,
        infer_speedup: infer_reencode_ms / infer_ms,
    })
}

//! Timing of one training step and of batch-1 inference, per preset, on one device.
//!
//! Inference is timed two ways in the same run: the way reinbot acts (encode only the newest
//! frame of each camera, reuse the window's cached frame tokens) and the baseline that
//! re-encodes every frame of the window each step (what the PyTorch GR-1 loop does); the
//! report gives their ratio.

use std::time::Instant;

use burn::optim::AdamWConfig;
use burn::prelude::*;
use serde::Serialize;

use crate::ModelError;
use crate::batch::{FrameInput, synthetic_batch};
use crate::config::ModelConfig;
use crate::parallel::{StepPlan, loss_and_gradients, usable_shards};

#[derive(Debug, Clone, Serialize)]
pub struct ModelBench {
    pub preset: reinbot_core::Preset,
    pub trainable_params: usize,
    pub frozen_params: usize,
    pub batch: usize,
    /// Frozen ViT: training read cached ViT features instead of images.
    pub train_on_cached_features: bool,
    /// Data-parallel shards of the timed training step ([`crate::StepPlan`]).
    pub shards: usize,
    /// Windows per forward pass within a shard (None: the shard's whole part).
    pub micro_batch: Option<usize>,
    pub train_step_ms: f64,
    pub train_samples_per_s: f64,
    /// The same step on one shard (one thread driving Burn's kernels), timed in the same run.
    pub train_step_ms_one_shard: f64,
    /// `train_step_ms_one_shard / train_step_ms`.
    pub shard_speedup: f64,
    /// CPU time over wall time during the timed sharded steps: how many cores were busy.
    pub train_cores_busy: f64,
    /// The process's peak resident memory so far (MiB), read after the training steps.
    pub peak_rss_mib: f64,
    /// Encode the newest frame per camera + one `act`.
    pub infer_ms: f64,
    /// Re-encode all `history` frames per camera + one `act`.
    pub infer_reencode_ms: f64,
    pub infer_speedup: f64,
}

/// User + system CPU seconds of this process.
pub fn cpu_seconds() -> f64 {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage writes a plain struct it is given.
    let usage = unsafe {
        libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr());
        usage.assume_init()
    };
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

/// Peak resident set of this process in MiB (Linux reports kilobytes).
pub fn peak_rss_mib() -> f64 {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: as in `cpu_seconds`.
    let usage = unsafe {
        libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr());
        usage.assume_init()
    };
    usage.ru_maxrss as f64 / 1024.0
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// Times `train_steps` AdamW steps at `batch` on one shard and on `shards` (each in pieces of
/// at most `micro_batch` windows; one shard on a GPU), and `infer_steps` batch-1 control steps
/// (after one warm-up each) on `device`; medians in milliseconds, each step waited for.
pub fn bench_model(
    device: &Device,
    cfg: &ModelConfig,
    batch: usize,
    shards: usize,
    micro_batch: Option<usize>,
    train_steps: usize,
    infer_steps: usize,
) -> Result<ModelBench, ModelError> {
    let plain = device.clone();
    let device = plain.clone().autodiff();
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
    let mut timed = |shards: usize, net: &mut crate::ReinboT| -> Result<(f64, f64), ModelError> {
        let mut times = Vec::new();
        let mut cpu = 0.0;
        let mut wall = 0.0;
        for i in 0..train_steps + 1 {
            let cpu_start = cpu_seconds();
            let start = Instant::now();
            let step = loss_and_gradients(
                net,
                &data,
                &StepPlan {
                    shards,
                    micro_batch,
                    devices: Vec::new(),
                },
                i as u64,
            )?;
            *net = opt.step(1e-4, net.clone(), step.grads);
            sync(&plain)?;
            let elapsed = start.elapsed().as_secs_f64();
            if i > 0 {
                times.push(elapsed * 1e3);
                cpu += cpu_seconds() - cpu_start;
                wall += elapsed;
            }
        }
        Ok((median(times), cpu / wall))
    };
    let (train_step_ms_one_shard, _) = timed(1, &mut net)?;
    let shards = if crate::device::is_cpu(&plain) {
        usable_shards(&net, shards)
    } else {
        1
    };
    let (train_step_ms, train_cores_busy) = timed(shards, &mut net)?;
    let peak_rss_mib = peak_rss_mib();

    // Inference on the plain backend with one window.
    let net = net.valid();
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
        preset: cfg.preset,
        trainable_params: summary.trainable_params,
        frozen_params: summary.frozen_params,
        batch,
        train_on_cached_features: cfg.vision.frozen,
        shards,
        micro_batch,
        train_step_ms,
        train_samples_per_s: batch as f64 / (train_step_ms / 1e3),
        train_step_ms_one_shard,
        shard_speedup: train_step_ms_one_shard / train_step_ms,
        train_cores_busy,
        peak_rss_mib,
        infer_ms,
        infer_reencode_ms,
        infer_speedup: infer_reencode_ms / infer_ms,
    })
}

/// Waits for the device's queued work (a GPU runs asynchronously; the CPU backend does not).
fn sync(device: &Device) -> Result<(), ModelError> {
    device.sync().map_err(|e| ModelError::Device {
        device: format!("{device:?}"),
        message: format!("{e:?}"),
    })
}

/// One matrix product's throughput on the CPU backend, the ceiling a network made of such
/// products runs under.
#[derive(Debug, Clone, Serialize)]
pub struct MatmulRate {
    /// `[m, k] · [k, n]`.
    pub shape: [usize; 3],
    pub gflops: f64,
}

/// GFLOP/s (2·m·k·n per product) of `[m, k] · [k, n]` on the CPU backend, the median of
/// `reps` products after one warm-up. burn-flex runs eagerly, so a product is done when the
/// call returns.
pub fn matmul_rate(m: usize, k: usize, n: usize, reps: usize) -> MatmulRate {
    let device = Device::flex();
    device.seed(0);
    let uniform = burn::tensor::Distribution::Uniform(-1.0, 1.0);
    let a = Tensor::<2>::random([m, k], uniform, &device);
    let b = Tensor::<2>::random([k, n], uniform, &device);
    let mut times = Vec::new();
    for i in 0..reps.max(1) + 1 {
        let start = Instant::now();
        let c = a.clone().matmul(b.clone());
        let elapsed = start.elapsed().as_secs_f64();
        drop(c);
        if i > 0 {
            times.push(elapsed);
        }
    }
    MatmulRate {
        shape: [m, k, n],
        gflops: 2.0 * (m * k * n) as f64 / median(times) / 1e9,
    }
}

/// The products one batched control step of `cfg` is made of, for `envs` windows: the
/// backbone's q/k/v, output and MLP projections over every input token of every window (the
/// bulk of its matrix work), then one large square product, the best the kernels do here.
pub fn control_step_matmuls(cfg: &ModelConfig, envs: usize) -> Vec<[usize; 3]> {
    let layout = cfg.layout().without_image_queries();
    let rows = envs * cfg.backbone.history * layout.inputs_per_step();
    let h = cfg.backbone.hidden;
    let mlp = h * cfg.backbone.mlp_ratio;
    vec![
        [rows, h, 3 * h],
        [rows, h, h],
        [rows, h, mlp],
        [rows, mlp, h],
        [1024, 1024, 1024],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_control_step_products_span_every_input_token_of_every_window() {
        let cfg = ModelConfig::for_preset(reinbot_core::Preset::Small);
        let shapes = control_step_matmuls(&cfg, 20);
        // small: 10 steps of 22 input tokens each, hidden 128, MLP 512.
        let rows = 20 * 10 * cfg.layout().without_image_queries().inputs_per_step();
        assert_eq!(rows, 4400);
        assert_eq!(shapes[0], [rows, 128, 384]);
        assert_eq!(shapes[2], [rows, 128, 512]);
        assert_eq!(shapes[3], [rows, 512, 128]);
        assert_eq!(*shapes.last().unwrap(), [1024, 1024, 1024]);
        let rate = matmul_rate(16, 8, 4, 2);
        assert_eq!(rate.shape, [16, 8, 4]);
        assert!(rate.gflops.is_finite() && rate.gflops > 0.0);
    }
}

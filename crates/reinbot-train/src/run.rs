//! The training run: seeded batches, the AdamW step with warm-up + cosine and global clipping,
//! validation on held-out episodes, JSON-lines metrics, atomic checkpoints (the last K kept)
//! and exact resumption.
//!
//! Every random draw is a function of (seed, step): the window order of an epoch, the random
//! shifts, the CVAE noise and the dropout masks (one stream per shard, seeded each step).
//! Resuming at step s therefore replays exactly what an uninterrupted run does from step s.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::module::Module;
use burn::prelude::*;
use indicatif::{ProgressBar, ProgressStyle};
use reinbot_model::checkpoint;
use reinbot_model::{ReinboT, TrainBatch};
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::config::TrainConfig;
use crate::data::{DROPOUT, TrainData, stream};
use crate::features::FeatureSource;
use crate::optim::{AdamW, learning_rate};
use reinbot_model::{StepGradients, loss_and_gradients};

pub use reinbot_model::checkpoint::{
    RUN_CHECKPOINTS as CHECKPOINTS, RUN_FINAL as FINAL, RUN_STATE as STATE,
};
pub const METRICS: &str = "metrics.jsonl";
pub const OPTIMIZER: &str = "optimizer.safetensors";

#[derive(Debug, Clone, Default)]
pub struct TrainOptions {
    /// Continue from the run directory's latest checkpoint.
    pub resume: bool,
    pub progress: bool,
    /// Stop after this many steps of this invocation (tests; a "crash" at a known point).
    pub stop_after: Option<usize>,
    /// Where the step runs (`cpu` by default); with several devices each batch is split over
    /// them. Not part of the run's config: a run resumes, and its checkpoints load, anywhere.
    pub device: reinbot_core::Devices,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunState {
    pub step: usize,
    pub total_steps: usize,
    pub seed: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub run_dir: PathBuf,
    pub steps: usize,
    pub total_steps: usize,
    pub train_windows: usize,
    pub val_windows: usize,
    /// Train loss (total) of each step run by this invocation.
    pub losses: Vec<f32>,
    pub first_val_loss: Option<f32>,
    pub last_val_loss: Option<f32>,
    pub samples_per_s: f64,
    pub seconds: f64,
}

fn step_dir(run: &Path, step: usize) -> PathBuf {
    run.join(CHECKPOINTS).join(format!("step-{step:08}"))
}

pub use reinbot_model::checkpoint::{model_dir, run_checkpoints as checkpoints};

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(|e| TrainError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| TrainError::io(path, e))
}

struct Metrics {
    file: std::fs::File,
}

impl Metrics {
    /// Opens `metrics.jsonl`, dropping lines past `keep_until` (a resumed run rewrites them).
    fn open(path: &Path, keep_until: Option<usize>) -> Result<Self, TrainError> {
        let kept = match (keep_until, std::fs::read_to_string(path)) {
            (Some(step), Ok(text)) => text
                .lines()
                .filter(|l| {
                    serde_json::from_str::<serde_json::Value>(l)
                        .ok()
                        .and_then(|v| v["step"].as_u64())
                        .is_some_and(|s| s as usize <= step)
                })
                .map(|l| format!("{l}\n"))
                .collect::<String>(),
            _ => String::new(),
        };
        write_atomic(path, kept.as_bytes())?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| TrainError::io(path, e))?;
        Ok(Self { file })
    }
    fn log(&mut self, v: serde_json::Value) {
        let _ = writeln!(self.file, "{v}");
    }
}

fn loss_map(values: &[(&str, f32)]) -> serde_json::Value {
    serde_json::Value::Object(
        values
            .iter()
            .map(|(k, v)| (k.to_string(), serde_json::json!(v)))
            .collect(),
    )
}

/// The network a fresh run starts from on `device`: seeded initial weights, or `init_from`'s
/// weights (fine-tuning), drawn on the CPU whatever the device, so a seed gives the same
/// network everywhere.
pub fn initial_network(cfg: &TrainConfig, device: &Device) -> Result<ReinboT, TrainError> {
    let model_cfg = cfg.resolved_model()?;
    // A CPU network is drawn where it lives: moving it would change its tensors' layout.
    let on_cpu = reinbot_model::device::is_cpu(device);
    let host = if on_cpu {
        device.clone()
    } else {
        Device::flex().autodiff()
    };
    host.seed(cfg.seed);
    let mut net = model_cfg.init(&host)?;
    if let Some(init) = &cfg.init_from {
        let dir = model_dir(init)?;
        checkpoint::load_weights(&mut net, &dir.join(checkpoint::WEIGHTS))?;
        tracing::info!("starting from {}", dir.display());
    } else if let Some(dir) = &model_cfg.vision.weights {
        reinbot_model::encoders::load_vision_weights(&mut net, &host)?;
        tracing::info!("frozen ViT from {}", dir.display());
    }
    Ok(if on_cpu {
        net
    } else {
        reinbot_model::move_to(net, device)
    })
}

/// Runs (or resumes) training as `cfg` says.
pub fn train(cfg: &TrainConfig, opts: &TrainOptions) -> Result<RunSummary, TrainError> {
    let mut t = Trainer::open(cfg, &opts.device)?;
    let (mut net, mut opt, mut step, resumed) = t.starting_point(opts.resume)?;
    let mut metrics = Metrics::open(
        &t.run.join(METRICS),
        Some(step).filter(|_| resumed.is_some()),
    )?;
    let bar = if opts.progress {
        ProgressBar::new(t.total as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps {msg} [{elapsed} < {eta}]")
            .expect("template"),
    );
    bar.set_position(step as u64);

    let start = Instant::now();
    let mut losses = Vec::new();
    let mut first_val = None;
    let mut last_val = None;
    let mut done_here = 0usize;
    t.last_good = resumed;
    while step < t.total {
        if opts.stop_after.is_some_and(|n| done_here >= n) {
            break;
        }
        let s = match t.step(net, &mut opt, step) {
            Ok(s) => s,
            Err(e) => {
                bar.abandon();
                return Err(e);
            }
        };
        net = s.net;
        step += 1;
        done_here += 1;
        losses.push(s.loss);
        let sps = (done_here * t.batch) as f64 / start.elapsed().as_secs_f64().max(1e-9);
        if step % cfg.log_every.max(1) == 0 || step == t.total || step == 1 {
            metrics.log(serde_json::json!({"kind": "train", "step": step, "epoch": s.epoch, "lr": s.lr, "grad_norm": s.grad_norm, "samples_per_s": sps, "loss": loss_map(&s.values)}));
        }
        bar.set_position(step as u64);
        bar.set_message(format!(
            "loss {:.4} lr {:.2e} {sps:.1} samples/s",
            s.loss, s.lr
        ));
        if (step % cfg.val_every.max(1) == 0 || step == t.total)
            && let Some((v, terms)) = t.validate(&net.valid())?
        {
            first_val.get_or_insert(v);
            last_val = Some(v);
            metrics.log(serde_json::json!({"kind": "val", "step": step, "loss": terms}));
        }
        if step % cfg.checkpoint_every.max(1) == 0 || step == t.total {
            t.checkpoint(&net, &opt, step)?;
        }
    }
    bar.finish_and_clear();
    if step == t.total {
        t.finish(&net)?;
    }
    let seconds = start.elapsed().as_secs_f64();
    Ok(RunSummary {
        run_dir: t.run.clone(),
        steps: step,
        total_steps: t.total,
        train_windows: t.data.train.len(),
        val_windows: t.val_windows.len(),
        samples_per_s: (done_here * t.batch) as f64 / seconds.max(1e-9),
        losses,
        first_val_loss: first_val,
        last_val_loss: last_val,
        seconds,
    })
}

/// How well the predicted total RTG fits its target over valid steps: R² = 1 − SSE / SST.
#[derive(Debug, Default)]
struct RtgFit {
    n: f64,
    sum: f64,
    sum_sq: f64,
    sse: f64,
}

impl RtgFit {
    /// Adds the total (first) RTG value of every valid step: `pred` and `target` [b, t, d],
    /// `valid` [b, t].
    fn add(
        &mut self,
        pred: &Tensor<3>,
        target: &Tensor<3>,
        valid: &Tensor<2>,
    ) -> Result<(), TrainError> {
        let host = |t: Tensor<3>| -> Result<Vec<f32>, TrainError> {
            let [b, s, _] = t.dims();
            t.slice([0..b, 0..s, 0..1])
                .into_data()
                .try_to_vec::<f32>()
                .map_err(|e| TrainError::Data(format!("{e:?}")))
        };
        let (p, y) = (host(pred.clone())?, host(target.clone())?);
        let v = valid
            .clone()
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| TrainError::Data(format!("{e:?}")))?;
        for ((p, y), v) in p.iter().zip(&y).zip(&v) {
            if *v > 0.5 {
                let (p, y) = (*p as f64, *y as f64);
                self.n += 1.0;
                self.sum += y;
                self.sum_sq += y * y;
                self.sse += (y - p).powi(2);
            }
        }
        Ok(())
    }

    /// `None` without steps or without variance in the targets.
    fn r2(&self) -> Option<f64> {
        let sst = self.sum_sq - self.sum * self.sum / self.n.max(1.0);
        (self.n > 1.0 && sst > 1e-12).then(|| 1.0 - self.sse / sst)
    }
}

/// What one optimiser step did.
struct StepOutcome {
    net: ReinboT,
    loss: f32,
    values: Vec<(&'static str, f32)>,
    lr: f64,
    grad_norm: f64,
    epoch: usize,
}

/// A run's fixed parts: the data, the schedule, the device, where batch features come from
/// and where checkpoints go.
struct Trainer<'a> {
    cfg: &'a TrainConfig,
    model_cfg: reinbot_model::ModelConfig,
    run: PathBuf,
    data: TrainData,
    features: FeatureSource,
    batch: usize,
    per_epoch: usize,
    total: usize,
    warmup: usize,
    /// The autodiff device holding the parameters (the first of `plan.devices`).
    device: Device,
    plan: reinbot_model::StepPlan,
    processor_json: serde_json::Value,
    val_windows: Vec<usize>,
    /// The newest complete checkpoint (named when the loss diverges).
    last_good: Option<PathBuf>,
}

impl<'a> Trainer<'a> {
    fn open(cfg: &'a TrainConfig, devices: &reinbot_core::Devices) -> Result<Self, TrainError> {
        let model_cfg = cfg.resolved_model()?;
        let opened: Vec<Device> = reinbot_model::device::open_all(devices)?
            .into_iter()
            .map(Device::autodiff)
            .collect();
        if !devices.is_cpu() {
            tracing::info!("training on {devices}");
        }
        let run = cfg.out.clone();
        std::fs::create_dir_all(run.join(CHECKPOINTS)).map_err(|e| TrainError::io(&run, e))?;
        write_atomic(&run.join("config.toml"), cfg.to_toml().as_bytes())?;
        let data = TrainData::open(cfg, &model_cfg)?;
        let batch = cfg.optim.batch.max(1);
        if data.train.len() < batch {
            return Err(TrainError::Data(format!(
                "{} training windows, fewer than one batch of {batch}",
                data.train.len()
            )));
        }
        let per_epoch = data.train.len() / batch;
        let total = cfg
            .optim
            .max_steps
            .unwrap_or(((cfg.optim.epochs * per_epoch as f64).ceil() as usize).max(1));
        let warmup = (cfg.optim.warmup_epochs * per_epoch as f64).round() as usize;
        let processor_json =
            serde_json::to_value(&data.processor).map_err(|e| TrainError::Data(e.to_string()))?;
        let features = FeatureSource::new(cfg, &model_cfg, &data)?;
        let val_windows = data.val.iter().copied().take(cfg.val_windows).collect();
        Ok(Self {
            cfg,
            model_cfg,
            run,
            data,
            features,
            batch,
            per_epoch,
            total,
            warmup,
            device: opened[0].clone(),
            plan: cfg
                .optim
                .step_plan(if opened.len() > 1 { opened } else { Vec::new() }),
            processor_json,
            val_windows,
            last_good: None,
        })
    }

    /// The network, optimiser and step to start from: the newest checkpoint when resuming,
    /// else [`initial_network`] and a fresh optimiser. Also the checkpoint resumed from.
    fn starting_point(
        &self,
        resume: bool,
    ) -> Result<(ReinboT, AdamW, usize, Option<PathBuf>), TrainError> {
        let resumed = if resume {
            checkpoints(&self.run).into_iter().next()
        } else {
            None
        };
        Ok(match resumed {
            Some((step, dir)) => {
                let mut net = self.model_cfg.init(&self.device)?;
                checkpoint::load_weights(&mut net, &dir.join(checkpoint::WEIGHTS))?;
                let opt = AdamW::load(
                    &self.cfg.optim,
                    &dir.join(OPTIMIZER),
                    &self.device.clone().inner(),
                )?;
                tracing::info!("resuming {} at step {step}", self.run.display());
                (net, opt, step, Some(dir))
            }
            None => (
                initial_network(self.cfg, &self.device)?,
                AdamW::new(&self.cfg.optim),
                0,
                None,
            ),
        })
    }

    /// One optimiser step on the batch of step `step`.
    fn step(&self, net: ReinboT, opt: &mut AdamW, step: usize) -> Result<StepOutcome, TrainError> {
        let epoch = step / self.per_epoch;
        let pos = step % self.per_epoch;
        let order = self.data.epoch_order(epoch);
        let windows = &order[pos * self.batch..(pos + 1) * self.batch];
        // The forward pass's random draws (dropout) come from (seed, step), one stream per shard.
        let forward_seed: u64 = rand::Rng::random(&mut stream(self.cfg.seed, DROPOUT, step as u64));
        let inner = self.device.clone().inner();
        let frozen_view = self.features.caches_frames().then(|| net.valid());
        let mut batch: TrainBatch = self.features.batch(
            &self.data,
            frozen_view.as_ref(),
            windows,
            step as u64,
            self.cfg.data.augment,
            &self.device,
            &inner,
            Tensor::from_inner,
        )?;
        batch.targets.advantage = step >= self.cfg.model.loss.advantage_warmup_steps;
        let StepGradients { values, grads } =
            loss_and_gradients(&net, &batch, &self.plan, forward_seed)?;
        let loss = values[0].1;
        if !loss.is_finite() {
            return Err(TrainError::Diverged(format!(
                "the loss became {loss} at step {step} ({}); stopped. The last good checkpoint is {}",
                values
                    .iter()
                    .map(|(k, v)| format!("{k} {v}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                self.last_good
                    .as_ref()
                    .map_or("none (no checkpoint written yet)".into(), |p| p
                        .display()
                        .to_string())
            )));
        }
        let lr = learning_rate(step, self.cfg.optim.lr, self.warmup, self.total);
        let (net, grad_norm) = opt.step(net, grads, lr, self.cfg.optim.clip_norm);
        Ok(StepOutcome {
            net,
            loss,
            values,
            lr,
            grad_norm,
            epoch,
        })
    }

    /// The mean loss terms over the held-out windows (`None` without any).
    fn validate(
        &self,
        net: &reinbot_model::ReinboT,
    ) -> Result<Option<(f32, serde_json::Value)>, TrainError> {
        if self.val_windows.is_empty() {
            return Ok(None);
        }
        let plain = self.device.clone().inner();
        let mut sums: HashMap<&'static str, f64> = HashMap::new();
        let mut batches = 0usize;
        let mut fit = RtgFit::default();
        for (i, chunk) in self.val_windows.chunks(self.batch).enumerate() {
            let mut batch = self.features.batch(
                &self.data,
                Some(net),
                chunk,
                u64::MAX - i as u64,
                false,
                &plain,
                &plain,
                |t| t,
            )?;
            // Held-out losses are plain means, comparable between weighted and plain runs.
            batch.targets.advantage = false;
            let (losses, out) = net.loss(&batch)?;
            for (k, v) in losses.values() {
                *sums.entry(k).or_default() += v as f64;
            }
            if let (Some(pred), Some(target)) = (&out.rtg, &batch.targets.rtg) {
                fit.add(&pred.rtg, target, &batch.targets.valid)?;
            }
            batches += 1;
        }
        let mut mean: Vec<(&str, f32)> = [
            "total",
            "rtg",
            "rtg_weighted",
            "arm",
            "gripper",
            "image",
            "kl",
        ]
        .iter()
        .filter_map(|k| sums.get(k).map(|v| (*k, (*v / batches as f64) as f32)))
        .collect();
        if let Some(r2) = fit.r2() {
            mean.push(("rtg_r2", r2 as f32));
        }
        let total = mean
            .iter()
            .find(|(k, _)| *k == "total")
            .map_or(f32::NAN, |x| x.1);
        Ok(Some((total, loss_map(&mean))))
    }

    /// Writes the checkpoint of `step` and prunes the old ones.
    fn checkpoint(&mut self, net: &ReinboT, opt: &AdamW, step: usize) -> Result<(), TrainError> {
        let dir = step_dir(&self.run, step);
        save_checkpoint(
            net,
            opt,
            &self.processor_json,
            &RunState {
                step,
                total_steps: self.total,
                seed: self.cfg.seed,
            },
            &dir,
        )?;
        self.last_good = Some(dir);
        prune(&self.run, self.cfg.keep_last.max(1))
    }

    /// The final model (`RUN/model`) and the loss curves (`RUN/loss.png`).
    fn finish(&self, net: &ReinboT) -> Result<(), TrainError> {
        checkpoint::save(
            &net.valid(),
            &self.processor_json,
            &[],
            &self.run.join(FINAL),
        )?;
        if let Ok(img) = crate::plot::loss_figure(
            &self.run.join(METRICS),
            &format!(
                "{} · {} · {}",
                self.run.display(),
                self.cfg.variant,
                self.cfg.reward_mode
            ),
        ) {
            let _ = reinbot_core::image::write_png(&self.run.join("loss.png"), &img);
        }
        Ok(())
    }
}

/// Writes a training checkpoint: the model directory plus optimiser and run state, all
/// staged and renamed into place by [`checkpoint::save`].
pub fn save_checkpoint(
    net: &ReinboT,
    opt: &AdamW,
    processor: &serde_json::Value,
    state: &RunState,
    dir: &Path,
) -> Result<(), TrainError> {
    let opt_tmp = dir.with_extension("optimizer.tmp");
    opt.save(&opt_tmp)?;
    let opt_bytes = std::fs::read(&opt_tmp).map_err(|e| TrainError::io(&opt_tmp, e))?;
    let _ = std::fs::remove_file(&opt_tmp);
    let state_bytes =
        serde_json::to_vec_pretty(state).map_err(|e| TrainError::Data(e.to_string()))?;
    // Fault injection for the crash test: die after the weights of this checkpoint are
    // staged but before it is renamed into place.
    let crash = std::env::var("REINBOT_CRASH_IN_CHECKPOINT")
        .ok()
        .and_then(|s| s.parse::<usize>().ok());
    if crash == Some(state.step) {
        let staged = dir.with_file_name(format!(".crash-{}", state.step));
        std::fs::create_dir_all(&staged).map_err(|e| TrainError::io(&staged, e))?;
        std::fs::write(staged.join(checkpoint::WEIGHTS), b"partial")
            .map_err(|e| TrainError::io(&staged, e))?;
        std::process::abort();
    }
    checkpoint::save(
        &net.valid(),
        processor,
        &[(OPTIMIZER, opt_bytes), (STATE, state_bytes)],
        dir,
    )?;
    Ok(())
}

fn prune(run: &Path, keep: usize) -> Result<(), TrainError> {
    for (_, dir) in checkpoints(run).into_iter().skip(keep) {
        std::fs::remove_dir_all(&dir).map_err(|e| TrainError::io(&dir, e))?;
    }
    Ok(())
}

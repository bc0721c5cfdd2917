//! The training run: seeded batches, the AdamW step with warm-up + cosine and global clipping,
//! validation on held-out episodes, JSON-lines metrics, atomic checkpoints (the last K kept)
//! and exact resumption.
//!
//! Every random draw is a function of (seed, step): the window order of an epoch, the random
//! shifts, the CVAE noise and Burn's dropout RNG (re-seeded each step). Resuming at step s
//! therefore replays exactly what an uninterrupted run does from step s.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::prelude::*;
use indicatif::{ProgressBar, ProgressStyle};
use reinbot_model::checkpoint;
use reinbot_model::{ReinboT, TrainBatch};
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::config::TrainConfig;
use crate::data::{DROPOUT, TrainData, stream};
use crate::optim::{AdamW, learning_rate};

pub const CHECKPOINTS: &str = "checkpoints";
pub const FINAL: &str = "model";
pub const METRICS: &str = "metrics.jsonl";
pub const OPTIMIZER: &str = "optimizer.safetensors";
pub const STATE: &str = "state.json";

#[derive(Debug, Clone, Default)]
pub struct TrainOptions {
    /// Continue from the run directory's latest checkpoint.
    pub resume: bool,
    pub progress: bool,
    /// Stop after this many steps of this invocation (tests; a "crash" at a known point).
    pub stop_after: Option<usize>,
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

/// Checkpoints of a run, newest first.
pub fn checkpoints(run: &Path) -> Vec<(usize, PathBuf)> {
    let mut out: Vec<(usize, PathBuf)> = std::fs::read_dir(run.join(CHECKPOINTS))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let step = name.strip_prefix("step-")?.parse().ok()?;
            e.path().join(STATE).exists().then(|| (step, e.path()))
        })
        .collect();
    out.sort_by(|a, b| b.0.cmp(&a.0));
    out
}

/// A model directory from a run directory (its final model, else its newest checkpoint) or a
/// model directory itself.
pub fn model_dir(path: &Path) -> Result<PathBuf, TrainError> {
    if path.join(checkpoint::WEIGHTS).exists() {
        return Ok(path.to_path_buf());
    }
    if path.join(FINAL).join(checkpoint::WEIGHTS).exists() {
        return Ok(path.join(FINAL));
    }
    checkpoints(path)
        .into_iter()
        .next()
        .map(|(_, p)| p)
        .ok_or_else(|| {
            TrainError::Data(format!("{}: no model or checkpoint found", path.display()))
        })
}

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

/// The network a fresh run starts from: seeded initial weights, or `init_from`'s weights
/// (fine-tuning).
pub fn initial_network(cfg: &TrainConfig, device: &Device) -> Result<ReinboT, TrainError> {
    let model_cfg = cfg.resolved_model()?;
    device.seed(cfg.seed);
    let mut net = model_cfg.init(device)?;
    if let Some(init) = &cfg.init_from {
        let dir = model_dir(init)?;
        checkpoint::load_weights(&mut net, &dir.join(checkpoint::WEIGHTS))?;
        tracing::info!("starting from {}", dir.display());
    }
    Ok(net)
}

/// Runs (or resumes) training as `cfg` says.
pub fn train(cfg: &TrainConfig, opts: &TrainOptions) -> Result<RunSummary, TrainError> {
    let model_cfg = cfg.resolved_model()?;
    let run = cfg.out.clone();
    std::fs::create_dir_all(run.join(CHECKPOINTS)).map_err(|e| TrainError::io(&run, e))?;
    write_atomic(&run.join("config.toml"), cfg.to_toml().as_bytes())?;
    let data = TrainData::open(cfg, &model_cfg)?;
    let b = cfg.optim.batch.max(1);
    if data.train.len() < b {
        return Err(TrainError::Data(format!(
            "{} training windows, fewer than one batch of {b}",
            data.train.len()
        )));
    }
    let per_epoch = data.train.len() / b;
    let total = cfg
        .optim
        .max_steps
        .unwrap_or(((cfg.optim.epochs * per_epoch as f64).ceil() as usize).max(1));
    let warmup = (cfg.optim.warmup_epochs * per_epoch as f64).round() as usize;
    let device = Device::flex().autodiff();
    let processor_json =
        serde_json::to_value(&data.processor).map_err(|e| TrainError::Data(e.to_string()))?;

    // Start: resume, fine-tune from a checkpoint, or fresh weights.
    let mut net: ReinboT;
    let mut opt;
    let mut step = 0;
    let resumed = if opts.resume {
        checkpoints(&run).into_iter().next()
    } else {
        None
    };
    if let Some((s, dir)) = &resumed {
        net = model_cfg.init(&device)?;
        checkpoint::load_weights(&mut net, &dir.join(checkpoint::WEIGHTS))?;
        opt = AdamW::load(&cfg.optim, &dir.join(OPTIMIZER), &device.clone().inner())?;
        step = *s;
        tracing::info!("resuming {} at step {s}", run.display());
    } else {
        net = initial_network(cfg, &device)?;
        opt = AdamW::new(&cfg.optim);
    }
    let mut metrics = Metrics::open(&run.join(METRICS), Some(step).filter(|_| resumed.is_some()))?;

    // Frozen ViT: features per (camera, episode, frame), computed once.
    let cache_features = model_cfg.vision.frozen && cfg.data.feature_cache;
    let feature_cache: Mutex<HashMap<(usize, usize, usize), Vec<f32>>> = Mutex::new(HashMap::new());
    // A pretrained text encoder: its features for every distinct instruction, once.
    let text_features: Option<HashMap<String, Vec<f32>>> =
        if model_cfg.text.encoder == reinbot_model::config::TextEncoderKind::Pretrained {
            let mut instructions: Vec<String> = data.loader.dataset().tasks().to_vec();
            instructions.push(String::new());
            Some(pretrained_text_features(
                &instructions,
                model_cfg.text.feature_dim,
            )?)
        } else {
            None
        };

    let bar = if opts.progress {
        ProgressBar::new(total as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps {msg} [{elapsed} < {eta}]")
            .expect("template"),
    );
    bar.set_position(step as u64);

    let val_windows: Vec<usize> = data.val.iter().copied().take(cfg.val_windows).collect();
    let validate = |net: &ReinboT| -> Result<Option<(f32, serde_json::Value)>, TrainError> {
        if val_windows.is_empty() {
            return Ok(None);
        }
        let plain = Device::flex();
        let mut sums: HashMap<&'static str, f64> = HashMap::new();
        let mut batches = 0usize;
        for (i, chunk) in val_windows.chunks(b).enumerate() {
            let feats = |c: usize, ids: &[Option<(usize, usize)>]| {
                features_for(net, &data, &feature_cache, c, ids, &plain)
            };
            let feats_ref: Option<
                &dyn Fn(usize, &[Option<(usize, usize)>]) -> Result<Tensor<3>, TrainError>,
            > = if cache_features { Some(&feats) } else { None };
            let (batch, _) = data.batch(
                chunk,
                u64::MAX - i as u64,
                false,
                feats_ref,
                text_features.as_ref(),
                &plain,
            )?;
            let (losses, _) = net.loss(&batch)?;
            for (k, v) in losses.values() {
                *sums.entry(k).or_default() += v as f64;
            }
            batches += 1;
        }
        let mean: Vec<(&str, f32)> = ["total", "rtg", "arm", "gripper", "image", "kl"]
            .iter()
            .filter_map(|k| sums.get(k).map(|v| (*k, (*v / batches as f64) as f32)))
            .collect();
        let total = mean
            .iter()
            .find(|(k, _)| *k == "total")
            .map_or(f32::NAN, |x| x.1);
        Ok(Some((total, loss_map(&mean))))
    };

    let start = Instant::now();
    let mut losses = Vec::new();
    let mut first_val = None;
    let mut last_val = None;
    let mut done_here = 0usize;
    let mut last_good: Option<PathBuf> = resumed.map(|r| r.1);
    while step < total {
        if opts.stop_after.is_some_and(|n| done_here >= n) {
            break;
        }
        let epoch = step / per_epoch;
        let pos = step % per_epoch;
        let order = data.epoch_order(epoch);
        let windows = &order[pos * b..(pos + 1) * b];
        // Dropout draws from Burn's global RNG: re-seed it from (seed, step).
        device.seed(rand::Rng::random(&mut stream(
            cfg.seed,
            DROPOUT,
            step as u64,
        )));
        let inner = device.clone().inner();
        let frozen_view = cache_features.then(|| net.valid());
        let feats = |c: usize, ids: &[Option<(usize, usize)>]| {
            let view = frozen_view.as_ref().expect("a frozen view when caching");
            features_for(view, &data, &feature_cache, c, ids, &inner).map(Tensor::from_inner)
        };
        let feats_ref: Option<
            &dyn Fn(usize, &[Option<(usize, usize)>]) -> Result<Tensor<3>, TrainError>,
        > = if cache_features { Some(&feats) } else { None };
        let (batch, _): (TrainBatch, _) = data.batch(
            windows,
            step as u64,
            cfg.data.augment,
            feats_ref,
            text_features.as_ref(),
            &device,
        )?;
        let (l, _) = net.loss(&batch)?;
        let values = l.values();
        let total_loss = values[0].1;
        if !total_loss.is_finite() {
            bar.abandon();
            return Err(TrainError::Diverged(format!(
                "the loss became {total_loss} at step {step} ({}); stopped. The last good checkpoint is {}",
                values
                    .iter()
                    .map(|(k, v)| format!("{k} {v}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                last_good
                    .as_ref()
                    .map_or("none (no checkpoint written yet)".into(), |p| p
                        .display()
                        .to_string())
            )));
        }
        let lr = learning_rate(step, cfg.optim.lr, warmup, total);
        let grads = GradientsParams::from_grads(l.total.backward(), &net);
        let (next, norm) = opt.step(net, grads, lr, cfg.optim.clip_norm);
        net = next;
        step += 1;
        done_here += 1;
        losses.push(total_loss);
        let sps = (done_here * b) as f64 / start.elapsed().as_secs_f64().max(1e-9);
        if step % cfg.log_every.max(1) == 0 || step == total || step == 1 {
            metrics.log(serde_json::json!({"kind": "train", "step": step, "epoch": epoch, "lr": lr, "grad_norm": norm, "samples_per_s": sps, "loss": loss_map(&values)}));
        }
        bar.set_position(step as u64);
        bar.set_message(format!(
            "loss {total_loss:.4} lr {lr:.2e} {sps:.1} samples/s"
        ));
        if step % cfg.val_every.max(1) == 0 || step == total {
            if let Some((v, terms)) = validate(&net.valid())? {
                first_val.get_or_insert(v);
                last_val = Some(v);
                metrics.log(serde_json::json!({"kind": "val", "step": step, "loss": terms}));
            }
        }
        if step % cfg.checkpoint_every.max(1) == 0 || step == total {
            let dir = step_dir(&run, step);
            save_checkpoint(
                &net,
                &opt,
                &processor_json,
                &RunState {
                    step,
                    total_steps: total,
                    seed: cfg.seed,
                },
                &dir,
            )?;
            last_good = Some(dir);
            prune(&run, cfg.keep_last.max(1))?;
        }
    }
    bar.finish_and_clear();
    if step == total {
        checkpoint::save(&net.valid(), &processor_json, &[], &run.join(FINAL))?;
        if let Ok(img) = crate::plot::loss_figure(
            &run.join(METRICS),
            &format!(
                "{} · {} · {}",
                run.display(),
                cfg.variant.name(),
                cfg.reward_mode
            ),
        ) {
            let _ = reinbot_sim::image_io::write_png(&run.join("loss.png"), &img);
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    Ok(RunSummary {
        run_dir: run,
        steps: step,
        total_steps: total,
        train_windows: data.train.len(),
        val_windows: val_windows.len(),
        samples_per_s: (done_here * b) as f64 / seconds.max(1e-9),
        losses,
        first_val_loss: first_val,
        last_val_loss: last_val,
        seconds,
    })
}

/// MiniLM sentence features (from `target/pretrained/all-MiniLM-L6-v2` or
/// `$REINBOT_MINILM_DIR`; `reinbot model fetch-minilm` puts them there) for `instructions`.
pub fn pretrained_text_features(
    instructions: &[String],
    dim: usize,
) -> Result<HashMap<String, Vec<f32>>, TrainError> {
    let dir = reinbot_model::minilm::default_dir(Path::new("."));
    if dim != 384 {
        return Err(TrainError::Config {
            path: "model.text.feature_dim".into(),
            message: format!(
                "{dim}, but the built-in pretrained text encoder (all-MiniLM-L6-v2) gives 384"
            ),
        });
    }
    if !dir.join("model.safetensors").exists() {
        return Err(TrainError::Data(format!(
            "model.text.encoder = \"pretrained\" needs MiniLM in {}; run `reinbot model fetch-minilm`",
            dir.display()
        )));
    }
    let m = reinbot_model::minilm::MiniLm::load(&dir, &Device::flex())?;
    let mut out = HashMap::new();
    for chunk in instructions.chunks(32) {
        let refs: Vec<&str> = chunk.iter().map(String::as_str).collect();
        let e: Vec<f32> = m
            .embed(&refs)
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| TrainError::Data(format!("{e:?}")))?;
        for (i, s) in chunk.iter().enumerate() {
            out.insert(s.clone(), e[i * 384..(i + 1) * 384].to_vec());
        }
    }
    Ok(out)
}

/// Cached ViT features for the frames `ids` of camera `c` ([n, 1 + patches, width]; zeros
/// for padded slots), computing the missing ones in one batch.
fn features_for(
    net: &ReinboT,
    data: &TrainData,
    cache: &Mutex<HashMap<(usize, usize, usize), Vec<f32>>>,
    c: usize,
    ids: &[Option<(usize, usize)>],
    device: &Device,
) -> Result<Tensor<3>, TrainError> {
    let cam = &net.config().cameras[c];
    let [h, w] = cam.size;
    let missing: Vec<(usize, usize)> = {
        let have = cache.lock().expect("cache lock");
        let mut m: Vec<(usize, usize)> = ids
            .iter()
            .flatten()
            .copied()
            .filter(|(e, f)| !have.contains_key(&(c, *e, *f)))
            .collect();
        m.sort();
        m.dedup();
        m
    };
    for chunk in missing.chunks(64) {
        let mut pixels = Vec::with_capacity(chunk.len() * 3 * h * w);
        for &(e, f) in chunk {
            let ep = data.loader.episode(e)?;
            let img = ep
                .images
                .get(&cam.key)
                .and_then(|v| v.get(f))
                .ok_or_else(|| {
                    TrainError::Data(format!("episode {e} frame {f} has no `{}`", cam.key))
                })?;
            crate::processor::image_chw(img, cam.size, (0, 0), &mut pixels)?;
        }
        let images =
            Tensor::<4>::from_data(TensorData::new(pixels, [chunk.len(), 3, h, w]), device);
        let feats = net.vision.features(images, c);
        let [n, p, width] = feats.dims();
        let v: Vec<f32> = feats
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| TrainError::Data(format!("{e:?}")))?;
        let mut have = cache.lock().expect("cache lock");
        for (i, &(e, f)) in chunk.iter().enumerate().take(n) {
            have.insert((c, e, f), v[i * p * width..(i + 1) * p * width].to_vec());
        }
    }
    let patches = (h / net.config().vision.patch) * (w / net.config().vision.patch) + 1;
    let width = net.config().vision.width;
    let have = cache.lock().expect("cache lock");
    let mut out = Vec::with_capacity(ids.len() * patches * width);
    for id in ids {
        match id {
            Some((e, f)) => out.extend_from_slice(&have[&(c, *e, *f)]),
            None => out.extend(std::iter::repeat_n(0.0, patches * width)),
        }
    }
    Ok(Tensor::from_data(
        TensorData::new(out, [ids.len(), patches, width]),
        device,
    ))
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

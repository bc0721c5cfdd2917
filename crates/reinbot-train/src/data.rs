//! Training data: the episode split, seeded sampling of windows, and assembling a batch of
//! windows into the network's tensors (normalised, augmented, with RTG or RWR targets).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use burn::prelude::*;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use reinbot_core::processor::{Processor, image_chw};
use reinbot_data::cache_budget::{auto_budget, available_memory, decoded_bytes};
use reinbot_data::episode::{ACTION, ENV_STATE, STATE};
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_data::window::{Window, WindowLoader, WindowSpec};
use reinbot_model::Targets;
use reinbot_model::{FrameInput, ModelConfig, TrainBatch};
use reinbot_model::{LanguageInput, words_batch};

use crate::TrainError;
use crate::config::{Stage, TrainConfig, Variant};
use crate::processor::processor_from_dataset;
use crate::targets::{episode_rewards, episode_rtg, rwr_weights};

/// A seeded ChaCha stream for (seed, purpose, index): the same numbers on every run and
/// platform, and independent of how many were drawn before (so resuming is exact).
pub fn stream(seed: u64, purpose: u64, index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ purpose.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    rng.set_stream(index);
    rng
}

pub const SHUFFLE: u64 = 1;
pub const AUGMENT: u64 = 2;
pub const NOISE: u64 = 3;
pub const DROPOUT: u64 = 4;

/// (episode, frame) of a history slot; `None` at padding.
pub type FrameId = Option<(usize, usize)>;

/// Cached ViT features of camera `c` for some frames ([n, 1 + patches, width]).
pub type FrameFeatures<'a> = &'a dyn Fn(usize, &[FrameId]) -> Result<Tensor<3>, TrainError>;

/// An episode's return-to-go (ReinboT) and discounted returns (RWR), shared by its windows.
type EpisodeTargets = (Arc<Vec<f32>>, Arc<Vec<f32>>);

/// One window on the host, before batching.
struct Sample {
    instruction: String,
    state_arm: Vec<f32>,
    gripper_open: Vec<i64>,
    /// `[t, scene_dim]` normalised scene state (empty without a scene token).
    scene: Vec<f32>,
    valid: Vec<f32>,
    /// Per camera `[t, 3, h, w]`, or empty when features come from the cache.
    images: Vec<Vec<f32>>,
    /// (episode, frame) of each history slot, for the feature cache.
    frames: Vec<FrameId>,
    arm: Vec<f32>,
    gripper: Vec<f32>,
    present: Vec<f32>,
    future: Vec<Vec<f32>>,
    future_present: Vec<f32>,
    rtg: Vec<f32>,
    /// Per history slot: 1 where the slot's episode succeeds (0 at padding).
    outcome: Vec<f32>,
    returns: Vec<f32>,
}

/// Per-episode values derived once: RTG targets and discounted returns.
#[derive(Default)]
struct Derived {
    rtg: HashMap<usize, Arc<Vec<f32>>>,
    returns: HashMap<usize, Arc<Vec<f32>>>,
}

pub struct TrainData {
    pub loader: WindowLoader,
    pub processor: Processor,
    pub train: Vec<usize>,
    pub val: Vec<usize>,
    pub train_episodes: usize,
    pub val_episodes: usize,
    model: ModelConfig,
    cfg: TrainConfig,
    derived: Mutex<Derived>,
}

/// The dataset's cameras the network does not read: never decoded. A blind network on a
/// two-camera dataset otherwise spends most of its first epoch decoding frames it drops.
fn unread_cameras(ds: &LeRobotDataset, model: &ModelConfig) -> Vec<String> {
    let unread: Vec<String> = ds
        .features()
        .iter()
        .filter(|(k, f)| f.is_visual() && !model.cameras.iter().any(|c| &c.key == k))
        .map(|(k, _)| k.clone())
        .collect();
    if !unread.is_empty() {
        tracing::info!(
            "not decoding the cameras the network does not read: {}",
            unread.join(", ")
        );
    }
    unread
}

/// The decoded-episode cache's size in bytes: the configured `cache_mb`, or enough for the
/// episodes that go in (up to half the available memory). Logged, with a warning when the
/// data will not fit, because a cache that thrashes slows training many times over.
fn episode_cache_budget(
    ds: &LeRobotDataset,
    cfg: &TrainConfig,
    keep: impl Fn(usize) -> bool,
    unread: &[String],
) -> usize {
    let decoded = decoded_bytes(ds, keep, |k| !unread.iter().any(|u| u == k));
    let available = available_memory();
    let budget = match cfg.data.cache_mb {
        Some(mb) => mb << 20,
        None => auto_budget(decoded, available),
    };
    let mb = |b: usize| b >> 20;
    tracing::info!(
        "episode cache {} MB for {} MB of decoded episodes ({})",
        mb(budget),
        mb(decoded),
        available.map_or("available memory unknown".to_string(), |a| format!(
            "{} MB available",
            mb(a)
        ))
    );
    if budget < decoded {
        tracing::warn!(
            "{}: the episode cache ({} MB) holds {:.0}% of the decoded episodes ({} MB), so \
             random windows will re-read episodes from disk; raise data.cache_mb or free memory",
            cfg.data.dataset.display(),
            mb(budget),
            100.0 * budget as f64 / decoded as f64,
            mb(decoded)
        );
    }
    budget
}

impl TrainData {
    pub fn open(cfg: &TrainConfig, model: &ModelConfig) -> Result<Self, TrainError> {
        let ds = LeRobotDataset::open(&cfg.data.dataset)?;
        let processor = processor_from_dataset(&ds, cfg, model)?;
        let n = ds.episodes().len();
        // Fine-tuning keeps the language-annotated episodes only.
        let mut keep: Vec<bool> = (0..n)
            .map(|i| {
                let stage = cfg.stage == Stage::Pretrain
                    || ds.episodes()[i].tasks.iter().any(|t| !t.trim().is_empty());
                let sources = &cfg.data.sources;
                let meta = ds.episode_meta(i);
                stage
                    && (sources.is_empty() || sources.contains(&meta.source))
                    && (!cfg.data.successful_only || meta.success)
            })
            .collect();
        let mut eps: Vec<usize> = (0..n).filter(|&i| keep[i]).collect();
        if let Some(fraction) = cfg.data.top_fraction {
            eps = crate::filter::top_by_return(&ds, &eps, cfg, fraction)?;
            keep = vec![false; n];
            for &i in &eps {
                keep[i] = true;
            }
        }
        if eps.is_empty() {
            return Err(TrainError::Data(format!(
                "{}: no episodes to train on for stage {:?}",
                cfg.data.dataset.display(),
                cfg.stage
            )));
        }
        eps.shuffle(&mut stream(cfg.seed, 0, 0));
        let n_val = if eps.len() >= 2 {
            ((eps.len() as f64 * cfg.data.val_fraction).round() as usize).clamp(1, eps.len() - 1)
        } else {
            0
        };
        let val_eps: Vec<usize> = eps[..n_val].to_vec();
        let spec = WindowSpec {
            history: model.backbone.history,
            chunk: model.embodiment.chunk,
            future: model.image_decoder.as_ref().map_or(1, |d| d.future),
        };
        let unread = unread_cameras(&ds, model);
        let budget = episode_cache_budget(&ds, cfg, |i| keep[i], &unread);
        let loader = WindowLoader::new(ds, spec, budget, |i| keep[i]).skipping(unread);
        let (mut train, mut val) = (Vec::new(), Vec::new());
        for w in 0..loader.len() {
            let (e, _) = loader.position(w);
            if val_eps.contains(&e) {
                val.push(w);
            } else {
                train.push(w);
            }
        }
        Ok(Self {
            loader,
            processor,
            train,
            val,
            train_episodes: eps.len() - n_val,
            val_episodes: n_val,
            model: model.clone(),
            cfg: cfg.clone(),
            derived: Mutex::new(Derived::default()),
        })
    }

    /// The training windows of `epoch` in their seeded order.
    pub fn epoch_order(&self, epoch: usize) -> Vec<usize> {
        let mut order = self.train.clone();
        order.shuffle(&mut stream(self.cfg.seed, SHUFFLE, epoch as u64));
        order
    }

    fn derived(&self, w: &Window) -> Result<EpisodeTargets, TrainError> {
        let e = w.episode_index;
        {
            let d = self.derived.lock().expect("derived lock");
            if let (Some(r), Some(g)) = (d.rtg.get(&e), d.returns.get(&e)) {
                return Ok((r.clone(), g.clone()));
            }
        }
        let rtg = match self.cfg.variant {
            Variant::Reinbot => episode_rtg(&w.episode, self.cfg.reward_mode, self.cfg.components)?,
            _ => Vec::new(),
        };
        let returns = match self.cfg.variant {
            Variant::Rwr => reinbot_core::returns::discounted_return(
                &episode_rewards(&w.episode, self.cfg.reward_mode)?,
                self.cfg.rwr_gamma as f32,
            ),
            _ => Vec::new(),
        };
        let mut d = self.derived.lock().expect("derived lock");
        let r = d.rtg.entry(e).or_insert_with(|| Arc::new(rtg)).clone();
        let g = d
            .returns
            .entry(e)
            .or_insert_with(|| Arc::new(returns))
            .clone();
        Ok((r, g))
    }

    /// The window's scene-state rows, normalised (zeros at padding); empty without a scene
    /// token.
    fn scene_history(&self, w: &Window, valid: &[bool]) -> Result<Vec<f32>, TrainError> {
        let d = self.processor.scene_len();
        if d == 0 {
            return Ok(Vec::new());
        }
        let (rows, _) = w.column(ENV_STATE).ok_or_else(|| {
            TrainError::Data(format!("episode {} has no `{ENV_STATE}`", w.episode_index))
        })?;
        let t = w.spec.history;
        if rows.len() != t * d {
            return Err(TrainError::Data(format!(
                "episode {}: `{ENV_STATE}` has {} values per frame, the model's scene token {d}",
                w.episode_index,
                rows.len() / t.max(1)
            )));
        }
        let mut out = Vec::with_capacity(t * d);
        for (i, ok) in valid.iter().enumerate() {
            if *ok {
                out.extend(self.processor.scene(&rows[i * d..(i + 1) * d]));
            } else {
                out.extend(std::iter::repeat_n(0.0, d));
            }
        }
        Ok(out)
    }

    fn sample(
        &self,
        window: usize,
        rng: &mut ChaCha8Rng,
        augment: bool,
        with_images: &[bool],
    ) -> Result<Sample, TrainError> {
        let w = self.loader.window(window)?;
        let p = &self.processor;
        let t = w.spec.history;
        let k = w.spec.chunk;
        let (states, valid) = w.column(STATE).ok_or_else(|| {
            TrainError::Data(format!("episode {} has no `{STATE}`", w.episode_index))
        })?;
        let sdim = states.len() / t;
        let mut state_arm = Vec::new();
        let mut gripper_open = Vec::new();
        for i in 0..t {
            let (arm, open) = p.state(&states[i * sdim..(i + 1) * sdim]);
            state_arm.extend(if valid[i] {
                arm
            } else {
                vec![0.0; p.state_mean.len()]
            });
            gripper_open.push(if valid[i] { open } else { 0 });
        }
        let scene = self.scene_history(&w, &valid)?;
        let (actions, present) = w.chunks(ACTION).ok_or_else(|| {
            TrainError::Data(format!("episode {} has no `{ACTION}`", w.episode_index))
        })?;
        let adim = p.action_dim();
        let mut arm = Vec::new();
        let mut gripper = Vec::new();
        for j in 0..t * k {
            let (a, g) = p.action(&actions[j * adim..(j + 1) * adim]);
            arm.extend(if present[j] {
                a
            } else {
                vec![0.0; p.action_mean.len()]
            });
            gripper.push(if present[j] { g } else { 0.0 });
        }
        let future_frames = w.future_frames();
        let mut images = Vec::new();
        let mut future = Vec::new();
        for (c, cam) in self.model.cameras.iter().enumerate() {
            let fit = p.camera_fit(c);
            let frames = w.episode.images.get(&cam.key).ok_or_else(|| {
                TrainError::Data(format!(
                    "episode {} has no images `{}`",
                    w.episode_index, cam.key
                ))
            })?;
            let pad = *self.cfg.data.shift_pad.get(c).unwrap_or(&0) as i32;
            let shift = if augment && pad > 0 {
                (rng.random_range(-pad..=pad), rng.random_range(-pad..=pad))
            } else {
                (0, 0)
            };
            let blank = vec![0.0f32; 3 * cam.size[0] * cam.size[1]];
            let put = |slot: Option<usize>, out: &mut Vec<f32>, shift| -> Result<(), TrainError> {
                match slot {
                    Some(i) => {
                        image_chw(&frames[i], cam.size, fit, shift, out);
                        Ok(())
                    }
                    None => {
                        out.extend_from_slice(&blank);
                        Ok(())
                    }
                }
            };
            let mut now = Vec::new();
            if with_images[c] {
                for slot in &w.history {
                    put(*slot, &mut now, shift)?;
                }
            }
            images.push(now);
            let mut ahead = Vec::new();
            if self.model.image_decoder.is_some() {
                for slot in &future_frames {
                    put(*slot, &mut ahead, (0, 0))?;
                }
            }
            future.push(ahead);
        }
        let (rtg_ep, returns_ep) = self.derived(&w)?;
        let d = if rtg_ep.is_empty() {
            0
        } else {
            rtg_ep.len() / w.episode.len()
        };
        let mut rtg = Vec::new();
        let mut returns = Vec::new();
        for slot in &w.history {
            match slot {
                Some(i) => {
                    rtg.extend(rtg_ep[i * d..(i + 1) * d].iter().map(|g| g / p.rtg_scale));
                    returns.push(returns_ep.get(*i).copied().unwrap_or(0.0));
                }
                None => {
                    rtg.extend(std::iter::repeat_n(0.0, d));
                    returns.push(0.0);
                }
            }
        }
        Ok(Sample {
            instruction: w.episode.instruction.clone(),
            state_arm,
            gripper_open,
            scene,
            valid: valid.iter().map(|v| *v as i32 as f32).collect(),
            images,
            frames: w
                .history
                .iter()
                .map(|s| s.map(|i| (w.episode_index, i)))
                .collect(),
            arm,
            gripper,
            present: present.iter().map(|v| *v as i32 as f32).collect(),
            future,
            future_present: future_frames
                .iter()
                .map(|f| f.is_some() as i32 as f32)
                .collect(),
            rtg,
            outcome: w
                .history
                .iter()
                .map(|s| (s.is_some() && w.episode.meta.success) as u8 as f32)
                .collect(),
            returns,
        })
    }

    /// Assembles `windows` into a batch on `device`. `step_seed` drives augmentation and the
    /// CVAE noise; `features` supplies cached ViT features per camera when given.
    pub fn batch(
        &self,
        windows: &[usize],
        step_seed: u64,
        augment: bool,
        features: Option<FrameFeatures<'_>>,
        text: Option<&HashMap<String, Vec<f32>>>,
        device: &Device,
    ) -> Result<(TrainBatch, Vec<Vec<FrameId>>), TrainError> {
        let with_images: Vec<bool> = self
            .model
            .cameras
            .iter()
            .map(|_| features.is_none())
            .collect();
        let samples: Vec<Sample> = windows
            .par_iter()
            .enumerate()
            .map(|(i, &w)| {
                let mut rng = stream(
                    self.cfg.seed,
                    AUGMENT,
                    step_seed.wrapping_mul(4096) + i as u64,
                );
                self.sample(w, &mut rng, augment, &with_images)
            })
            .collect::<Result<_, _>>()?;
        let b = samples.len();
        let m = &self.model;
        let (t, k) = (m.backbone.history, m.embodiment.chunk);
        let sa = m.embodiment.state_arm_dim;
        let aa = m.embodiment.action_arm_dim;
        let cat = |f: &dyn Fn(&Sample) -> &Vec<f32>| -> Vec<f32> {
            samples.iter().flat_map(|s| f(s).iter().copied()).collect()
        };
        let f3 = |v: Vec<f32>, s: [usize; 3]| Tensor::<3>::from_data(TensorData::new(v, s), device);
        let f2 = |v: Vec<f32>, s: [usize; 2]| Tensor::<2>::from_data(TensorData::new(v, s), device);
        let instructions: Vec<&str> = samples.iter().map(|s| s.instruction.as_str()).collect();
        let language = match m.text.encoder {
            reinbot_model::config::TextEncoderKind::Learned => {
                words_batch(&instructions, &m.text, device)
            }
            reinbot_model::config::TextEncoderKind::Pretrained
            | reinbot_model::config::TextEncoderKind::Random => {
                let table = text.ok_or_else(|| TrainError::Config {
                    path: "model.text.encoder".into(),
                    message: "pretrained text needs its feature table".into(),
                })?;
                let owned: Vec<String> = instructions.iter().map(|s| s.to_string()).collect();
                pretrained_language(table, &owned, m.text.feature_dim, device)?
            }
        };
        let valid = cat(&|s| &s.valid);
        let mut frames = Vec::new();
        for (c, cam) in m.cameras.iter().enumerate() {
            let [h, w] = cam.size;
            frames.push(match features {
                Some(f) => {
                    let ids: Vec<FrameId> = samples
                        .iter()
                        .flat_map(|s| s.frames.iter().copied())
                        .collect();
                    let feat = f(c, &ids)?;
                    let [_, n, width] = feat.dims();
                    FrameInput::Features(feat.reshape([b, t, n, width]))
                }
                None => FrameInput::Images(
                    Tensor::<1>::from_data(
                        TensorData::new(cat(&|s| &s.images[c]), [b * t * 3 * h * w]),
                        device,
                    )
                    .reshape([b, t, 3, h, w]),
                ),
            });
        }
        let future = if m.image_decoder.is_some() {
            m.cameras
                .iter()
                .enumerate()
                .map(|(c, cam)| {
                    let [h, w] = cam.size;
                    Tensor::<1>::from_data(
                        TensorData::new(cat(&|s| &s.future[c]), [b * t * 3 * h * w]),
                        device,
                    )
                    .reshape([b, t, 3, h, w])
                })
                .collect()
        } else {
            Vec::new()
        };
        let rtg = match (&m.rtg, self.cfg.variant) {
            (Some(r), Variant::Reinbot) => Some(f3(cat(&|s| &s.rtg), [b, t, r.dim])),
            _ => None,
        };
        let outcome = match (&m.rtg, self.cfg.variant) {
            (Some(r), Variant::Reinbot) if r.predicts_outcome() => {
                Some(f3(cat(&|s| &s.outcome), [b, t, 1]))
            }
            _ => None,
        };
        let action_weight = match self.cfg.variant {
            Variant::Rwr => Some(f2(
                rwr_weights(&cat(&|s| &s.returns), &valid, self.cfg.rwr_weighting),
                [b, t],
            )),
            _ => None,
        };
        let mut noise_rng = stream(self.cfg.seed, NOISE, step_seed);
        let latent = m.cvae.latent;
        let noise: Vec<f32> = (0..b * t * latent)
            .map(|_| rand_distr::Distribution::sample(&rand_distr::StandardNormal, &mut noise_rng))
            .collect();
        let gripper_open: Vec<i64> = samples
            .iter()
            .flat_map(|s| s.gripper_open.iter().copied())
            .collect();
        let ids = samples.iter().map(|s| s.frames.clone()).collect();
        Ok((
            TrainBatch {
                language,
                state_arm: f3(cat(&|s| &s.state_arm), [b, t, sa]),
                gripper_open: Tensor::<2, Int>::from_data(
                    TensorData::new(gripper_open, [b, t]),
                    device,
                ),
                scene: m
                    .embodiment
                    .scene_dim
                    .map(|d| f3(cat(&|s| &s.scene), [b, t, d])),
                frames,
                targets: Targets {
                    valid: f2(valid, [b, t]),
                    rtg,
                    rtg_scale: self.processor.rtg_scale as f64,
                    outcome,
                    arm: Tensor::<1>::from_data(
                        TensorData::new(cat(&|s| &s.arm), [b * t * k * aa]),
                        device,
                    )
                    .reshape([b, t, k, aa]),
                    gripper_open: f3(cat(&|s| &s.gripper), [b, t, k]),
                    chunk_present: f3(cat(&|s| &s.present), [b, t, k]),
                    future,
                    future_present: f2(cat(&|s| &s.future_present), [b, t]),
                    action_weight,
                    advantage: true,
                },
                style_noise: Some(f2(noise, [b * t, latent])),
            },
            ids,
        ))
    }
}

/// Language as the batch needs it when the encoder is pretrained: cached features per
/// distinct instruction.
pub fn pretrained_language(
    features: &HashMap<String, Vec<f32>>,
    instructions: &[String],
    dim: usize,
    device: &Device,
) -> Result<LanguageInput, TrainError> {
    let mut v: Vec<f32> = Vec::with_capacity(instructions.len() * dim);
    for s in instructions {
        v.extend(
            features
                .get(s)
                .ok_or_else(|| TrainError::Data(format!("no text features for {s:?}")))?,
        );
    }
    Ok(LanguageInput::Features(Tensor::from_data(
        TensorData::new(v, [instructions.len(), dim]),
        device,
    )))
}

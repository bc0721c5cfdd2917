//! The trained network at test time (Alg. 1): one batched forward pass per control step for
//! many independent slots (environments, robots), each keeping its own observation window —
//! every frame is encoded once, when it arrives — and its own chunk execution. No return is
//! given and no reward is read. Evaluation and the policy server both drive it.

use std::collections::VecDeque;
use std::path::Path;

use burn::prelude::*;
use reinbot_core::{ChunkExecution, Image, Processor};

use crate::config::TextEncoderKind;
use crate::model::Observations;
use crate::text::{LanguageInput, words_batch};
use crate::{ModelError, ReinboT, checkpoint};

/// Per-slot memory of the network policy: the window's frame tokens (each frame encoded
/// once, when it arrives), states, and pending or overlapping chunks.
struct Slot {
    instruction: String,
    frames: Vec<VecDeque<Tensor<2>>>,
    states: VecDeque<(Vec<f32>, i64)>,
    /// Normalised scene-state rows (empty without a scene token).
    scenes: VecDeque<Vec<f32>>,
    queued: VecDeque<Vec<f32>>,
    /// (step made, chunk) for temporal ensembling.
    chunks: VecDeque<(usize, Vec<Vec<f32>>)>,
    step: usize,
    last_plan: Option<Plan>,
}

/// What one forward pass predicted for a slot: shown by evaluation recordings.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The slot's step at which it was made.
    pub step: usize,
    /// The predicted ReturnToGo vector (total first), in the dataset's units; empty for
    /// policies without an RTG head.
    pub rtg: Vec<f32>,
    /// The predicted chunk of raw actions, the first to be executed now.
    pub chunk: Vec<Vec<f32>>,
}

pub struct NetworkPolicy {
    pub net: ReinboT,
    pub processor: Processor,
    pub execution: ChunkExecution,
    /// Threads a batched forward pass is split over (slots in contiguous parts; one core's
    /// worth of Burn's kernels each). Default: one per core on the CPU, one on a GPU.
    pub shards: usize,
    device: Device,
    slots: Vec<Option<Slot>>,
    rtg: Vec<f32>,
    /// Pretrained text features per instruction (models with a pretrained text encoder).
    text: std::collections::HashMap<String, Vec<f32>>,
}

fn image_tensor(
    img: &Image,
    size: [usize; 2],
    fit: reinbot_core::CameraFit,
    device: &Device,
) -> Result<Tensor<3>, ModelError> {
    let mut v = Vec::with_capacity(3 * size[0] * size[1]);
    reinbot_core::processor::image_chw(img, size, fit, (0, 0), &mut v);
    Ok(
        Tensor::<1>::from_data(TensorData::new(v, [3 * size[0] * size[1]]), device)
            .reshape([3, size[0], size[1]]),
    )
}

impl NetworkPolicy {
    /// Loads a model directory or a run directory (its final model) onto `device` (a
    /// checkpoint loads on any device, whichever it was trained on).
    pub fn load(
        path: &Path,
        slots: usize,
        execution: ChunkExecution,
        device: reinbot_core::DeviceSpec,
    ) -> Result<Self, ModelError> {
        let dir = checkpoint::model_dir(path)?;
        let device = crate::device::open(device)?;
        let net = checkpoint::load(&dir, &device)?;
        let processor = checkpoint::processor(&dir)?;
        Ok(Self::new(net, processor, slots, execution, device))
    }

    pub fn new(
        net: ReinboT,
        processor: Processor,
        slots: usize,
        execution: ChunkExecution,
        device: Device,
    ) -> Self {
        Self {
            net,
            processor,
            execution,
            // A GPU runs the whole batch at once; threads only help Burn's CPU kernels.
            shards: if crate::device::is_cpu(&device) {
                rayon::current_num_threads()
            } else {
                1
            },
            device,
            slots: (0..slots).map(|_| None).collect(),
            rtg: Vec::new(),
            text: Default::default(),
        }
    }

    fn language(&mut self, instructions: &[&str]) -> Result<LanguageInput, ModelError> {
        let cfg = &self.net.config().text;
        if cfg.encoder == TextEncoderKind::Learned {
            return Ok(words_batch(instructions, cfg, &self.device));
        }
        let missing: Vec<String> = instructions
            .iter()
            .filter(|s| !self.text.contains_key(**s))
            .map(|s| s.to_string())
            .collect();
        if !missing.is_empty() {
            let f = crate::encoders::sentence_features(cfg, &missing)?;
            self.text.extend(f);
        }
        let dim = cfg.feature_dim;
        let v: Vec<f32> = instructions
            .iter()
            .flat_map(|s| self.text[*s].iter().copied())
            .collect();
        Ok(LanguageInput::Features(Tensor::from_data(
            TensorData::new(v, [instructions.len(), dim]),
            &self.device,
        )))
    }

    /// Appends each slot's newest observation to its window: the frames of every camera
    /// (`images[i][c]`, model camera order) are encoded now, all slots of a camera in one batch;
    /// `states[i]` is the raw state row, `scenes[i]` the raw scene-state row (only read, and
    /// then required, when the network has a scene-state token; pass `&[]` otherwise).
    pub fn observe(
        &mut self,
        slots: &[usize],
        images: &[Vec<&Image>],
        states: &[&[f32]],
        scenes: &[&[f32]],
    ) -> Result<(), ModelError> {
        let cfg = self.net.config().clone();
        let t = cfg.backbone.history;
        for (i, &s) in slots.iter().enumerate() {
            if self.slots.get(s).is_none_or(|x| x.is_none()) {
                return Err(ModelError::Input(format!("slot {s} was not begun")));
            }
            let need = self.processor.state_len_needed();
            if states[i].len() < need {
                return Err(ModelError::Input(format!(
                    "the state has {} values; the policy's embodiment has {need} (state_dim)",
                    states[i].len()
                )));
            }
            let scene_len = self.processor.scene_len();
            if scene_len > 0 && scenes.get(i).is_none_or(|row| row.len() < scene_len) {
                return Err(ModelError::Input(format!(
                    "the model reads a scene state of {scene_len} values; got {}",
                    scenes
                        .get(i)
                        .map_or("none".to_string(), |r| r.len().to_string())
                )));
            }
        }
        for (c, cam) in cfg.cameras.iter().enumerate() {
            let mut imgs = Vec::with_capacity(slots.len());
            for per in images {
                let img = per.get(c).ok_or_else(|| {
                    ModelError::Input(format!("no image for camera `{}`", cam.key))
                })?;
                imgs.push(image_tensor(
                    img,
                    cam.size,
                    self.processor.camera_fit(c),
                    &self.device,
                )?);
            }
            let tokens = self.net.vision.encode(Tensor::stack(imgs, 0), c); // [b, latents + 1, h]
            let [_, n, h] = tokens.dims();
            for (i, &s) in slots.iter().enumerate() {
                let slot = self.slots[s].as_mut().expect("checked above");
                slot.frames[c]
                    .push_back(tokens.clone().slice([i..i + 1, 0..n, 0..h]).reshape([n, h]));
                if slot.frames[c].len() > t {
                    slot.frames[c].pop_front();
                }
            }
        }
        for (i, &s) in slots.iter().enumerate() {
            let state = self.processor.state(states[i]);
            let slot = self.slots[s].as_mut().expect("checked above");
            slot.states.push_back(state);
            if slot.states.len() > t {
                slot.states.pop_front();
            }
            if self.processor.scene_len() > 0 {
                slot.scenes.push_back(self.processor.scene(scenes[i]));
                if slot.scenes.len() > t {
                    slot.scenes.pop_front();
                }
            }
        }
        Ok(())
    }

    /// Starts a fresh window for `slot` with `instruction`.
    pub fn reset_slot(&mut self, slot: usize, instruction: &str) {
        if slot >= self.slots.len() {
            self.slots.resize_with(slot + 1, || None);
        }
        self.slots[slot] = Some(Slot {
            instruction: instruction.to_string(),
            frames: self
                .net
                .config()
                .cameras
                .iter()
                .map(|_| VecDeque::new())
                .collect(),
            states: VecDeque::new(),
            scenes: VecDeque::new(),
            queued: VecDeque::new(),
            chunks: VecDeque::new(),
            step: 0,
            last_plan: None,
        });
    }

    /// One batched forward pass for `slots`: each slot's predicted chunk of raw actions.
    pub fn plan(&mut self, slots: &[usize]) -> Result<Vec<Vec<Vec<f32>>>, ModelError> {
        let cfg = self.net.config().clone();
        let t = cfg.backbone.history;
        let b = slots.len();
        let h = cfg.backbone.hidden;
        let per_frame = cfg.resampler.latents + 1;
        let mut state_arm = Vec::with_capacity(b * t * cfg.embodiment.state_arm_dim);
        let scene_dim = cfg.embodiment.scene_dim.unwrap_or(0);
        let mut scene = Vec::with_capacity(b * t * scene_dim);
        let mut open = Vec::with_capacity(b * t);
        let mut valid = Vec::with_capacity(b * t);
        let mut frames: Vec<Vec<Tensor<2>>> = vec![Vec::new(); cfg.cameras.len()];
        let mut instructions = Vec::new();
        for &s in slots {
            let slot = self.slots[s].as_ref().expect("slot begun");
            let have = slot.states.len();
            let pad = t - have;
            for _ in 0..pad {
                state_arm.extend(std::iter::repeat_n(0.0, cfg.embodiment.state_arm_dim));
                open.push(0);
                valid.push(false);
            }
            for (arm, o) in &slot.states {
                state_arm.extend(arm);
                open.push(*o);
                valid.push(true);
            }
            if scene_dim > 0 {
                scene.extend(std::iter::repeat_n(0.0, pad * scene_dim));
                for row in &slot.scenes {
                    scene.extend(row);
                }
            }
            for (c, deque) in slot.frames.iter().enumerate() {
                for _ in 0..pad {
                    frames[c].push(Tensor::zeros([per_frame, h], &self.device));
                }
                frames[c].extend(deque.iter().cloned());
            }
            instructions.push(slot.instruction.clone());
        }
        let refs: Vec<&str> = instructions.iter().map(String::as_str).collect();
        let language = self.language(&refs)?;
        let d = &self.device;
        let obs = Observations {
            language,
            state_arm: Tensor::<1>::from_data(
                TensorData::new(state_arm, [b * t * cfg.embodiment.state_arm_dim]),
                d,
            )
            .reshape([b, t, cfg.embodiment.state_arm_dim]),
            gripper_open: Tensor::<1, Int>::from_data(TensorData::new(open, [b * t]), d)
                .reshape([b, t]),
            scene: cfg.embodiment.scene_dim.map(|width| {
                Tensor::<1>::from_data(TensorData::new(scene, [b * t * width]), d)
                    .reshape([b, t, width])
            }),
            frames: frames
                .into_iter()
                .map(|f| Tensor::stack::<3>(f, 0).reshape([b, t, per_frame, h]))
                .collect(),
            valid: Tensor::<1, Bool>::from_bool(TensorData::new(valid, [b * t]), d).reshape([b, t]),
        };
        let act = crate::parallel::act_in_shards(&self.net, &obs, self.shards)?;
        let k = cfg.embodiment.chunk;
        let a = cfg.embodiment.action_arm_dim;
        let arm: Vec<f32> = act
            .arm
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| ModelError::Input(format!("{e:?}")))?;
        let grip: Vec<f32> = act
            .gripper_open
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| ModelError::Input(format!("{e:?}")))?;
        let mut rtg_rows: Vec<Vec<f32>> = vec![Vec::new(); b];
        if let Some(r) = act.rtg {
            let d = r.dims()[1];
            let v: Vec<f32> = r
                .into_data()
                .try_to_vec::<f32>()
                .map_err(|e| ModelError::Input(format!("{e:?}")))?;
            let scale = self.processor.rtg_scale;
            self.rtg.extend(v.chunks(d).map(|row| row[0] * scale));
            for (out, row) in rtg_rows.iter_mut().zip(v.chunks(d)) {
                *out = row.iter().map(|x| x * scale).collect();
            }
        }
        let chunks: Vec<Vec<Vec<f32>>> = (0..b)
            .map(|i| {
                (0..k)
                    .map(|j| {
                        let off = (i * k + j) * a;
                        self.processor
                            .to_action(&arm[off..off + a], grip[i * k + j])
                    })
                    .collect()
            })
            .collect();
        for ((&s, rtg), chunk) in slots.iter().zip(rtg_rows).zip(&chunks) {
            let slot = self.slots[s].as_mut().expect("slot begun");
            slot.last_plan = Some(Plan {
                step: slot.step,
                rtg,
                chunk: chunk.clone(),
            });
        }
        Ok(chunks)
    }

    /// The latest forward pass's prediction for `slot` (none before its first).
    pub fn last_plan(&self, slot: usize) -> Option<&Plan> {
        self.slots.get(slot)?.as_ref()?.last_plan.as_ref()
    }

    /// Appends each slot's newest observation and returns each slot's action for this step
    /// under the policy's chunk execution (re-planning, in one batched forward pass, only the
    /// slots that need a new chunk).
    pub fn step(
        &mut self,
        slots: &[usize],
        images: &[Vec<&Image>],
        states: &[&[f32]],
        scenes: &[&[f32]],
    ) -> Result<Vec<Vec<f32>>, ModelError> {
        let chunk_len = self.net.config().embodiment.chunk;
        self.observe(slots, images, states, scenes)?;
        let need: Vec<usize> = slots
            .iter()
            .copied()
            .filter(|&s| {
                self.execution != ChunkExecution::Chunk
                    || self.slots[s].as_ref().expect("slot").queued.is_empty()
            })
            .collect();
        let planned = if need.is_empty() {
            Vec::new()
        } else {
            self.plan(&need)?
        };
        for (s, chunk) in need.iter().zip(planned) {
            let slot = self.slots[*s].as_mut().expect("slot");
            match self.execution {
                ChunkExecution::First => slot.queued = chunk.into_iter().take(1).collect(),
                ChunkExecution::Chunk => slot.queued = chunk.into_iter().collect(),
                ChunkExecution::Ensemble => {
                    slot.chunks.push_back((slot.step, chunk));
                    while slot
                        .chunks
                        .front()
                        .is_some_and(|(made, _)| made + chunk_len <= slot.step)
                    {
                        slot.chunks.pop_front();
                    }
                }
            }
        }
        // Until a plan arrives: hold still with the gripper open.
        let idle = self.processor.idle_action();
        let mut out = Vec::with_capacity(slots.len());
        for &s in slots {
            let slot = self.slots[s].as_mut().expect("slot");
            let action = match self.execution {
                ChunkExecution::Ensemble => {
                    let mut sum = vec![0.0f32; self.processor.action_dim()];
                    let mut wsum = 0.0f32;
                    for (made, chunk) in &slot.chunks {
                        let age = slot.step - made;
                        if let Some(a) = chunk.get(age) {
                            let w = (-0.01 * age as f32).exp();
                            for (x, y) in sum.iter_mut().zip(a) {
                                *x += w * y;
                            }
                            wsum += w;
                        }
                    }
                    let mut a: Vec<f32> = sum.into_iter().map(|x| x / wsum.max(1e-9)).collect();
                    self.processor.snap_gripper(&mut a);
                    a
                }
                _ => slot.queued.pop_front().unwrap_or_else(|| idle.clone()),
            };
            slot.step += 1;
            out.push(action);
        }
        Ok(out)
    }

    /// Whether `step` needs camera images.
    pub fn needs_images(&self) -> bool {
        !self.net.config().cameras.is_empty()
    }

    /// The total RTG predicted at each planning step so far (ReinboT only), in the dataset's
    /// units.
    pub fn predicted_rtg(&self) -> &[f32] {
        &self.rtg
    }
}

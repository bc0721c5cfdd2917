//! A training batch as the network sees it, and the one call that turns it into losses.

use burn::prelude::*;
use burn::tensor::Distribution;

use crate::ModelError;
use crate::config::ModelConfig;
use crate::cvae::ActionChunk;
use crate::loss::{Denominators, Losses, Targets, reinbot_loss_over};
use crate::model::{Observations, ReinboT, TrainOutput};
use crate::text::{LanguageInput, words_batch};

/// One camera's frames, at whichever stage the caller has them.
#[derive(Debug, Clone)]
pub enum FrameInput {
    /// [b, t, 3, h, w] in [0, 1].
    Images(Tensor<5>),
    /// Cached output of a frozen ViT: [b, t, 1 + patches, vit width].
    Features(Tensor<4>),
}

impl ReinboT {
    /// A camera's frames → backbone tokens [b, t, latents + 1, hidden].
    pub fn frame_tokens(&self, frames: &FrameInput, camera: usize) -> Tensor<4> {
        match frames {
            FrameInput::Images(images) => self.encode_frames(images.clone(), camera),
            FrameInput::Features(f) => {
                let [b, t, n, w] = f.dims();
                let tokens = self.vision.tokens(f.clone().reshape([b * t, n, w]));
                let [_, n, h] = tokens.dims();
                tokens.reshape([b, t, n, h])
            }
        }
    }
}

impl ReinboT {
    /// The same frames as ViT features (detached): what a cache of a frozen ViT holds.
    pub fn precompute_features(&self, frames: &FrameInput, camera: usize) -> FrameInput {
        match frames {
            FrameInput::Images(img) => {
                let [b, t, ch, h, w] = img.dims();
                let feat = self
                    .vision
                    .features(img.clone().reshape([b * t, ch, h, w]), camera)
                    .detach();
                let [_, n, width] = feat.dims();
                FrameInput::Features(feat.reshape([b, t, n, width]))
            }
            features => features.clone(),
        }
    }
}

#[derive(Debug, Clone)]
pub struct TrainBatch {
    pub language: LanguageInput,
    pub state_arm: Tensor<3>,
    pub gripper_open: Tensor<2, Int>,
    pub scene: Option<Tensor<3>>,
    pub frames: Vec<FrameInput>,
    pub targets: Targets,
    /// ε of the CVAE's reparameterisation [b·t, latent]; None draws it from the backend.
    pub style_noise: Option<Tensor<2>>,
}

impl TrainBatch {
    pub fn batch_size(&self) -> usize {
        self.state_arm.dims()[0]
    }

    /// The true chunks flattened [b·t, k, …] for the CVAE encoder.
    pub fn chunks(&self) -> ActionChunk {
        let [b, t, k, a] = self.targets.arm.dims();
        ActionChunk {
            arm: self.targets.arm.clone().reshape([b * t, k, a]),
            gripper_open: self
                .targets
                .gripper_open
                .clone()
                .greater_elem(0.5)
                .int()
                .reshape([b * t, k]),
            present: self
                .targets
                .chunk_present
                .clone()
                .greater_elem(0.5)
                .reshape([b * t, k]),
            noise: self.style_noise.clone(),
        }
    }
}

impl ReinboT {
    /// The observations of a batch, with every frame encoded.
    pub fn observations(&self, batch: &TrainBatch) -> Observations {
        Observations {
            language: batch.language.clone(),
            state_arm: batch.state_arm.clone(),
            gripper_open: batch.gripper_open.clone(),
            scene: batch.scene.clone(),
            frames: batch
                .frames
                .iter()
                .enumerate()
                .map(|(c, f)| self.frame_tokens(f, c))
                .collect(),
            valid: batch.targets.valid.clone().greater_elem(0.5),
        }
    }

    /// Forward pass and loss of a training batch.
    pub fn loss(&self, batch: &TrainBatch) -> Result<(Losses, TrainOutput), ModelError> {
        self.loss_over(batch, &Denominators::of(&batch.targets))
    }

    /// [`ReinboT::loss`] with each sum divided by `den` (the whole batch's counts when `batch`
    /// is one piece of it).
    pub fn loss_over(
        &self,
        batch: &TrainBatch,
        den: &Denominators,
    ) -> Result<(Losses, TrainOutput), ModelError> {
        let obs = self.observations(batch);
        let cfg = self.config();
        let value = cfg
            .rtg
            .as_ref()
            .and_then(|r| batch.targets.value(r.conditioning));
        let out = self.forward(&obs, &batch.chunks(), value)?;
        Ok((
            reinbot_loss_over(cfg, &cfg.loss, &out, &batch.targets, den),
            out,
        ))
    }
}

/// A random batch shaped for `cfg` (tests and benchmarks). The first `padded` steps of every
/// window are padding; the last chunk entry of each window lies past the episode end.
pub fn synthetic_batch(
    cfg: &ModelConfig,
    batch: usize,
    padded: usize,
    device: &Device,
) -> TrainBatch {
    let t = cfg.backbone.history;
    let k = cfg.embodiment.chunk;
    let a = cfg.embodiment.action_arm_dim;
    let normal = |shape: Vec<usize>| {
        Tensor::<1>::random(
            [shape.iter().product::<usize>()],
            Distribution::Normal(0.0, 1.0),
            device,
        )
    };
    let coin = |shape: Vec<usize>| {
        Tensor::<1>::random(
            [shape.iter().product::<usize>()],
            Distribution::Uniform(0.0, 1.0),
            device,
        )
        .greater_elem(0.5)
    };
    let valid: Vec<f32> = (0..batch * t)
        .map(|i| if i % t < padded { 0.0 } else { 1.0 })
        .collect();
    let valid = Tensor::<1>::from_floats(valid.as_slice(), device).reshape([batch, t]);
    let present: Vec<f32> = (0..batch * t * k)
        .map(|i| {
            if (i / k) % t == t - 1 && i % k == k - 1 {
                0.0
            } else {
                1.0
            }
        })
        .collect();
    let instructions: Vec<&str> = (0..batch)
        .map(|i| ["open the drawer", "push the red block left", ""][i % 3])
        .collect();
    let language = match cfg.text.encoder {
        crate::config::TextEncoderKind::Learned => words_batch(&instructions, &cfg.text, device),
        crate::config::TextEncoderKind::Pretrained | crate::config::TextEncoderKind::Random => {
            LanguageInput::Features(
                normal(vec![batch, cfg.text.feature_dim]).reshape([batch, cfg.text.feature_dim]),
            )
        }
    };
    // Smooth colour ramps, so that a small model can learn to predict them.
    let images = |size: [usize; 2]| {
        let [h, w] = size;
        let coef = |lo, hi| {
            Tensor::<1>::random([batch * t * 3], Distribution::Uniform(lo, hi), device)
                .reshape([batch, t, 3, 1, 1])
        };
        let ys = Tensor::<1, Int>::arange(0..h as i64, device)
            .float()
            .reshape([1, 1, 1, h, 1])
            / h as f64;
        let xs = Tensor::<1, Int>::arange(0..w as i64, device)
            .float()
            .reshape([1, 1, 1, 1, w])
            / w as f64;
        (coef(0.2, 0.8) + coef(-0.2, 0.2) * ys + coef(-0.2, 0.2) * xs).clamp(0.0, 1.0)
    };
    TrainBatch {
        language,
        state_arm: normal(vec![batch, t, cfg.embodiment.state_arm_dim]).reshape([
            batch,
            t,
            cfg.embodiment.state_arm_dim,
        ]),
        gripper_open: coin(vec![batch, t]).int().reshape([batch, t]),
        scene: cfg
            .embodiment
            .scene_dim
            .map(|d| normal(vec![batch, t, d]).reshape([batch, t, d])),
        frames: cfg
            .cameras
            .iter()
            .map(|c| FrameInput::Images(images(c.size)))
            .collect(),
        targets: Targets {
            valid: valid.clone(),
            rtg: cfg
                .rtg
                .as_ref()
                .map(|r| normal(vec![batch, t, r.dim]).reshape([batch, t, r.dim])),
            rtg_scale: 1.0,
            outcome: cfg
                .rtg
                .as_ref()
                .filter(|r| r.predicts_outcome())
                .map(|_| coin(vec![batch, t]).float().reshape([batch, t, 1])),
            arm: normal(vec![batch, t, k, a]).reshape([batch, t, k, a]),
            gripper_open: coin(vec![batch, t, k]).float().reshape([batch, t, k]),
            chunk_present: Tensor::<1>::from_floats(present.as_slice(), device)
                .reshape([batch, t, k]),
            future: cfg.cameras.iter().map(|c| images(c.size)).collect(),
            future_present: valid,
            action_weight: None,
            advantage: true,
        },
        style_noise: Some(
            normal(vec![batch * t, cfg.cvae.latent]).reshape([batch * t, cfg.cvae.latent]),
        ),
    }
}

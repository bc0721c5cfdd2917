//! Model configuration. Every size and loss weight is a field, so a TOML file can override any
//! of them; the named presets (`tiny`, `small`, `paper`) are in [`crate::PresetSpec`].

pub use reinbot_core::{Preset, RtgConditioning};
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::ModelError;

/// The GPT backbone and the token layout it runs over.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackboneConfig {
    /// Token width.
    pub hidden: usize,
    pub layers: usize,
    pub heads: usize,
    /// MLP width as a multiple of `hidden` (GPT-2: 4).
    pub mlp_ratio: usize,
    pub dropout: f64,
    /// Timesteps of history u (paper: 10).
    pub history: usize,
}

/// One camera the policy sees. Images arrive as `[3, height, width]` floats in [0, 1].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Dataset key, e.g. `observation.images.static`.
    pub key: String,
    /// `[height, width]`, each a multiple of the ViT's and the image decoder's patch sizes.
    pub size: [usize; 2],
}

/// The image encoder: a ViT (CLS + patch tokens) shared by all cameras, each camera with its
/// own learned position table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisionConfig {
    pub patch: usize,
    pub width: usize,
    pub layers: usize,
    pub heads: usize,
    pub mlp_ratio: usize,
    /// Frozen (pretrained, e.g. MAE ViT-B/16): no gradients, features may be cached.
    pub frozen: bool,
    /// The ViT-MAE folder (as `transformers` saves it) a frozen ViT starts from; its sizes and
    /// input size override the ones above. None: random initial weights.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<PathBuf>,
}

/// GR-1's perceiver resampler: `latents` tokens per camera and frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResamplerConfig {
    pub latents: usize,
    pub depth: usize,
    pub heads: usize,
    pub head_dim: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TextEncoderKind {
    /// A learned embedding over hashed words, trained with the policy (default; needs no
    /// download).
    Learned,
    /// Features from a frozen pretrained sentence encoder (CLIP's text tower from
    /// `text.weights`, else MiniLM), computed once per distinct instruction outside the network.
    Pretrained,
    /// A fixed random vector per instruction (a stand-in for a pretrained encoder where none is
    /// at hand; it tells instructions apart but knows nothing of their meaning).
    Random,
}

impl TextEncoderKind {
    /// Whether the network takes sentence features computed outside it (not word ids).
    pub fn takes_features(self) -> bool {
        !matches!(self, TextEncoderKind::Learned)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextConfig {
    pub encoder: TextEncoderKind,
    /// Hash buckets of the learned encoder (id 0 is padding, 1 the start token).
    pub vocab: usize,
    /// Words kept per instruction by the learned encoder.
    pub max_words: usize,
    /// Width of a pretrained encoder's features (MiniLM 384, CLIP 512).
    pub feature_dim: usize,
    /// The CLIP folder (as `transformers` saves `CLIPModel` or its text tower) whose projected
    /// EOS feature a `pretrained` encoder gives. None: MiniLM.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<PathBuf>,
}

/// What the proprioceptive state and the action look like.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbodimentConfig {
    /// Arm part of the state (GR-1: tcp xyz + euler = 6).
    pub state_arm_dim: usize,
    /// Arm part of the action; the gripper adds one binary dimension.
    pub action_arm_dim: usize,
    /// Steps per predicted action chunk k (paper: 5).
    pub chunk: usize,
    /// Width of an optional low-dimensional scene-state token (None: no token).
    pub scene_dim: Option<usize>,
}

/// The RTG decoder P_φ (GR-MG's progress decoder): blocks over the \[RTG\] outputs, a head to the
/// RTG vector; its last hidden layer conditions the action decoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RtgConfig {
    pub width: usize,
    pub layers: usize,
    pub heads: usize,
    /// Length of the RTG vector (1 for a scalar return, 5 for total + four components).
    pub dim: usize,
    /// What conditions the action decoder: ĝ_hidden alone (the paper), or also the return
    /// itself or the episode's outcome (**ours**).
    #[serde(default)]
    pub conditioning: RtgConditioning,
    /// With `value` or `outcome` conditioning: the probability that a training window's value
    /// is zeroed before it is embedded (**ours**; 0 keeps it always).
    #[serde(default)]
    pub value_dropout: f64,
    /// Whether the action decoder reads ĝ_hidden (the paper: yes). Off, the RTG decoder is an
    /// auxiliary head and, with `value` / `outcome` / `success`, the value is all the action
    /// decoder learns of the return (**ours**).
    #[serde(default = "yes")]
    pub hidden_to_actions: bool,
    /// The RTG decoder reads the backbone's \[RTG\] output without sending its gradient back
    /// (**ours**; the paper: off): the return is estimated from a representation the action
    /// loss alone shapes. Measured on a policy's rollouts, the RTG loss through the backbone
    /// cost the actions about 0.35 average length.
    #[serde(default)]
    pub detach_backbone: bool,
    /// The head also predicts the episode's outcome whatever the conditioning (**ours**; the
    /// outcome-weighted action loss needs it).
    #[serde(default)]
    pub predict_outcome: bool,
}

fn yes() -> bool {
    true
}

impl RtgConfig {
    /// Whether the RTG head also predicts the episode's outcome (after the RTG vector).
    pub fn predicts_outcome(&self) -> bool {
        self.predict_outcome
            || matches!(
                self.conditioning,
                RtgConditioning::Outcome | RtgConditioning::Success
            )
    }

    /// Outputs of the RTG head: the RTG vector, then the outcome where it is predicted.
    pub fn head_dim(&self) -> usize {
        self.dim + self.predicts_outcome() as usize
    }

    /// Width of the value the action decoder embeds (0 with `hidden` conditioning).
    pub fn value_dim(&self) -> usize {
        match self.conditioning {
            RtgConditioning::Hidden => 0,
            RtgConditioning::Value => self.dim,
            RtgConditioning::Outcome | RtgConditioning::Success => 1,
        }
    }
}

/// The CVAE action decoder P_ω (ACT / GR-MG).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CvaeConfig {
    pub latent: usize,
    pub width: usize,
    pub heads: usize,
    pub encoder_layers: usize,
    pub decoder_layers: usize,
}

/// GR-1's MAE-style future-image decoder P_ν.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageDecoderConfig {
    /// \[IMAGE\] query tokens per camera.
    pub queries: usize,
    pub width: usize,
    pub layers: usize,
    pub heads: usize,
    /// Patch size of the predicted frame.
    pub patch: usize,
    /// Frames ahead Δ (GR-1: 3).
    pub future: usize,
}

/// Loss weights: L = λ·L_RTG + L_arm + w_g·L_gripper + w_i·L_image + β·KL.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossConfig {
    /// λ.
    pub rtg: f64,
    /// Expectile m.
    pub expectile: f64,
    pub gripper: f64,
    pub image: f64,
    /// β.
    pub kl: f64,
    /// Smooth-L1 β of the arm loss.
    pub smooth_l1_beta: f64,
    /// Weight of the outcome's expectile loss with `outcome` conditioning (**ours**). The
    /// outcome is 0 or 1, so λ (sized for raw returns of order 10) would leave it untrained.
    #[serde(default = "default_outcome_weight")]
    pub outcome: f64,
    /// Advantage weighting of the action terms (**ours**, IQL's policy extraction on
    /// ReinboT's expectile head): each step's action loss is weighted by exp(β·Â), Â the
    /// step's advantage g − ĝ (true minus predicted return-to-go, summed over the RTG vector,
    /// ĝ detached) standardised over the batch (or divided by `advantage_scale` where that is
    /// set), clipped at 20 and scaled to mean 1. 0 (the default, the paper's) weighs every step
    /// alike.
    #[serde(default)]
    pub advantage_beta: f64,
    /// What that advantage measures; `outcome` needs the head's outcome
    /// (`rtg.predict_outcome`), and is not standardised (it lies in [−1, 1]).
    #[serde(default)]
    pub advantage_signal: reinbot_core::AdvantageSignal,
    /// Which entry of the RTG vector a `return` advantage measures (`total` by default).
    #[serde(default)]
    pub advantage_value: reinbot_core::ValueComponent,
    /// How a `return` advantage is estimated (`return_to_go` by default).
    #[serde(default)]
    pub advantage_estimate: reinbot_core::AdvantageEstimate,
    /// The most a weight may be before the weights are scaled to mean 1 (AWR's clip; ≥ 1).
    #[serde(default = "default_advantage_clip")]
    pub advantage_clip: f64,
    /// A `return` advantage is divided by this (in the return's units) instead of being
    /// standardised over the batch: once the head predicts well, the batch's residuals are
    /// mostly noise, and standardising makes noise weigh as much as a real difference.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub advantage_scale: Option<f64>,
    /// Optimiser steps at the start during which every weight is 1: until the RTG head has
    /// learnt a value, g − ĝ is mostly the return itself, which favours early steps.
    #[serde(default)]
    pub advantage_warmup_steps: usize,
    /// The future-image loss is weighted too (only the arm and gripper terms otherwise).
    #[serde(default)]
    pub advantage_on_image: bool,
}

fn default_advantage_clip() -> f64 {
    20.0
}

fn default_outcome_weight() -> f64 {
    1.0
}

impl Default for LossConfig {
    fn default() -> Self {
        Self {
            rtg: 0.001,
            expectile: 0.9,
            gripper: 0.01,
            image: 0.1,
            kl: 1.0,
            smooth_l1_beta: 1.0,
            outcome: default_outcome_weight(),
            advantage_beta: 0.0,
            advantage_signal: Default::default(),
            advantage_value: Default::default(),
            advantage_estimate: Default::default(),
            advantage_clip: default_advantage_clip(),
            advantage_scale: None,
            advantage_warmup_steps: 0,
            advantage_on_image: false,
        }
    }
}

/// The most weights a model config may ask for (4 GB of f32), by [`ModelConfig::weight_bound`].
pub const MAX_WEIGHTS: f64 = (1u64 << 30) as f64;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub preset: Preset,
    pub backbone: BackboneConfig,
    /// Zero, one or two cameras, in token order.
    pub cameras: Vec<CameraConfig>,
    pub vision: VisionConfig,
    pub resampler: ResamplerConfig,
    pub text: TextConfig,
    pub embodiment: EmbodimentConfig,
    /// The RTG branch; `None` is GR-1 ("w/o ReturnToGo").
    pub rtg: Option<RtgConfig>,
    pub cvae: CvaeConfig,
    /// The future-image decoder; `None` drops it and its \[IMAGE\] queries.
    pub image_decoder: Option<ImageDecoderConfig>,
    #[serde(default)]
    pub loss: LossConfig,
}

impl ModelConfig {
    /// The named preset's network (see [`crate::PresetSpec`]).
    pub fn for_preset(preset: Preset) -> Self {
        crate::presets::PresetSpec::of(preset).model
    }

    /// A processor that leaves values as they are, for this network's sizes (benchmarks and
    /// tests of untrained networks).
    pub fn identity_processor(&self) -> reinbot_core::Processor {
        let mut p = reinbot_core::Processor::identity(
            self.embodiment.state_arm_dim,
            self.embodiment.action_arm_dim,
            self.cameras
                .iter()
                .map(|c| (c.key.clone(), c.size))
                .collect(),
        );
        if let Some(d) = self.embodiment.scene_dim {
            p.scene_mean = vec![0.0; d];
            p.scene_std = vec![1.0; d];
        }
        p
    }

    /// Weights the action loss by exp(β·advantage) of `signal` (`loss.advantage_*`); an
    /// outcome advantage makes the RTG head predict the outcome it needs.
    pub fn weight_actions_by_advantage(
        &mut self,
        beta: f64,
        signal: reinbot_core::AdvantageSignal,
    ) {
        self.loss.advantage_beta = beta;
        self.loss.advantage_signal = signal;
        if let Some(r) = self.rtg.as_mut() {
            r.predict_outcome |= signal == reinbot_core::AdvantageSignal::Outcome;
        }
    }

    /// The GR-1 baseline of this config: no RTG branch.
    pub fn without_rtg(mut self) -> Self {
        self.rtg = None;
        self
    }

    pub fn image_queries(&self) -> usize {
        self.image_decoder.as_ref().map_or(0, |d| d.queries)
    }

    /// The per-timestep token layout this config implies.
    pub fn layout(&self) -> crate::layout::TokenLayout {
        crate::layout::TokenLayout::gr1(
            self.cameras.len(),
            self.resampler.latents,
            self.embodiment.scene_dim.is_some(),
            self.rtg.is_some(),
            self.image_queries(),
        )
    }

    /// An upper bound on the network's weights from its sizes alone (each block as 4·w²
    /// attention and 2·ratio·w² MLP weights, each embedding in full), in floating point so
    /// that absurd sizes give a large number rather than an overflow: what `validate` holds
    /// against [`MAX_WEIGHTS`] before `init` allocates anything.
    pub fn weight_bound(&self) -> f64 {
        let w = |x: usize| x as f64;
        let block = |width: usize, layers: usize, ratio: usize| {
            w(layers) * (4.0 + 2.0 * w(ratio)) * w(width) * w(width)
        };
        let h = w(self.backbone.hidden);
        let r = &self.resampler;
        let mut total = block(
            self.backbone.hidden,
            self.backbone.layers,
            self.backbone.mlp_ratio,
        ) + block(self.vision.width, self.vision.layers, self.vision.mlp_ratio)
            + w(r.depth) * (4.0 * w(r.heads) * w(r.head_dim) * h + 8.0 * h * h)
            + w(r.latents) * h
            + (w(self.text.vocab) + w(self.text.feature_dim) + w(self.text.max_words)) * h
            + w(self.backbone.history) * h
            + block(
                self.cvae.width,
                self.cvae.encoder_layers + self.cvae.decoder_layers,
                4,
            )
            + (w(self.cvae.latent) + w(self.embodiment.chunk)) * w(self.cvae.width) * 4.0;
        for c in &self.cameras {
            total += w(c.size[0]) * w(c.size[1]) * (3.0 + w(self.vision.width));
        }
        if let Some(rtg) = &self.rtg {
            total += block(rtg.width, rtg.layers, 4) + (h + w(rtg.dim)) * w(rtg.width);
        }
        if let Some(d) = &self.image_decoder {
            total += block(d.width, d.layers, 4)
                + w(d.queries) * h
                + w(d.patch) * w(d.patch) * 3.0 * w(d.width);
        }
        total
    }

    /// Checks what `init` would otherwise panic on, naming the field.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |field: &str, message: String| {
            Err(ModelError::Config {
                field: field.into(),
                message,
            })
        };
        let divides = |field: &str, width: usize, heads: usize| {
            if width == 0 || heads == 0 || !width.is_multiple_of(heads) {
                bad(
                    field,
                    format!("width {width} must be a positive multiple of heads {heads}"),
                )
            } else {
                Ok(())
            }
        };
        divides("backbone.heads", self.backbone.hidden, self.backbone.heads)?;
        divides("vision.heads", self.vision.width, self.vision.heads)?;
        divides("cvae.heads", self.cvae.width, self.cvae.heads)?;
        let positive = [
            ("backbone.mlp_ratio", self.backbone.mlp_ratio),
            ("vision.mlp_ratio", self.vision.mlp_ratio),
            ("resampler.latents", self.resampler.latents),
            ("resampler.heads", self.resampler.heads),
            ("resampler.head_dim", self.resampler.head_dim),
            ("text.vocab", self.text.vocab),
            ("text.max_words", self.text.max_words),
            ("text.feature_dim", self.text.feature_dim),
            ("embodiment.state_arm_dim", self.embodiment.state_arm_dim),
            ("embodiment.action_arm_dim", self.embodiment.action_arm_dim),
            ("cvae.latent", self.cvae.latent),
        ];
        if let Some((field, _)) = positive.iter().find(|(_, v)| *v == 0) {
            return bad(field, "must be at least 1".into());
        }
        if !(0.0..1.0).contains(&self.backbone.dropout) {
            return bad(
                "backbone.dropout",
                format!("{} must lie in [0, 1)", self.backbone.dropout),
            );
        }
        // A config comes from a file: its sizes are bounded before `init` allocates them.
        let weights = self.weight_bound();
        if weights.is_nan() || weights > MAX_WEIGHTS {
            return bad(
                "backbone / vision / text sizes",
                format!(
                    "the network would hold up to {weights:.3e} weights, more than the \
                     {MAX_WEIGHTS:.3e} a config may ask for"
                ),
            );
        }
        if let Some(r) = &self.rtg {
            divides("rtg.heads", r.width, r.heads)?;
            if r.dim == 0 {
                return bad("rtg.dim", "must be at least 1".into());
            }
        }
        if let Some(d) = &self.image_decoder {
            divides("image_decoder.heads", d.width, d.heads)?;
        }
        if self.cameras.len() > 2 {
            return bad(
                "cameras",
                format!("at most 2 cameras, got {}", self.cameras.len()),
            );
        }
        for (i, c) in self.cameras.iter().enumerate() {
            let mut patches = vec![self.vision.patch];
            if let Some(d) = &self.image_decoder {
                patches.push(d.patch);
            }
            for p in patches {
                if p == 0 || c.size[0] % p != 0 || c.size[1] % p != 0 {
                    return bad(
                        &format!("cameras[{i}].size"),
                        format!(
                            "{:?} must be a multiple of the patch size {p} in both sides",
                            c.size
                        ),
                    );
                }
            }
        }
        if self.backbone.history == 0 || self.embodiment.chunk == 0 {
            return bad(
                "backbone.history / embodiment.chunk",
                "must be at least 1".into(),
            );
        }
        if !(0.0..1.0).contains(&self.loss.expectile) || self.loss.expectile <= 0.0 {
            return bad(
                "loss.expectile",
                format!("{} must lie in (0, 1)", self.loss.expectile),
            );
        }
        let loss = &self.loss;
        if !(loss.advantage_beta.is_finite() && loss.advantage_beta >= 0.0) {
            return bad(
                "loss.advantage_beta",
                format!("{} must be a finite number ≥ 0", loss.advantage_beta),
            );
        }
        if !(loss.advantage_clip.is_finite() && loss.advantage_clip >= 1.0) {
            return bad(
                "loss.advantage_clip",
                format!(
                    "{} must be a finite number ≥ 1 (the largest weight, e.g. 20)",
                    loss.advantage_clip
                ),
            );
        }
        if let Some(scale) = loss.advantage_scale
            && !(scale.is_finite() && scale > 0.0)
        {
            return bad(
                "loss.advantage_scale",
                format!("{scale} must be a finite number > 0 (in the return's units)"),
            );
        }
        let rtg_dim = self.rtg.as_ref().map_or(0, |r| r.dim);
        if loss.advantage_beta > 0.0
            && loss.advantage_signal == reinbot_core::AdvantageSignal::Return
            && let Some(i) = loss.advantage_value.index()
            && i >= rtg_dim
        {
            return bad(
                "loss.advantage_value",
                format!(
                    "`{}` is entry {i} of the RTG vector, which has {rtg_dim} entries here: \
                     the parts r1..r4 exist under reward_mode dense_full; use `total`",
                    loss.advantage_value
                ),
            );
        }
        Ok(())
    }
}

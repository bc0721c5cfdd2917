//! The ReinboT network (paper Fig. 2, docs/DESIGN.md §3), top to bottom:
//!
//! 1. language, state, scene and per-camera image tokens for each of the last `history` steps;
//! 2. query tokens \[RTG\], \[ACTION\], \[IMAGE\]×n appended to every step;
//! 3. the GPT backbone (causal; nothing reads a query);
//! 4. heads: the RTG decoder on \[RTG\], the CVAE action decoder on \[ACTION\] ⊕ ĝ_hidden, the
//!    future-image decoder on \[IMAGE\].
//!
//! Training runs every head at every step; [`ReinboT::act`] (Alg. 1) runs the backbone without
//! \[IMAGE\] queries and the heads at the newest step only, with z = 0 and no RTG input.

use burn::module::Param;
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;

use crate::ModelError;
use crate::backbone::Backbone;
use crate::config::ModelConfig;
use crate::cvae::{ActionChunk, ActionDecoder, ActionPrediction};
use crate::image_decoder::ImageDecoder;
use crate::layout::{Slot, TokenLayout};
use crate::proprio::StateEncoder;
use crate::random::normal_param;
use crate::rtg_decoder::{RtgDecoder, RtgPrediction};
use crate::text::{LanguageInput, TextEncoder};
use crate::vision::VisionEncoder;
use reinbot_core::RtgConditioning;

/// One batch of observation windows. The newest step is the last; steps before an episode's
/// start are padding (`valid` false).
#[derive(Debug, Clone)]
pub struct Observations {
    pub language: LanguageInput,
    /// [b, t, state_arm_dim], normalised.
    pub state_arm: Tensor<3>,
    /// [b, t], 1 open / 0 closed.
    pub gripper_open: Tensor<2, Int>,
    /// [b, t, scene_dim] when the config has a scene token.
    pub scene: Option<Tensor<3>>,
    /// Per camera, the frames' tokens [b, t, latents + 1, hidden] from
    /// [`ReinboT::encode_frames`] (or a cache of them).
    pub frames: Vec<Tensor<4>>,
    /// [b, t]
    pub valid: Tensor<2, Bool>,
}

/// Everything the training loss reads.
#[derive(Debug, Clone)]
pub struct TrainOutput {
    /// ĝ and ĝ_hidden at every step (None for GR-1).
    pub rtg: Option<RtgPrediction>,
    /// Chunks for all b·t steps, flattened as `[b·t, k, …]`.
    pub actions: ActionPrediction,
    /// Per camera, predicted future patches [b, t, patches, patch·patch·3].
    pub images: Vec<Tensor<4>>,
}

/// What one control step needs.
#[derive(Debug, Clone)]
pub struct Act {
    /// [b, k, arm] (normalised units).
    pub arm: Tensor<3>,
    /// [b, k] probability that the gripper should be open.
    pub gripper_open: Tensor<2>,
    /// [b, rtg dim]: the predicted return-to-go (what `value` conditioning fed the action
    /// decoder; otherwise for analysis only).
    pub rtg: Option<Tensor<2>>,
}

#[derive(Module, Debug)]
pub struct ReinboT {
    pub text: TextEncoder,
    pub state: StateEncoder,
    pub scene: Option<Linear>,
    pub vision: VisionEncoder,
    /// The learned query tokens, each [1, 1, n, hidden]: \[RTG\], \[ACTION\], \[IMAGE\]×n per camera.
    rtg_query: Option<Param<Tensor<4>>>,
    action_query: Param<Tensor<4>>,
    image_queries: Option<Param<Tensor<4>>>,
    pub backbone: Backbone,
    pub rtg_decoder: Option<RtgDecoder>,
    /// `value` conditioning: the return-to-go vector → a token the action decoder reads.
    pub rtg_value: Option<Linear>,
    pub action_decoder: ActionDecoder,
    pub image_decoder: Option<ImageDecoder>,
    #[module(skip)]
    config: ModelConfig,
}

impl ModelConfig {
    /// Builds the network with fresh weights. The config is validated first.
    pub fn init(&self, device: &Device) -> Result<ReinboT, ModelError> {
        self.validate()?;
        let h = self.backbone.hidden;
        let rtg_width = self
            .rtg
            .as_ref()
            .filter(|r| r.hidden_to_actions)
            .map_or(0, |r| r.width);
        let value = self.rtg.as_ref().filter(|r| r.conditioning.reads_value());
        let value_width = value.map_or(0, |r| r.width);
        Ok(ReinboT {
            text: TextEncoder::new(&self.text, h, device),
            state: StateEncoder::new(self.embodiment.state_arm_dim, h, device),
            scene: self
                .embodiment
                .scene_dim
                .map(|d| LinearConfig::new(d, h).init(device)),
            vision: VisionEncoder::new(&self.vision, &self.resampler, &self.cameras, h, device),
            rtg_query: self
                .rtg
                .as_ref()
                .map(|_| normal_param([1, 1, 1, h], 0.02, device)),
            action_query: normal_param([1, 1, 1, h], 0.02, device),
            image_queries: self
                .image_decoder
                .as_ref()
                .map(|d| normal_param([1, 1, d.queries * self.cameras.len(), h], 0.02, device)),
            backbone: self.backbone.init(device),
            rtg_decoder: self.rtg.as_ref().map(|r| RtgDecoder::new(r, h, device)),
            rtg_value: value.map(|r| LinearConfig::new(r.value_dim(), r.width).init(device)),
            action_decoder: ActionDecoder::new(
                &self.cvae,
                h + rtg_width + value_width,
                self.embodiment.action_arm_dim,
                self.embodiment.chunk,
                device,
            ),
            image_decoder: self
                .image_decoder
                .as_ref()
                .map(|d| ImageDecoder::new(d, &self.cameras, h, device)),
            config: self.clone(),
        })
    }
}

impl ReinboT {
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// Frames of `camera` [b, t, 3, h, w] → their tokens [b, t, latents + 1, hidden].
    pub fn encode_frames(&self, images: Tensor<5>, camera: usize) -> Tensor<4> {
        let [b, t, c, hh, ww] = images.dims();
        let tokens = self
            .vision
            .encode(images.reshape([b * t, c, hh, ww]), camera);
        let [_, n, h] = tokens.dims();
        tokens.reshape([b, t, n, h])
    }

    /// Input tokens then query tokens for every step: [b, t, tokens per step, hidden] laid out
    /// as `layout` (which may omit \[IMAGE\] queries).
    fn tokens(&self, obs: &Observations, layout: &TokenLayout) -> Result<Tensor<4>, ModelError> {
        let [b, t, _] = obs.state_arm.dims();
        let h = self.config.backbone.hidden;
        if obs.frames.len() != self.config.cameras.len() {
            return Err(ModelError::Input(format!(
                "{} camera streams given, the model has {}",
                obs.frames.len(),
                self.config.cameras.len()
            )));
        }
        let language = self.text.forward(&obs.language)?;
        if language.dims()[0] != b {
            return Err(ModelError::Input(format!(
                "language batch {} ≠ state batch {b}",
                language.dims()[0]
            )));
        }
        let mut parts = vec![
            language.reshape([b, 1, 1, h]).expand([b, t, 1, h]),
            self.state
                .forward(obs.state_arm.clone(), obs.gripper_open.clone())
                .reshape([b, t, 1, h]),
        ];
        match (&self.scene, &obs.scene) {
            (Some(embed), Some(s)) => parts.push(embed.forward(s.clone()).reshape([b, t, 1, h])),
            (None, None) => {}
            _ => {
                return Err(ModelError::Input(
                    "scene state given to a model without a scene token, or missing".into(),
                ));
            }
        }
        parts.extend(obs.frames.iter().cloned());
        let with_images = layout
            .slots
            .iter()
            .any(|s| matches!(s, Slot::ImageQuery { .. }));
        let queries = self
            .rtg_query
            .iter()
            .chain([&self.action_query])
            .chain(self.image_queries.iter().filter(|_| with_images));
        for q in queries {
            let n = q.dims()[2];
            parts.push(q.val().expand([b, t, n, h]));
        }
        let x = Tensor::cat(parts, 2);
        if x.dims()[2] != layout.tokens_per_step() {
            return Err(ModelError::Input(format!(
                "{} tokens per step, the layout has {} (frame tokens must be [b, t, {} , {h}])",
                x.dims()[2],
                layout.tokens_per_step(),
                self.config.resampler.latents + 1
            )));
        }
        Ok(x)
    }

    /// One query slot's outputs [b, t, hidden] from the backbone's query outputs.
    fn slot(out: &Tensor<4>, layout: &TokenLayout, slot: Slot) -> Tensor<3> {
        let [b, t, _, h] = out.dims();
        let i = layout.query_position(slot).expect("query slot in layout");
        out.clone()
            .slice([0..b, 0..t, i..i + 1, 0..h])
            .reshape([b, t, h])
    }

    /// The action decoder's condition at every step: the \[ACTION\] outputs joined with
    /// ĝ_hidden (unless `hidden_to_actions` is off) and, with `value` conditioning, an
    /// embedding of `value` [b, t, rtg dim].
    fn condition(
        &self,
        action: Tensor<3>,
        rtg: Option<&RtgPrediction>,
        value: Option<Tensor<3>>,
    ) -> Tensor<3> {
        let mut parts = vec![action];
        let reads_hidden = self
            .config
            .rtg
            .as_ref()
            .is_some_and(|r| r.hidden_to_actions);
        if let Some(r) = rtg.filter(|_| reads_hidden) {
            parts.push(r.hidden.clone());
        }
        if let (Some(embed), Some(v)) = (&self.rtg_value, value) {
            parts.push(embed.forward(v));
        }
        Tensor::cat(parts, 2)
    }

    /// The part training and acting share: tokens as `layout` lays them out, the backbone, the
    /// RTG decoder on \[RTG\], and the \[ACTION\] outputs at every step.
    fn backbone_and_rtg(
        &self,
        obs: &Observations,
        layout: &TokenLayout,
    ) -> Result<(Tensor<4>, Option<RtgPrediction>, Tensor<3>), ModelError> {
        let x = self.tokens(obs, layout)?;
        let out = self.backbone.forward(x, layout, Some(obs.valid.clone()));
        let detach = self.config.rtg.as_ref().is_some_and(|r| r.detach_backbone);
        let rtg = self.rtg_decoder.as_ref().map(|d| {
            let query = Self::slot(&out, layout, Slot::RtgQuery);
            let query = if detach { query.detach() } else { query };
            d.forward(query, obs.valid.clone())
        });
        let action = Self::slot(&out, layout, Slot::ActionQuery);
        Ok((out, rtg, action))
    }

    /// `value` or `outcome` conditioning in training: the true value of each step (the
    /// return-to-go normalised as the RTG target is, or the episode's outcome), zeroed for a
    /// window with probability `value_dropout`.
    fn training_value(&self, value_target: Option<&Tensor<3>>) -> Option<Tensor<3>> {
        let cfg = self.config.rtg.as_ref()?;
        let target = value_target.filter(|_| self.rtg_value.is_some())?.clone();
        if cfg.value_dropout <= 0.0 {
            return Some(target);
        }
        let [b, t, d] = target.dims();
        let keep = crate::random::bernoulli([b, 1, 1], 1.0 - cfg.value_dropout, &target.device());
        Some(target * keep.expand([b, t, d]))
    }

    /// What `value` / `outcome` conditioning reads when no true value is given: the RTG
    /// head's own prediction, detached so that the action loss does not move it; `success`
    /// reads the outcome of success.
    fn predicted_value(&self, rtg: Option<&RtgPrediction>) -> Option<Tensor<3>> {
        let cfg = self.config.rtg.as_ref()?;
        let r = rtg?;
        match cfg.conditioning {
            RtgConditioning::Hidden => None,
            RtgConditioning::Value => Some(r.rtg.clone().detach()),
            RtgConditioning::Outcome => r.outcome.clone().map(|o| o.detach()),
            RtgConditioning::Success => r.outcome.as_ref().map(|o| o.ones_like()),
        }
    }

    /// The training forward pass: every head at every step. `chunks` are the true action chunks
    /// for all steps, flattened `[b·t, k, …]`, read by the CVAE encoder; `value_target` [b, t,
    /// value dim] is the true value that `value` / `outcome` conditioning feeds the action
    /// decoder ([`crate::loss::Targets::value`]; `None`: the predicted one).
    pub fn forward(
        &self,
        obs: &Observations,
        chunks: &ActionChunk,
        value_target: Option<&Tensor<3>>,
    ) -> Result<TrainOutput, ModelError> {
        let layout = self.config.layout();
        let (out, rtg, action) = self.backbone_and_rtg(obs, &layout)?;
        let value = match value_target {
            Some(_) => self.training_value(value_target),
            // Without a target, conditioning reads the prediction, as when acting.
            None => self.predicted_value(rtg.as_ref()),
        };
        let condition = self.condition(action, rtg.as_ref(), value);
        let [b, t, _, h] = out.dims();
        let width = condition.dims()[2];
        let actions = self
            .action_decoder
            .forward(condition.reshape([b * t, width]), Some(chunks));
        let mut images = Vec::new();
        if let (Some(decoder), Some(cfg)) = (&self.image_decoder, &self.config.image_decoder) {
            for camera in 0..self.config.cameras.len() {
                let first = layout
                    .query_position(Slot::ImageQuery { camera, index: 0 })
                    .expect("image query in layout");
                let tokens = out
                    .clone()
                    .slice([0..b, 0..t, first..first + cfg.queries, 0..h])
                    .reshape([b * t, cfg.queries, h]);
                let patches = decoder.forward(tokens, camera);
                let [_, np, pix] = patches.dims();
                images.push(patches.reshape([b, t, np, pix]));
            }
        }
        Ok(TrainOutput {
            rtg,
            actions,
            images,
        })
    }

    /// Alg. 1: one forward pass for the newest step of each window, without \[IMAGE\] queries,
    /// without the CVAE encoder (z = 0) and without any return given: `value` conditioning
    /// reads the network's own predicted return-to-go.
    pub fn act(&self, obs: &Observations) -> Result<Act, ModelError> {
        self.act_with_return(obs, None)
    }

    /// [`ReinboT::act`] with the value that `value` / `outcome` conditioning reads given ([b,
    /// t, value dim]: the return normalised as the RTG target, or the outcome) instead of
    /// predicted: for analysis and for steering a policy towards a chosen return. `None` is
    /// `act`.
    pub fn act_with_return(
        &self,
        obs: &Observations,
        rtg: Option<Tensor<3>>,
    ) -> Result<Act, ModelError> {
        let layout = self.config.layout().without_image_queries();
        let (out, predicted, action) = self.backbone_and_rtg(obs, &layout)?;
        let value = rtg.or_else(|| self.predicted_value(predicted.as_ref()));
        let condition = self.condition(action, predicted.as_ref(), value);
        let [b, t, _, _] = out.dims();
        let width = condition.dims()[2];
        let newest = condition
            .slice([0..b, t - 1..t, 0..width])
            .reshape([b, width]);
        let actions = self.action_decoder.forward(newest, None);
        let rtg = predicted.map(|r| {
            let d = r.rtg.dims()[2];
            r.rtg.slice([0..b, t - 1..t, 0..d]).reshape([b, d])
        });
        Ok(Act {
            arm: actions.arm,
            gripper_open: burn::tensor::activation::sigmoid(actions.gripper_logits),
            rtg,
        })
    }
}

//! Parameter counts per module, trainable and frozen.

use burn::module::Module;
use serde::Serialize;

use crate::model::ReinboT;

#[derive(Debug, Clone, Serialize)]
pub struct ModuleParams {
    pub module: String,
    pub trainable: usize,
    pub frozen: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct ModelSummary {
    pub preset: reinbot_core::Preset,
    pub trainable_params: usize,
    pub frozen_params: usize,
    pub tokens_per_step: usize,
    pub history: usize,
    pub modules: Vec<ModuleParams>,
    /// A pretrained text encoder runs outside the network (its features are cached per
    /// instruction); it is not counted above.
    pub external_text_encoder: bool,
}

impl ReinboT {
    pub fn summary(&self) -> ModelSummary {
        let cfg = self.config();
        let vit = self.vision.vit.num_params();
        let mut modules = vec![
            ("text", self.text.num_params(), 0),
            ("state", self.state.num_params(), 0),
        ];
        if let Some(s) = &self.scene {
            modules.push(("scene", s.num_params(), 0));
        }
        let (vit_t, vit_f) = if cfg.vision.frozen {
            (0, vit)
        } else {
            (vit, 0)
        };
        modules.push(("vision.vit", vit_t, vit_f));
        modules.push((
            "vision.resampler+projections",
            self.vision.num_params() - vit,
            0,
        ));
        let everything = self.num_params();
        let listed: usize = modules.iter().map(|m| m.1 + m.2).sum();
        let heads = [
            ("backbone", self.backbone.num_params()),
            (
                "rtg_decoder",
                self.rtg_decoder.as_ref().map_or(0, |d| d.num_params()),
            ),
            ("action_decoder", self.action_decoder.num_params()),
            (
                "image_decoder",
                self.image_decoder.as_ref().map_or(0, |d| d.num_params()),
            ),
        ];
        let heads_total: usize = heads.iter().map(|h| h.1).sum();
        modules.push(("query_tokens", everything - listed - heads_total, 0));
        modules.extend(heads.iter().map(|&(n, p)| (n, p, 0)));
        let modules: Vec<ModuleParams> = modules
            .into_iter()
            .map(|(module, trainable, frozen)| ModuleParams {
                module: module.into(),
                trainable,
                frozen,
            })
            .collect();
        ModelSummary {
            preset: cfg.preset,
            trainable_params: modules.iter().map(|m| m.trainable).sum(),
            frozen_params: modules.iter().map(|m| m.frozen).sum(),
            tokens_per_step: cfg.layout().tokens_per_step(),
            history: cfg.backbone.history,
            modules,
            external_text_encoder: cfg.text.encoder.takes_features(),
        }
    }
}

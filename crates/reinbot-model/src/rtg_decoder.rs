//! The RTG decoder P_φ (paper Eq. 8, GR-MG's progress decoder): blocks over the sequence of
//! \[RTG\] outputs, causal in time, then a head to the RTG vector. Its last hidden layer ĝ_hidden
//! conditions the action decoder (Eq. 9-10). With `outcome` conditioning the head also
//! predicts the episode's outcome, one more output after the RTG vector.

use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;

use crate::block::{Activation, BlockConfig, Stack, causal_blocked};
use crate::config::RtgConfig;

#[derive(Module, Debug)]
pub struct RtgDecoder {
    embed: Linear,
    blocks: Stack,
    head: Linear,
    /// Length of the RTG vector; the head's outputs past it are the outcome.
    #[module(skip)]
    dim: usize,
}

/// ĝ and the hidden layer that produced it.
#[derive(Debug, Clone)]
pub struct RtgPrediction {
    /// [b, t, rtg dim]
    pub rtg: Tensor<3>,
    /// [b, t, 1], the outcome's upper expectile (`outcome` conditioning only).
    pub outcome: Option<Tensor<3>>,
    /// [b, t, width]
    pub hidden: Tensor<3>,
}

impl RtgDecoder {
    pub fn new(cfg: &RtgConfig, hidden: usize, device: &Device) -> Self {
        Self {
            embed: LinearConfig::new(hidden, cfg.width).init(device),
            blocks: Stack::new(
                cfg.layers,
                &BlockConfig::new(cfg.width, cfg.heads).with_activation(Activation::Gelu),
                device,
            ),
            head: LinearConfig::new(cfg.width, cfg.head_dim()).init(device),
            dim: cfg.dim,
        }
    }

    /// `rtg_tokens`: the backbone's \[RTG\] outputs [b, t, hidden]; `valid` [b, t] false at
    /// padded steps, which are not read.
    pub fn forward(&self, rtg_tokens: Tensor<3>, valid: Tensor<2, Bool>) -> RtgPrediction {
        let [b, t, _] = rtg_tokens.dims();
        let device = rtg_tokens.device();
        let padded = valid.bool_not().reshape([b, 1, t]).expand([b, t, t]);
        let blocked = causal_blocked(t, &device).expand([b, t, t]).bool_or(padded);
        let hidden = self
            .blocks
            .forward(self.embed.forward(rtg_tokens), Some(blocked));
        let out = self.head.forward(hidden.clone());
        let outputs = out.dims()[2];
        let outcome =
            (outputs > self.dim).then(|| out.clone().slice([0..b, 0..t, self.dim..outputs]));
        RtgPrediction {
            rtg: out.slice([0..b, 0..t, 0..self.dim]),
            outcome,
            hidden,
        }
    }
}

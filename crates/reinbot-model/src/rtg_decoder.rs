//! The RTG decoder P_φ (paper Eq. 8, GR-MG's progress decoder): blocks over the sequence of
//! [RTG] outputs, causal in time, then a head to the RTG vector. Its last hidden layer ĝ_hidden
//! conditions the action decoder (Eq. 9-10).

use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;

use crate::block::{Activation, BlockConfig, Stack, causal_blocked};
use crate::config::RtgConfig;

#[derive(Module, Debug)]
pub struct RtgDecoder {
    embed: Linear,
    blocks: Stack,
    head: Linear,
}

/// ĝ and the hidden layer that produced it.
#[derive(Debug, Clone)]
pub struct RtgPrediction {
    /// [b, t, rtg dim]
    pub rtg: Tensor<3>,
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
            head: LinearConfig::new(cfg.width, cfg.dim).init(device),
        }
    }

    /// `rtg_tokens`: the backbone's [RTG] outputs [b, t, hidden]; `valid` [b, t] false at
    /// padded steps, which are not read.
    pub fn forward(&self, rtg_tokens: Tensor<3>, valid: Tensor<2, Bool>) -> RtgPrediction {
        let [b, t, _] = rtg_tokens.dims();
        let device = rtg_tokens.device();
        let padded = valid.bool_not().reshape([b, 1, t]).expand([b, t, t]);
        let blocked = causal_blocked(t, &device).expand([b, t, t]).bool_or(padded);
        let hidden = self
            .blocks
            .forward(self.embed.forward(rtg_tokens), Some(blocked));
        RtgPrediction {
            rtg: self.head.forward(hidden.clone()),
            hidden,
        }
    }
}

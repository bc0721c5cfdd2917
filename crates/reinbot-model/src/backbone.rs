//! The GPT backbone over the GR-1 token layout: a learned timestep embedding added to input
//! tokens (not to queries), the layout's attention mask plus a padding mask, and a stack of
//! [`Block`]s.

use burn::nn::{Embedding, EmbeddingConfig, LayerNorm, LayerNormConfig};
use burn::prelude::*;

use crate::block::{Activation, Block, BlockConfig};
use crate::config::BackboneConfig;
use crate::layout::TokenLayout;

#[derive(Module, Debug)]
pub struct Backbone {
    time: Embedding,
    blocks: Vec<Block>,
    ln_out: LayerNorm,
}

impl BackboneConfig {
    pub fn init(&self, device: &Device) -> Backbone {
        Backbone {
            time: EmbeddingConfig::new(self.history, self.hidden).init(device),
            blocks: (0..self.layers)
                .map(|_| {
                    BlockConfig::new(self.hidden, self.heads)
                        .with_mlp_ratio(self.mlp_ratio)
                        .with_dropout(self.dropout)
                        .with_activation(Activation::Relu)
                        .init(device)
                })
                .collect(),
            ln_out: LayerNormConfig::new(self.hidden).init(device),
        }
    }
}

impl Backbone {
    /// `tokens`: [batch, steps, tokens_per_step, hidden] laid out as `layout`;
    /// `valid`: [batch, steps], false for padded timesteps (before an episode starts).
    /// Returns the same shape.
    pub fn forward(
        &self,
        tokens: Tensor<4>,
        layout: &TokenLayout,
        valid: Option<Tensor<2, Bool>>,
    ) -> Tensor<4> {
        let [b, t, p, h] = tokens.dims();
        let device = tokens.device();
        assert_eq!(
            p,
            layout.tokens_per_step(),
            "tokens do not match the layout"
        );
        // Timestep embedding on input tokens only.
        let steps = Tensor::<1, Int>::arange(0..t as i64, &device).reshape([1, t]);
        let time = self.time.forward(steps).reshape([1, t, 1, h]);
        let is_input: Vec<f32> = layout
            .slots
            .iter()
            .map(|s| if s.is_query() { 0.0 } else { 1.0 })
            .collect();
        let is_input = Tensor::<1>::from_floats(is_input.as_slice(), &device).reshape([1, 1, p, 1]);
        let x = tokens + time * is_input;
        // [batch, n, n] mask: the layout's, plus keys of padded timesteps.
        let n = t * p;
        let blocked = Tensor::<1, Bool>::from_bool(
            TensorData::new(layout.attention_blocked(t), [n * n]),
            &device,
        )
        .reshape([1, n, n])
        .expand([b, n, n]);
        let blocked = match valid {
            Some(v) => {
                let pad_keys = v
                    .bool_not()
                    .reshape([b, t, 1])
                    .expand([b, t, p])
                    .reshape([b, 1, n])
                    .expand([b, n, n]);
                blocked.bool_or(pad_keys)
            }
            None => blocked,
        };
        let mut x = x.reshape([b, n, h]);
        for block in &self.blocks {
            x = block.forward(x, Some(blocked.clone()));
        }
        self.ln_out.forward(x).reshape([b, t, p, h])
    }
}

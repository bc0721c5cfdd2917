//! The GPT backbone over the GR-1 token layout: a learned timestep embedding added to input
//! tokens (not to queries), the layout's attention mask plus a padding mask, and a stack of
//! [`Block`]s. Only the query tokens' outputs leave it.

use burn::nn::{Embedding, EmbeddingConfig, LayerNorm, LayerNormConfig};
use burn::prelude::*;

use crate::attention::SplitMasks;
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
    /// The timestep embedding added to input tokens (queries carry none).
    fn add_time(&self, tokens: Tensor<4>, layout: &TokenLayout) -> Tensor<4> {
        let [_, t, p, h] = tokens.dims();
        let device = tokens.device();
        let steps = Tensor::<1, Int>::arange(0..t as i64, &device).reshape([1, t]);
        let time = self.time.forward(steps).reshape([1, t, 1, h]);
        let is_input: Vec<f32> = layout
            .slots
            .iter()
            .map(|s| if s.is_query() { 0.0 } else { 1.0 })
            .collect();
        let is_input = Tensor::<1>::from_floats(is_input.as_slice(), &device).reshape([1, 1, p, 1]);
        tokens + time * is_input
    }

    /// `tokens`: [batch, steps, tokens_per_step, hidden] laid out as `layout` (inputs, then
    /// queries, in every step); `valid`: [batch, steps], false for padded timesteps (before an
    /// episode starts). Returns the query tokens' outputs [batch, steps, queries_per_step,
    /// hidden], the only ones anything reads.
    ///
    /// The same outputs as [`Backbone::forward_full`] (test), computed without the work that
    /// mask throws away: no input attends to a query and no query to another, so inputs attend
    /// among themselves, each query to the inputs and itself, and the last layer updates the
    /// queries only.
    pub fn forward(
        &self,
        tokens: Tensor<4>,
        layout: &TokenLayout,
        valid: Option<Tensor<2, Bool>>,
    ) -> Tensor<4> {
        let [b, t, p, h] = tokens.dims();
        assert_eq!(
            p,
            layout.tokens_per_step(),
            "tokens do not match the layout"
        );
        assert!(
            layout.queries_last(),
            "the layout must list inputs before queries"
        );
        let (p_in, pq) = (layout.inputs_per_step(), layout.queries_per_step());
        let device = tokens.device();
        let x = self.add_time(tokens, layout);
        let mut inputs = x
            .clone()
            .slice([0..b, 0..t, 0..p_in, 0..h])
            .reshape([b, t * p_in, h]);
        let mut queries = x.slice([0..b, 0..t, p_in..p, 0..h]).reshape([b, t * pq, h]);
        let masks = split_masks(b, t, p_in, pq, valid, &device);
        let last = self.blocks.len().saturating_sub(1);
        for (i, block) in self.blocks.iter().enumerate() {
            let (next_inputs, next_queries) =
                block.forward_split(inputs.clone(), queries, &masks, i < last);
            queries = next_queries;
            if let Some(next) = next_inputs {
                inputs = next;
            }
        }
        self.ln_out.forward(queries).reshape([b, t, pq, h])
    }

    /// Every token through every layer under the layout's full [n, n] mask: the definition
    /// that [`Backbone::forward`] computes faster, kept to test it against. Returns
    /// [batch, steps, tokens_per_step, hidden].
    pub fn forward_full(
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
        let x = self.add_time(tokens, layout);
        // [batch, n, n] mask: the layout's, plus keys of padded timesteps.
        let n = t * p;
        let blocked = Tensor::<1, Bool>::from_bool(
            TensorData::new(layout.attention_blocked(t), [n * n]),
            &device,
        )
        .reshape([1, n, n])
        .expand([b, n, n]);
        let blocked = match valid {
            Some(v) => blocked.bool_or(pad_keys(&v, p).reshape([b, 1, n]).expand([b, n, n])),
            None => blocked,
        };
        let mut x = x.reshape([b, n, h]);
        for block in &self.blocks {
            x = block.forward(x, Some(blocked.clone()));
        }
        self.ln_out.forward(x).reshape([b, t, p, h])
    }
}

/// [b, t·per_step], true at the tokens of padded steps.
fn pad_keys(valid: &Tensor<2, Bool>, per_step: usize) -> Tensor<2, Bool> {
    let [b, t] = valid.dims();
    valid
        .clone()
        .bool_not()
        .reshape([b, t, 1])
        .expand([b, t, per_step])
        .reshape([b, t * per_step])
}

/// The masks of the split attention for `t` steps of `p_in` inputs and `pq` queries: inputs
/// causal among themselves (inputs precede queries in each step, so input order is time
/// order), a query reads the inputs of its own and earlier steps, padded steps are not read.
fn split_masks(
    b: usize,
    t: usize,
    p_in: usize,
    pq: usize,
    valid: Option<Tensor<2, Bool>>,
    device: &Device,
) -> SplitMasks {
    let (n_in, nq) = (t * p_in, t * pq);
    let index = Tensor::<1, Int>::arange(0..n_in as i64, device);
    let causal = index
        .clone()
        .reshape([1, n_in])
        .expand([n_in, n_in])
        .greater(index.reshape([n_in, 1]).expand([n_in, n_in]))
        .reshape([1, n_in, n_in]);
    let steps = Tensor::<1, Int>::arange(0..t as i64, device);
    let key_step = steps.clone().reshape([1, 1, t, 1]).expand([t, pq, t, p_in]);
    let query_step = steps.reshape([t, 1, 1, 1]).expand([t, pq, t, p_in]);
    let future = key_step.greater(query_step).reshape([1, nq, n_in]);
    match valid {
        None => SplitMasks::new(Some(causal), future, None),
        Some(v) => {
            let padded_inputs = pad_keys(&v, p_in).reshape([b, 1, n_in]);
            SplitMasks::new(
                Some(
                    causal
                        .expand([b, n_in, n_in])
                        .bool_or(padded_inputs.clone().expand([b, n_in, n_in])),
                ),
                future
                    .expand([b, nq, n_in])
                    .bool_or(padded_inputs.expand([b, nq, n_in])),
                Some(pad_keys(&v, pq)),
            )
        }
    }
}

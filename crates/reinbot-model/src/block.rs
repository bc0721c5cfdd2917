//! A pre-norm transformer block: `x + attn(ln(x)); x + mlp(ln(x))`. GPT-2 style with ReLU in the
//! backbone (docs/DESIGN.md §3), GELU in the ViT and the heads.

use burn::nn::{Dropout, DropoutConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::{gelu, relu};
use serde::{Deserialize, Serialize};

use crate::attention::{Attention, AttentionConfig, SplitMasks};
use crate::random::dropout;
use crate::rows::{on_row_halves, token_rows};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Activation {
    Relu,
    Gelu,
    /// `x · sigmoid(1.702 x)`, OpenAI CLIP's.
    QuickGelu,
}

impl Activation {
    pub fn apply<const D: usize>(self, x: Tensor<D>) -> Tensor<D> {
        match self {
            Activation::Relu => relu(x),
            Activation::Gelu => gelu(x),
            Activation::QuickGelu => x.clone() * burn::tensor::activation::sigmoid(x * 1.702),
        }
    }
}

#[derive(Config, Debug)]
pub struct BlockConfig {
    pub hidden: usize,
    pub heads: usize,
    #[config(default = 4)]
    pub mlp_ratio: usize,
    #[config(default = 0.0)]
    pub dropout: f64,
    #[config(default = "Activation::Gelu")]
    pub activation: Activation,
}

/// ```
/// use burn::prelude::*;
/// use reinbot_model::BlockConfig;
/// let device = Device::flex();
/// let block = BlockConfig::new(16, 2).init(&device);
/// let x = Tensor::<3>::zeros([2, 5, 16], &device);
/// assert_eq!(block.forward(x, None).dims(), [2, 5, 16]);
/// ```
#[derive(Module, Debug)]
pub struct Block {
    ln_attn: LayerNorm,
    attn: Attention,
    ln_mlp: LayerNorm,
    fc: Linear,
    proj: Linear,
    dropout: Dropout,
    #[module(skip)]
    activation: Activation,
}

impl BlockConfig {
    pub fn init(&self, device: &Device) -> Block {
        Block {
            ln_attn: LayerNormConfig::new(self.hidden).init(device),
            attn: AttentionConfig::new(self.hidden, self.heads)
                .with_dropout(self.dropout)
                .init(device),
            ln_mlp: LayerNormConfig::new(self.hidden).init(device),
            fc: LinearConfig::new(self.hidden, self.hidden * self.mlp_ratio).init(device),
            proj: LinearConfig::new(self.hidden * self.mlp_ratio, self.hidden).init(device),
            dropout: DropoutConfig::new(self.dropout).init(),
            activation: self.activation,
        }
    }
}

impl Block {
    /// A block from its layers, e.g. a pretrained checkpoint's (pre-norm: `ln_attn`, attention,
    /// residual; `ln_mlp`, `fc`, activation, `proj`, residual).
    pub fn from_parts(
        ln_attn: LayerNorm,
        attn: Attention,
        ln_mlp: LayerNorm,
        fc: Linear,
        proj: Linear,
        activation: Activation,
    ) -> Self {
        Self {
            ln_attn,
            attn,
            ln_mlp,
            fc,
            proj,
            dropout: DropoutConfig::new(0.0).init(),
            activation,
        }
    }

    /// `x`: [batch, tokens, hidden]; `blocked`: [batch or 1, tokens, tokens], true where a token
    /// may not attend.
    pub fn forward(&self, x: Tensor<3>, blocked: Option<Tensor<3, Bool>>) -> Tensor<3> {
        let h = self.ln_attn.forward(x.clone());
        let x = x + dropout(&self.dropout, self.attn.forward(h.clone(), h, blocked));
        let h = self.ln_mlp.forward(x.clone());
        let h = self.proj.forward(self.activation.apply(self.fc.forward(h)));
        x + dropout(&self.dropout, h)
    }
}

impl Block {
    /// [`Block::forward`] over the GPT layout with inputs and queries apart
    /// ([`Attention::forward_split`]); without `inputs_out` the inputs' update (attention
    /// output, MLP) is skipped and `None` returned.
    pub fn forward_split(
        &self,
        inputs: Tensor<3>,
        queries: Tensor<3>,
        masks: &SplitMasks,
        inputs_out: bool,
    ) -> (Option<Tensor<3>>, Tensor<3>) {
        let (attn_in, attn_q) = self.attn.forward_split(
            self.ln_attn.forward(inputs.clone()),
            self.ln_attn.forward(queries.clone()),
            masks,
            inputs_out,
        );
        let residual = |x: Tensor<3>, a: Tensor<3>| {
            let x = x + dropout(&self.dropout, a);
            let h = self.ln_mlp.forward(x.clone());
            let h = self.proj.forward(self.activation.apply(self.fc.forward(h)));
            x + dropout(&self.dropout, h)
        };
        (
            // Row-wise: two halves on two threads when acting.
            attn_in.map(|a| {
                let [out] = on_row_halves(&inputs, |r| {
                    [residual(token_rows(&inputs, r.clone()), token_rows(&a, r))]
                });
                out
            }),
            residual(queries, attn_q),
        )
    }
}

/// A stack of blocks with a final norm: the transformer every head uses.
#[derive(Module, Debug)]
pub struct Stack {
    blocks: Vec<Block>,
    ln_out: LayerNorm,
}

impl Stack {
    pub fn new(layers: usize, block: &BlockConfig, device: &Device) -> Self {
        Self {
            blocks: (0..layers).map(|_| block.init(device)).collect(),
            ln_out: LayerNormConfig::new(block.hidden).init(device),
        }
    }

    pub fn from_parts(blocks: Vec<Block>, ln_out: LayerNorm) -> Self {
        Self { blocks, ln_out }
    }

    pub fn forward(&self, mut x: Tensor<3>, blocked: Option<Tensor<3, Bool>>) -> Tensor<3> {
        for block in &self.blocks {
            x = block.forward(x, blocked.clone());
        }
        self.ln_out.forward(x)
    }
}

/// `[1, n, n]`, true above the diagonal: token i may read tokens ≤ i only.
pub fn causal_blocked(n: usize, device: &Device) -> Tensor<3, Bool> {
    let v: Vec<bool> = (0..n * n).map(|i| i % n > i / n).collect();
    Tensor::<1, Bool>::from_bool(TensorData::new(v, [n * n]), device).reshape([1, n, n])
}

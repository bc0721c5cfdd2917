//! A GPT-2 block: pre-norm masked self-attention and a ReLU MLP, each with a residual.

use burn::nn::attention::{MhaInput, MultiHeadAttention, MultiHeadAttentionConfig};
use burn::nn::{Dropout, DropoutConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;

#[derive(Config, Debug)]
pub struct BlockConfig {
    pub hidden: usize,
    pub heads: usize,
    #[config(default = 4)]
    pub mlp_ratio: usize,
    #[config(default = 0.1)]
    pub dropout: f64,
}

/// `x + attn(ln(x)); x + mlp(ln(x))`.
///
/// ```
/// use burn::prelude::*;
/// use reinbot_model::block::BlockConfig;
/// let device = Device::flex();
/// let block = BlockConfig::new(16, 2).init(&device);
/// let x = Tensor::<3>::zeros([2, 5, 16], &device);
/// assert_eq!(block.forward(x, None).dims(), [2, 5, 16]);
/// ```
#[derive(Module, Debug)]
pub struct Block {
    ln_attn: LayerNorm,
    attn: MultiHeadAttention,
    ln_mlp: LayerNorm,
    fc: Linear,
    proj: Linear,
    dropout: Dropout,
}

impl BlockConfig {
    pub fn init(&self, device: &Device) -> Block {
        Block {
            ln_attn: LayerNormConfig::new(self.hidden).init(device),
            attn: MultiHeadAttentionConfig::new(self.hidden, self.heads)
                .with_dropout(self.dropout)
                .init(device),
            ln_mlp: LayerNormConfig::new(self.hidden).init(device),
            fc: LinearConfig::new(self.hidden, self.hidden * self.mlp_ratio).init(device),
            proj: LinearConfig::new(self.hidden * self.mlp_ratio, self.hidden).init(device),
            dropout: DropoutConfig::new(self.dropout).init(),
        }
    }
}

impl Block {
    /// `x`: [batch, tokens, hidden]; `blocked`: [batch, tokens, tokens], true where a token may
    /// not attend.
    pub fn forward(&self, x: Tensor<3>, blocked: Option<Tensor<3, Bool>>) -> Tensor<3> {
        let h = self.ln_attn.forward(x.clone());
        let mut input = MhaInput::self_attn(h);
        if let Some(m) = blocked {
            input = input.mask_attn(m);
        }
        let x = x + self.dropout.forward(self.attn.forward(input).context);
        let h = self.ln_mlp.forward(x.clone());
        let h = self
            .proj
            .forward(burn::tensor::activation::relu(self.fc.forward(h)));
        x + self.dropout.forward(h)
    }
}

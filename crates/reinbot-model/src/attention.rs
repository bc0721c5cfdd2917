//! Multi-head attention with separate query and key/value inputs and an inner width that may
//! differ from the model width (GR-1's resampler: 4 heads × 128 at width 768).

use burn::nn::{Dropout, DropoutConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::softmax;
use burn::tensor::module::attention;
use burn::tensor::ops::AttentionModuleOptions;

use crate::random::dropout;

#[derive(Config, Debug)]
pub struct AttentionConfig {
    /// Width of the inputs and the output.
    pub width: usize,
    pub heads: usize,
    /// Width of one head; `width / heads` when not set.
    pub head_dim: Option<usize>,
    #[config(default = 0.0)]
    pub dropout: f64,
    #[config(default = true)]
    pub bias: bool,
}

/// `softmax(q kᵀ / √d) v` over `heads` heads.
///
/// ```
/// use burn::prelude::*;
/// use reinbot_model::attention::AttentionConfig;
/// let device = Device::flex();
/// let attn = AttentionConfig::new(16, 2).init(&device);
/// let q = Tensor::<3>::zeros([2, 3, 16], &device);
/// let kv = Tensor::<3>::zeros([2, 7, 16], &device);
/// assert_eq!(attn.forward(q, kv, None).dims(), [2, 3, 16]);
/// ```
#[derive(Module, Debug)]
pub struct Attention {
    pub query: Linear,
    pub key: Linear,
    pub value: Linear,
    pub out: Linear,
    heads: usize,
    head_dim: usize,
    dropout: Dropout,
}

impl AttentionConfig {
    pub fn init(&self, device: &Device) -> Attention {
        let head_dim = self.head_dim.unwrap_or_else(|| self.width / self.heads);
        let inner = head_dim * self.heads;
        let lin = |a, b| LinearConfig::new(a, b).with_bias(self.bias).init(device);
        Attention {
            query: lin(self.width, inner),
            key: lin(self.width, inner),
            value: lin(self.width, inner),
            out: LinearConfig::new(inner, self.width).init(device),
            heads: self.heads,
            head_dim,
            dropout: DropoutConfig::new(self.dropout).init(),
        }
    }
}

impl Attention {
    /// `queries`: [batch, nq, width]; `context`: [batch, nk, width]; `blocked`: [batch or 1, nq,
    /// nk], true where a query may not attend to a key. Returns [batch, nq, width].
    pub fn forward(
        &self,
        queries: Tensor<3>,
        context: Tensor<3>,
        blocked: Option<Tensor<3, Bool>>,
    ) -> Tensor<3> {
        let [b, nq, _] = queries.dims();
        let nk = context.dims()[1];
        let (h, d) = (self.heads, self.head_dim);
        let split = |x: Tensor<3>, n: usize| x.reshape([b, n, h, d]).swap_dims(1, 2); // [b, h, n, d]
        let q = split(self.query.forward(queries), nq);
        let k = split(self.key.forward(context.clone()), nk);
        let v = split(self.value.forward(context), nk);
        let mask = blocked.map(|mask| {
            let mb = mask.dims()[0];
            mask.reshape([mb, 1, nq, nk]).expand([b, h, nq, nk])
        });
        let mixed = if q.device().is_autodiff() {
            // Scaling q (n·d entries) instead of the scores (n² entries) saves a pass each way.
            let q = q * (1.0 / (d as f64).sqrt());
            let mut scores = q.matmul(k.swap_dims(2, 3)); // [b, h, nq, nk]
            if let Some(mask) = mask {
                scores = scores.mask_fill(mask, -1.0e9);
            }
            dropout(&self.dropout, softmax(scores, 3)).matmul(v)
        } else {
            // No gradient and no dropout: the backend's fused attention.
            attention(q, k, v, mask, None, AttentionModuleOptions::default())
        };
        let mixed = mixed.swap_dims(1, 2).reshape([b, nq, h * d]);
        self.out.forward(mixed)
    }
}

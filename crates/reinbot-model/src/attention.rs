//! Multi-head attention with separate query and key/value inputs and an inner width that may
//! differ from the model width (GR-1's resampler: 4 heads × 128 at width 768).

use burn::nn::{Dropout, DropoutConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::softmax;
use burn::tensor::module::attention;
use burn::tensor::ops::AttentionModuleOptions;

use crate::attention_kernel::{self, AttentionOperands, OwnKeys};
use crate::random::dropout;
use crate::rows::{on_row_halves, token_rows};

/// The masks of [`Attention::forward_split`], true where attention is blocked.
#[derive(Debug, Clone)]
pub struct SplitMasks {
    /// [batch or 1, n_in, n_in]; None: every input reads every input.
    pub inputs: Option<Tensor<3, Bool>>,
    /// [batch or 1, nq, n_in].
    pub queries: Tensor<3, Bool>,
    /// [batch, nq]: queries at padded steps, whose own key is blocked too.
    pub queries_padded: Option<Tensor<2, Bool>>,
    /// The same masks in host memory, read back once per forward pass for the host kernel.
    host: std::sync::OnceLock<HostMasks>,
}

#[derive(Debug, Clone)]
struct HostMasks {
    inputs: Option<Vec<bool>>,
    queries: Vec<bool>,
    queries_padded: Option<Vec<bool>>,
}

impl SplitMasks {
    pub fn new(
        inputs: Option<Tensor<3, Bool>>,
        queries: Tensor<3, Bool>,
        queries_padded: Option<Tensor<2, Bool>>,
    ) -> Self {
        Self {
            inputs,
            queries,
            queries_padded,
            host: std::sync::OnceLock::new(),
        }
    }

    fn host(&self) -> &HostMasks {
        self.host.get_or_init(|| HostMasks {
            inputs: self.inputs.clone().map(host_bools),
            queries: host_bools(self.queries.clone()),
            queries_padded: self.queries_padded.clone().map(host_bools),
        })
    }
}

/// Whether a forward pass runs [`attention_kernel`]: no gradient, f32 on the CPU backend
/// (elsewhere the backend's own kernels stay on the device).
fn runs_host_kernel(x: &Tensor<3>) -> bool {
    let device = x.device();
    !device.is_autodiff() && device == Device::flex() && x.dtype() == burn::tensor::DType::F32
}

/// Keys and values of `n` tokens, [b, n, heads · head_dim] each, in host memory.
struct HostKeys {
    n: usize,
    keys: TensorData,
    values: TensorData,
}

impl HostKeys {
    fn new(keys: Tensor<3>, values: Tensor<3>) -> Self {
        Self {
            n: keys.dims()[1],
            keys: keys.into_data(),
            values: values.into_data(),
        }
    }
}

fn slice(x: &TensorData) -> &[f32] {
    x.as_slice::<f32>()
        .expect("the dtype is f32, checked by runs_host_kernel")
}

fn host_bools<const D: usize>(x: Tensor<D, Bool>) -> Vec<bool> {
    let data = x.into_data();
    if let Ok(v) = data.as_slice::<bool>() {
        return v.to_vec();
    }
    if let Ok(v) = data.as_slice::<u8>() {
        return v.iter().map(|&b| b != 0).collect();
    }
    data.iter::<bool>().collect()
}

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
/// use reinbot_model::AttentionConfig;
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
        if runs_host_kernel(&queries) {
            let kv = self.host_keys(context);
            let blocked = blocked.map(host_bools);
            let q = self.query.forward(queries);
            return self
                .out
                .forward(self.host_attention(q, &kv, blocked.as_deref(), None));
        }
        let split = |x: Tensor<3>, n: usize| x.reshape([b, n, h, d]).swap_dims(1, 2); // [b, h, n, d]
        let q = split(self.query.forward(queries), nq);
        let k = split(self.key.forward(context.clone()), nk);
        let v = split(self.value.forward(context), nk);
        let mask = blocked.map(|mask| {
            let mb = mask.dims()[0];
            mask.reshape([mb, 1, nq, nk]).expand([b, h, nq, nk])
        });
        let mixed = self
            .attend(q, k, v, mask)
            .swap_dims(1, 2)
            .reshape([b, nq, h * d]);
        self.out.forward(mixed)
    }

    /// [`attention_kernel::attention`] on rows `q` [b, nq, h·d], `k`, `v` [b, nk, h·d] (read
    /// back to the host) with `blocked` [1 or b, nq, nk] and each query's own key and value, if
    /// given, with the queries whose own key is blocked ([b, nq]). Returns [b, nq, h·d].
    fn host_attention(
        &self,
        q: Tensor<3>,
        kv: &HostKeys,
        blocked: Option<&[bool]>,
        own: Option<(&HostKeys, Option<&[bool]>)>,
    ) -> Tensor<3> {
        let [b, nq, width] = q.dims();
        let device = q.device();
        let q = q.into_data();
        let out = attention_kernel::attention(&AttentionOperands {
            batch: b,
            heads: self.heads,
            head_dim: self.head_dim,
            queries: slice(&q),
            nq,
            keys: slice(&kv.keys),
            values: slice(&kv.values),
            nk: kv.n,
            blocked,
            own: own.map(|(own, padded)| OwnKeys {
                keys: slice(&own.keys),
                values: slice(&own.values),
                blocked: padded,
            }),
            scale: 1.0 / (self.head_dim as f32).sqrt(),
        });
        Tensor::from_data(TensorData::new(out, [b, nq, width]), &device)
    }

    /// The keys and values of `x` [b, n, width], in host memory.
    fn host_keys(&self, x: Tensor<3>) -> HostKeys {
        HostKeys::new(self.key.forward(x.clone()), self.value.forward(x))
    }

    /// `softmax(q kᵀ / √d) v` per head, q, k, v [b, h, n, d], `mask` [b, h, nq, nk] true where
    /// blocked.
    fn attend(
        &self,
        q: Tensor<4>,
        k: Tensor<4>,
        v: Tensor<4>,
        mask: Option<Tensor<4, Bool>>,
    ) -> Tensor<4> {
        if q.device().is_autodiff() {
            // Scaling q (n·d entries) instead of the scores (n² entries) saves a pass each way.
            let q = q * (1.0 / (self.head_dim as f64).sqrt());
            let mut scores = q.matmul(k.swap_dims(2, 3)); // [b, h, nq, nk]
            if let Some(mask) = mask {
                scores = scores.mask_fill(mask, -1.0e9);
            }
            dropout(&self.dropout, softmax(scores, 3)).matmul(v)
        } else {
            // No gradient and no dropout off the CPU backend (the CPU runs
            // `attention_kernel`): the backend's fused attention.
            attention(q, k, v, mask, None, AttentionModuleOptions::default())
        }
    }

    /// The GPT layout's attention with inputs and queries apart. Input tokens attend to input
    /// tokens (`masks.inputs`); each query attends to the input tokens (`masks.queries`) and to
    /// itself (unless `masks.queries_padded` says it is padding), never to another query: the full mask over
    /// [inputs; queries] without the score columns that it blocks anyway. Returns the inputs'
    /// outputs (when `inputs_out`: a last layer has no reader of them) and the queries'.
    pub fn forward_split(
        &self,
        inputs: Tensor<3>,
        queries: Tensor<3>,
        masks: &SplitMasks,
        inputs_out: bool,
    ) -> (Option<Tensor<3>>, Tensor<3>) {
        if runs_host_kernel(&inputs) {
            return self.forward_split_host(inputs, queries, masks, inputs_out);
        }
        let [b, n_in, _] = inputs.dims();
        let nq = queries.dims()[1];
        let (h, d) = (self.heads, self.head_dim);
        let split = |x: Tensor<3>, n: usize| x.reshape([b, n, h, d]).swap_dims(1, 2); // [b, h, n, d]
        let merge =
            |x: Tensor<4>, n: usize| self.out.forward(x.swap_dims(1, 2).reshape([b, n, h * d]));
        let scale = 1.0 / (d as f64).sqrt();
        let k_in = split(self.key.forward(inputs.clone()), n_in);
        let v_in = split(self.value.forward(inputs.clone()), n_in);
        let expand = |m: &Tensor<3, Bool>, n: usize| {
            let mb = m.dims()[0];
            m.clone().reshape([mb, 1, n, n_in]).expand([b, h, n, n_in])
        };

        let inputs_out = inputs_out.then(|| {
            let q = split(self.query.forward(inputs), n_in);
            let mask = masks.inputs.as_ref().map(|m| expand(m, n_in));
            let mixed = self.attend(q, k_in.clone(), v_in.clone(), mask);
            merge(mixed, n_in)
        });

        let q = split(self.query.forward(queries.clone()), nq) * scale;
        let k_q = split(self.key.forward(queries.clone()), nq);
        let v_q = split(self.value.forward(queries), nq);
        let to_inputs = q
            .clone()
            .matmul(k_in.swap_dims(2, 3))
            .mask_fill(expand(&masks.queries, nq), -1.0e9); // [b, h, nq, n_in]
        let mut to_self = (q * k_q).sum_dim(3); // [b, h, nq, 1]
        if let Some(padded) = &masks.queries_padded {
            let padded = padded.clone().reshape([b, 1, nq, 1]).expand([b, h, nq, 1]);
            to_self = to_self.mask_fill(padded, -1.0e9);
        }
        let weights = dropout(
            &self.dropout,
            softmax(Tensor::cat(vec![to_inputs, to_self], 3), 3),
        );
        let on_inputs = weights.clone().slice([0..b, 0..h, 0..nq, 0..n_in]);
        let on_self = weights.slice([0..b, 0..h, 0..nq, n_in..n_in + 1]);
        let mixed = on_inputs.matmul(v_in) + on_self * v_q;
        (inputs_out, merge(mixed, nq))
    }

    /// [`Attention::forward_split`] through [`attention_kernel`]: the queries read the inputs'
    /// keys and their own.
    fn forward_split_host(
        &self,
        inputs: Tensor<3>,
        queries: Tensor<3>,
        masks: &SplitMasks,
        inputs_out: bool,
    ) -> (Option<Tensor<3>>, Tensor<3>) {
        let host = masks.host();
        // Projections and the output layer are row-wise: two halves on two threads. k, v and q
        // of the inputs go through one join, not a join for k, v and another for q: the second
        // join and its concatenation cost ~8% of a `small` act when tried.
        let (kv_in, q_in) = if inputs_out {
            let [k, v, q] = on_row_halves(&inputs, |r| {
                let x = token_rows(&inputs, r);
                [
                    self.key.forward(x.clone()),
                    self.value.forward(x.clone()),
                    self.query.forward(x),
                ]
            });
            (HostKeys::new(k, v), Some(q))
        } else {
            // A last layer: nothing reads the inputs' outputs, so no input queries.
            let [k, v] = on_row_halves(&inputs, |r| {
                let x = token_rows(&inputs, r);
                [self.key.forward(x.clone()), self.value.forward(x)]
            });
            (HostKeys::new(k, v), None)
        };
        let inputs_out = q_in.map(|q| {
            let mixed = self.host_attention(q, &kv_in, host.inputs.as_deref(), None);
            let [out] = on_row_halves(&mixed, |r| [self.out.forward(token_rows(&mixed, r))]);
            out
        });
        let own = self.host_keys(queries.clone());
        let q = self.query.forward(queries);
        let mixed = self.host_attention(
            q,
            &kv_in,
            Some(&host.queries),
            Some((&own, host.queries_padded.as_deref())),
        );
        (inputs_out, self.out.forward(mixed))
    }
}

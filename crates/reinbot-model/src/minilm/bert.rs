//! A BERT encoder (post-norm, exact-erf GELU) as Hugging Face's `BertModel` computes it, with
//! weights read from its safetensors names.

use burn::nn::{Embedding, LayerNorm, Linear};
use burn::prelude::*;
use burn::tensor::activation::gelu;

use crate::ModelError;
use crate::attention::{Attention, AttentionConfig};
use crate::hf_weights::{HfWeights, parse};

/// The fields of HF `config.json` that matter here.
#[derive(Debug, Clone, serde::Deserialize)]
pub struct BertConfig {
    pub vocab_size: usize,
    pub hidden_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub intermediate_size: usize,
    pub max_position_embeddings: usize,
    pub type_vocab_size: usize,
    pub layer_norm_eps: f64,
    pub hidden_act: String,
}

#[derive(Module, Debug)]
struct BertLayer {
    attention: Attention,
    ln_attention: LayerNorm,
    intermediate: Linear,
    output: Linear,
    ln_output: LayerNorm,
}

#[derive(Module, Debug)]
pub struct Bert {
    words: Embedding,
    positions: Embedding,
    token_types: Embedding,
    ln_embeddings: LayerNorm,
    layers: Vec<BertLayer>,
}

impl Bert {
    /// Loads `model.safetensors` laid out as HF `BertModel` (names without a `bert.` prefix).
    pub fn load(
        cfg: &BertConfig,
        bytes: &[u8],
        path: &str,
        device: &Device,
    ) -> Result<Self, ModelError> {
        if cfg.hidden_act != "gelu" {
            return Err(ModelError::File {
                path: path.into(),
                message: format!(
                    "hidden_act `{}` is not supported (expected gelu)",
                    cfg.hidden_act
                ),
            });
        }
        let file = parse(bytes, path)?;
        let w = HfWeights {
            file: &file,
            path,
            device,
        };
        let (h, eps) = (cfg.hidden_size, cfg.layer_norm_eps);
        let mut layers = Vec::new();
        for i in 0..cfg.num_hidden_layers {
            let p = format!("encoder.layer.{i}");
            let mut attention = AttentionConfig::new(h, cfg.num_attention_heads).init(device);
            attention.query = w.linear(&format!("{p}.attention.self.query"), h, h)?;
            attention.key = w.linear(&format!("{p}.attention.self.key"), h, h)?;
            attention.value = w.linear(&format!("{p}.attention.self.value"), h, h)?;
            attention.out = w.linear(&format!("{p}.attention.output.dense"), h, h)?;
            layers.push(BertLayer {
                attention,
                ln_attention: w.layer_norm(&format!("{p}.attention.output.LayerNorm"), h, eps)?,
                intermediate: w.linear(
                    &format!("{p}.intermediate.dense"),
                    h,
                    cfg.intermediate_size,
                )?,
                output: w.linear(&format!("{p}.output.dense"), cfg.intermediate_size, h)?,
                ln_output: w.layer_norm(&format!("{p}.output.LayerNorm"), h, eps)?,
            });
        }
        Ok(Self {
            words: w.embedding("embeddings.word_embeddings.weight", cfg.vocab_size, h)?,
            positions: w.embedding(
                "embeddings.position_embeddings.weight",
                cfg.max_position_embeddings,
                h,
            )?,
            token_types: w.embedding(
                "embeddings.token_type_embeddings.weight",
                cfg.type_vocab_size,
                h,
            )?,
            ln_embeddings: w.layer_norm("embeddings.LayerNorm", h, eps)?,
            layers,
        }
        .no_grad())
    }

    /// `ids` [b, n] with `mask` [b, n] (1 real, 0 padding) → last hidden state [b, n, hidden].
    pub fn forward(&self, ids: Tensor<2, Int>, mask: Tensor<2>) -> Tensor<3> {
        let [b, n] = ids.dims();
        let device = ids.device();
        let positions = Tensor::<1, Int>::arange(0..n as i64, &device)
            .reshape([1, n])
            .expand([b, n]);
        let x = self.words.forward(ids.clone())
            + self.positions.forward(positions)
            + self.token_types.forward(ids.zeros_like());
        let mut x = self.ln_embeddings.forward(x);
        let blocked = mask.lower_elem(0.5).reshape([b, 1, n]).expand([b, n, n]);
        for layer in &self.layers {
            let a = layer
                .attention
                .forward(x.clone(), x.clone(), Some(blocked.clone()));
            x = layer.ln_attention.forward(x + a);
            let h = layer
                .output
                .forward(gelu(layer.intermediate.forward(x.clone())));
            x = layer.ln_output.forward(x + h);
        }
        x
    }
}

//! CLIP's text tower (GR-1's frozen language encoder, `openai/clip-vit-base-patch32`) read from
//! the folder `transformers` writes for `CLIPModel`, `CLIPTextModel` or
//! `CLIPTextModelWithProjection`: pre-norm layers under a causal mask, the final layer norm,
//! the state at the end-of-text token, projected where the folder has `text_projection`.

pub mod bpe;

use std::path::Path;

use burn::nn::{Embedding, Linear};
use burn::prelude::*;
use serde::Deserialize;

use crate::ModelError;
use crate::block::{Activation, Stack, causal_blocked};
use crate::hf_weights::{HfWeights, PreNormNames, PreNormShape, file_error, parse, read_weights};
use bpe::ClipTokenizer;

/// Where `transformers` keeps a CLIP text layer's tensors.
const CLIP_LAYER: PreNormNames = PreNormNames {
    query: "self_attn.q_proj",
    key: "self_attn.k_proj",
    value: "self_attn.v_proj",
    out: "self_attn.out_proj",
    ln_attn: "layer_norm1",
    ln_mlp: "layer_norm2",
    fc: "mlp.fc1",
    proj: "mlp.fc2",
};

/// The fields of a CLIP text `config.json` the encoder reads; one that is absent has
/// `CLIPTextConfig`'s default, as transformers reads it.
#[derive(Debug, Clone, Deserialize)]
#[serde(default)]
pub struct ClipTextConfig {
    pub vocab_size: usize,
    pub hidden_size: usize,
    pub intermediate_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub max_position_embeddings: usize,
    pub hidden_act: String,
    pub layer_norm_eps: f64,
    pub eos_token_id: u32,
    pub projection_dim: Option<usize>,
}

impl Default for ClipTextConfig {
    fn default() -> Self {
        Self {
            vocab_size: 49408,
            hidden_size: 512,
            intermediate_size: 2048,
            num_hidden_layers: 12,
            num_attention_heads: 8,
            max_position_embeddings: 77,
            hidden_act: "quick_gelu".into(),
            layer_norm_eps: 1e-5,
            eos_token_id: 49407,
            projection_dim: Some(512),
        }
    }
}

/// `CLIPModel`'s config nests the text tower's under `text_config`.
#[derive(Deserialize)]
struct Nested {
    text_config: ClipTextConfig,
    /// `CLIPConfig`'s, the width of `text_projection` there.
    #[serde(default = "clip_projection_dim")]
    projection_dim: usize,
}

fn clip_projection_dim() -> usize {
    512
}

/// One sentence through the tower.
pub struct TextFeatures {
    pub ids: Vec<u32>,
    /// The last hidden state [tokens, hidden].
    pub hidden: Tensor<2>,
    /// The end-of-text state, projected where the folder has `text_projection`.
    pub embedding: Tensor<1>,
}

pub struct ClipText {
    pub config: ClipTextConfig,
    pub tokenizer: ClipTokenizer,
    tokens: Embedding,
    positions: Embedding,
    layers: Stack,
    projection: Option<Linear>,
    device: Device,
}

fn read_config(path: &Path) -> Result<ClipTextConfig, ModelError> {
    let text = std::fs::read_to_string(path).map_err(|e| file_error(path, e))?;
    if let Ok(n) = serde_json::from_str::<Nested>(&text) {
        let mut cfg = n.text_config;
        cfg.projection_dim = Some(n.projection_dim);
        return Ok(cfg);
    }
    serde_json::from_str(&text).map_err(|e| file_error(path, e))
}

impl ClipText {
    pub fn load(dir: &Path, device: &Device) -> Result<Self, ModelError> {
        let cfg_path = dir.join("config.json");
        let config = read_config(&cfg_path)?;
        let activation = match config.hidden_act.as_str() {
            "quick_gelu" => Activation::QuickGelu,
            "gelu" => Activation::Gelu,
            other => {
                return Err(file_error(
                    &cfg_path,
                    format!("hidden_act `{other}`: expected quick_gelu or gelu"),
                ));
            }
        };
        if config.num_attention_heads == 0
            || !config
                .hidden_size
                .is_multiple_of(config.num_attention_heads)
        {
            return Err(file_error(
                &cfg_path,
                "expected hidden_size divisible by num_attention_heads",
            ));
        }
        let tokenizer = ClipTokenizer::load(dir)?;
        let (bytes, name) = read_weights(dir)?;
        let file = parse(&bytes, &name)?;
        let w = HfWeights {
            file: &file,
            path: &name,
            device,
        };
        let (d, eps) = (config.hidden_size, config.layer_norm_eps);
        let shape = PreNormShape {
            width: d,
            heads: config.num_attention_heads,
            mlp: config.intermediate_size,
            eps,
            qkv_bias: true,
            activation,
        };
        let blocks = (0..config.num_hidden_layers)
            .map(|i| {
                let prefix = format!("text_model.encoder.layers.{i}");
                w.pre_norm_block(&prefix, &CLIP_LAYER, &shape)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let final_ln = w.layer_norm("text_model.final_layer_norm", d, eps)?;
        let projection = match config.projection_dim {
            Some(p) if file.names().contains(&"text_projection.weight") => {
                Some(w.linear_maybe_bias("text_projection", d, p, false)?)
            }
            _ => None,
        };
        Ok(Self {
            tokens: w.embedding(
                "text_model.embeddings.token_embedding.weight",
                config.vocab_size,
                d,
            )?,
            positions: w.embedding(
                "text_model.embeddings.position_embedding.weight",
                config.max_position_embeddings,
                d,
            )?,
            layers: Stack::from_parts(blocks, final_ln).no_grad(),
            projection: projection.map(|p| p.no_grad()),
            tokenizer,
            config,
            device: device.clone(),
        })
    }

    /// The width of [`TextFeatures::embedding`]: the projection's, else the hidden size.
    pub fn feature_dim(&self) -> usize {
        match &self.projection {
            Some(p) => p.weight.dims()[1],
            None => self.config.hidden_size,
        }
    }

    /// One sentence: its tokens, the last hidden state and the pooled (projected) feature.
    pub fn encode(&self, text: &str) -> Result<TextFeatures, ModelError> {
        let ids = self.tokenizer.encode(text)?;
        let n = ids.len();
        if n > self.config.max_position_embeddings {
            return Err(ModelError::Input(format!(
                "`{text}` is {n} tokens; the text encoder takes at most {}",
                self.config.max_position_embeddings
            )));
        }
        let input: Vec<i64> = ids.iter().map(|&i| i as i64).collect();
        let input = Tensor::<2, Int>::from_data(TensorData::new(input, [1, n]), &self.device);
        let positions = Tensor::<1, Int>::arange(0..n as i64, &self.device).reshape([1, n]);
        let x = self.tokens.forward(input) + self.positions.forward(positions);
        let d = x.dims()[2];
        let hidden = self
            .layers
            .forward(x, Some(causal_blocked(n, &self.device)))
            .reshape([n, d]);
        let at = pooled_position(&ids, self.config.eos_token_id);
        let pooled = hidden.clone().slice([at..at + 1, 0..d]);
        let embedding = match &self.projection {
            Some(p) => p.forward(pooled),
            None => pooled,
        };
        let width = embedding.dims()[1];
        Ok(TextFeatures {
            ids,
            hidden,
            embedding: embedding.reshape([width]),
        })
    }
}

/// Where `transformers` pools: the first end-of-text token, or, for configs from before its fix
/// (`eos_token_id` 2, as `openai/clip-vit-base-patch32` still has), the first largest id (which
/// is end-of-text in OpenAI's vocabulary).
fn pooled_position(ids: &[u32], eos_token_id: u32) -> usize {
    if eos_token_id == 2 {
        let first_max =
            |best: usize, (i, id): (usize, &u32)| if *id > ids[best] { i } else { best };
        ids.iter().enumerate().fold(0, first_max)
    } else {
        ids.iter()
            .position(|&i| i == eos_token_id)
            .unwrap_or(ids.len() - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pooling_follows_transformers_old_and_new_rule() {
        let ids = [49406, 320, 49407, 49407];
        assert_eq!(pooled_position(&ids, 2), 2);
        assert_eq!(pooled_position(&ids, 49407), 2);
        assert_eq!(pooled_position(&[5, 7, 9, 7], 7), 1);
        assert_eq!(pooled_position(&[5, 7, 9, 7], 2), 2);
    }

    #[test]
    fn a_clip_model_config_gives_its_text_tower_and_the_outer_projection_width() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("config.json");
        std::fs::write(
            &path,
            r#"{"model_type": "clip", "projection_dim": 640,
                "text_config": {"hidden_size": 64, "eos_token_id": 2}}"#,
        )
        .unwrap();
        let cfg = read_config(&path).unwrap();
        assert_eq!((cfg.hidden_size, cfg.eos_token_id), (64, 2));
        assert_eq!((cfg.num_hidden_layers, cfg.vocab_size), (12, 49408));
        assert_eq!(cfg.projection_dim, Some(640));
    }
}

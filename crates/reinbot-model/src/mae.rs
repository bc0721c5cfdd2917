//! A pretrained MAE ViT (`facebook/vit-mae-base` and any size of it) read from the folder
//! `transformers` writes (`config.json`, `model.safetensors`, `preprocessor_config.json`): the
//! encoder only, every patch kept (no masking at inference), CLS first, as `ViTMAEModel`'s
//! `last_hidden_state` with `mask_ratio = 0` and patches in order.

use std::path::Path;

use burn::module::Param;
use burn::prelude::*;
use reinbot_core::Image;
use serde::Deserialize;

use crate::ModelError;
use crate::block::{Activation, Stack};
use crate::hf_weights::{HfWeights, PreNormNames, PreNormShape, file_error, parse, read_weights};
use crate::vision::Vit;

/// The fields of a ViT-MAE `config.json` the encoder reads; one that is absent has
/// `ViTMAEConfig`'s default, as transformers reads it.
#[derive(Debug, Clone, Deserialize)]
#[serde(default)]
pub struct MaeConfig {
    pub hidden_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub intermediate_size: usize,
    pub hidden_act: String,
    pub layer_norm_eps: f64,
    pub image_size: usize,
    pub patch_size: usize,
    pub num_channels: usize,
    pub qkv_bias: bool,
}

impl Default for MaeConfig {
    fn default() -> Self {
        Self {
            hidden_size: 768,
            num_hidden_layers: 12,
            num_attention_heads: 12,
            intermediate_size: 3072,
            hidden_act: "gelu".into(),
            layer_norm_eps: 1e-12,
            image_size: 224,
            patch_size: 16,
            num_channels: 3,
            qkv_bias: true,
        }
    }
}

fn yes() -> bool {
    true
}

/// How frames become pixel values (`preprocessor_config.json`, as `ViTImageProcessor` applies
/// it: rescale, then `(x - mean) / std` per channel).
#[derive(Debug, Clone, Deserialize)]
pub struct Preprocess {
    #[serde(default = "yes")]
    pub do_resize: bool,
    pub size: Option<ImageSize>,
    #[serde(default = "yes")]
    pub do_rescale: bool,
    #[serde(default = "one_over_255")]
    pub rescale_factor: f32,
    #[serde(default = "yes")]
    pub do_normalize: bool,
    pub image_mean: [f32; 3],
    pub image_std: [f32; 3],
}

/// `size` as processors write it: `{height, width}`, or one number for a square (the
/// feature-extractor configs of `facebook/vit-mae-base`'s time).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(untagged)]
pub enum ImageSize {
    HeightWidth { height: usize, width: usize },
    Square(usize),
}

impl ImageSize {
    pub fn height_width(self) -> (usize, usize) {
        match self {
            ImageSize::HeightWidth { height, width } => (height, width),
            ImageSize::Square(side) => (side, side),
        }
    }
}

fn one_over_255() -> f32 {
    1.0 / 255.0
}

/// The frozen encoder and the preprocessing its weights were trained with.
pub struct MaeEncoder {
    pub config: MaeConfig,
    pub preprocess: Preprocess,
    vit: Vit,
    device: Device,
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ModelError> {
    let text = std::fs::read_to_string(path).map_err(|e| file_error(path, e))?;
    serde_json::from_str(&text).map_err(|e| file_error(path, e))
}

impl MaeEncoder {
    /// Reads `dir` as `save_pretrained` writes `ViTMAEModel` or `ViTMAEForPreTraining` (whose
    /// names carry a `vit.` prefix; the decoder's tensors are not read).
    pub fn load(dir: &Path, device: &Device) -> Result<Self, ModelError> {
        let config = MaeConfig::read(dir)?;
        let preprocess: Preprocess = read_json(&dir.join("preprocessor_config.json"))?;
        let cfg_path = dir.join("config.json");
        if config.hidden_act != "gelu" {
            return Err(file_error(
                &cfg_path,
                format!("hidden_act `{}`: expected gelu", config.hidden_act),
            ));
        }
        if config.num_channels != 3
            || config.num_attention_heads == 0
            || !config
                .hidden_size
                .is_multiple_of(config.num_attention_heads)
        {
            return Err(file_error(
                &cfg_path,
                "expected num_channels 3 and hidden_size divisible by num_attention_heads",
            ));
        }
        let (bytes, name) = read_weights(dir)?;
        let file = parse(&bytes, &name)?;
        let w = HfWeights {
            file: &file,
            path: &name,
            device,
        };
        let prefix = if file.names().iter().any(|n| n.starts_with("vit.")) {
            "vit."
        } else {
            ""
        };
        let vit = load_vit(&w, prefix, &config)?;
        let encoder = Self {
            config,
            preprocess,
            vit,
            device: device.clone(),
        };
        let side = encoder.config.image_size;
        if encoder.input_size() != (side, side) {
            let (h, w) = encoder.input_size();
            return Err(file_error(
                &dir.join("preprocessor_config.json"),
                format!(
                    "size {w}x{h} differs from config.json's image_size {side}: the position \
                     table is not interpolated, so give the processor the model's size"
                ),
            ));
        }
        Ok(encoder)
    }

    /// The frame size the encoder takes, (height, width).
    pub fn input_size(&self) -> (usize, usize) {
        match (self.preprocess.do_resize, self.preprocess.size) {
            (true, Some(s)) => s.height_width(),
            _ => (self.config.image_size, self.config.image_size),
        }
    }

    /// Frames → [n, 3, h, w] in [0, 1], the input of [`MaeEncoder::into_unit_vit`]. Frames
    /// must already have the encoder's size: a frame of another size is an error that says so
    /// (training resizes each camera to it).
    pub fn unit_frames(&self, frames: &[Image]) -> Result<Tensor<4>, ModelError> {
        let (h, w) = self.input_size();
        let mut values = Vec::with_capacity(frames.len() * 3 * h * w);
        for (i, f) in frames.iter().enumerate() {
            if (f.height as usize, f.width as usize) != (h, w) {
                return Err(ModelError::Input(format!(
                    "frame {i} is {}x{}, the encoder takes {w}x{h}: resize the camera to it",
                    f.width, f.height
                )));
            }
            for c in 0..3 {
                values.extend(f.data.chunks_exact(3).map(|px| px[c] as f32 / 255.0));
            }
        }
        Ok(Tensor::from_data(
            TensorData::new(values, [frames.len(), 3, h, w]),
            &self.device,
        ))
    }

    /// The encoder as a [`Vit`] on frames in [0, 1] (reinbot's image input) for `cameras`
    /// cameras, CLS first as `ViTMAEModel`'s last hidden state: the processor's rescale and
    /// mean/std folded into the patch embedding, the position table shared.
    pub fn into_unit_vit(self, cameras: usize) -> Vit {
        let p = &self.preprocess;
        let rescale = if p.do_rescale { p.rescale_factor } else { 1.0 };
        let (mut scale, mut shift) = ([255.0 * rescale; 3], [0.0; 3]);
        if p.do_normalize {
            for c in 0..3 {
                scale[c] /= p.image_std[c];
                shift[c] = -p.image_mean[c] / p.image_std[c];
            }
        }
        self.vit
            .with_input_affine(scale, shift)
            .shared_by(cameras)
            .no_grad()
    }
}

impl MaeConfig {
    /// `dir/config.json`.
    pub fn read(dir: &Path) -> Result<Self, ModelError> {
        read_json(&dir.join("config.json"))
    }
}

/// Where `transformers` keeps a ViT layer's tensors.
const VIT_LAYER: PreNormNames = PreNormNames {
    query: "attention.attention.query",
    key: "attention.attention.key",
    value: "attention.attention.value",
    out: "attention.output.dense",
    ln_attn: "layernorm_before",
    ln_mlp: "layernorm_after",
    fc: "intermediate.dense",
    proj: "output.dense",
};

/// The encoder's weights into reinbot's [`Vit`]: the patch convolution as a linear map on
/// patches flattened (row, column, channel), the fixed sin-cos table as the one position table.
fn load_vit(w: &HfWeights<'_>, prefix: &str, cfg: &MaeConfig) -> Result<Vit, ModelError> {
    let (d, p, eps) = (cfg.hidden_size, cfg.patch_size, cfg.layer_norm_eps);
    let patches = (cfg.image_size / p) * (cfg.image_size / p);
    let e = format!("{prefix}embeddings");
    let conv = w.get(
        &format!("{e}.patch_embeddings.projection.weight"),
        [d, 3, p, p],
    )?;
    let mut patch_embed = burn::nn::LinearConfig::new(p * p * 3, d).init(w.device);
    patch_embed.weight = Param::from_tensor(conv.permute([2, 3, 1, 0]).reshape([p * p * 3, d]));
    patch_embed.bias = Some(Param::from_tensor(
        w.get(&format!("{e}.patch_embeddings.projection.bias"), [d])?,
    ));
    let cls = w.get(&format!("{e}.cls_token"), [1, 1, d])?;
    let positions = w.get(&format!("{e}.position_embeddings"), [1, 1 + patches, d])?;
    let shape = PreNormShape {
        width: d,
        heads: cfg.num_attention_heads,
        mlp: cfg.intermediate_size,
        eps,
        qkv_bias: cfg.qkv_bias,
        activation: Activation::Gelu,
    };
    let blocks = (0..cfg.num_hidden_layers)
        .map(|i| w.pre_norm_block(&format!("{prefix}encoder.layer.{i}"), &VIT_LAYER, &shape))
        .collect::<Result<Vec<_>, _>>()?;
    let ln_out = w.layer_norm(&format!("{prefix}layernorm"), d, eps)?;
    // MAE adds the position table to the patches and to the CLS token alike, as reinbot's ViT.
    Ok(Vit::from_parts(
        patch_embed,
        cls,
        positions,
        Stack::from_parts(blocks, ln_out),
        p,
    )
    .no_grad())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_ways_of_writing_the_input_size_are_read() {
        let old: Preprocess = serde_json::from_str(
            r#"{"do_normalize": true, "do_resize": true, "image_mean": [0.485, 0.456, 0.406],
                "image_std": [0.229, 0.224, 0.225], "resample": 3, "size": 224}"#,
        )
        .unwrap();
        assert_eq!(old.size.unwrap().height_width(), (224, 224));
        assert!(old.do_rescale && (old.rescale_factor - 1.0 / 255.0).abs() < 1e-9);
        let new: Preprocess = serde_json::from_str(
            r#"{"image_mean": [0.5, 0.5, 0.5], "image_std": [0.5, 0.5, 0.5],
                "size": {"height": 48, "width": 64}}"#,
        )
        .unwrap();
        assert_eq!(new.size.unwrap().height_width(), (48, 64));
    }
}

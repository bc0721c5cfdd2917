//! Tensors read by name from a Hugging Face `model.safetensors`, shapes checked, errors naming
//! the file and the tensor.

use burn::module::Param;
use burn::nn::{Embedding, EmbeddingConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use safetensors::SafeTensors;

use std::path::Path;

use crate::ModelError;
use crate::attention::AttentionConfig;
use crate::block::{Activation, Block};

pub(crate) fn file_error(path: &Path, message: impl std::fmt::Display) -> ModelError {
    ModelError::File {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

/// The bytes of `dir/model.safetensors` and the file's name for errors.
pub(crate) fn read_weights(dir: &Path) -> Result<(Vec<u8>, String), ModelError> {
    let path = dir.join("model.safetensors");
    let bytes = std::fs::read(&path).map_err(|e| file_error(&path, e))?;
    Ok((bytes, path.display().to_string()))
}

pub(crate) fn parse<'a>(bytes: &'a [u8], name: &str) -> Result<SafeTensors<'a>, ModelError> {
    SafeTensors::deserialize(bytes).map_err(|e| ModelError::File {
        path: name.into(),
        message: format!("not a safetensors file: {e}"),
    })
}

/// Reads named f32 tensors from a safetensors file, checking shapes.
pub(crate) struct HfWeights<'a> {
    pub file: &'a SafeTensors<'a>,
    pub path: &'a str,
    pub device: &'a Device,
}

impl HfWeights<'_> {
    pub fn get<const D: usize>(
        &self,
        name: &str,
        shape: [usize; D],
    ) -> Result<Tensor<D>, ModelError> {
        let err = |message: String| ModelError::File {
            path: self.path.into(),
            message,
        };
        let view = self
            .file
            .tensor(name)
            .map_err(|_| err(format!("tensor `{name}` is missing")))?;
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(err(format!(
                "tensor `{name}` is {:?}, expected F32",
                view.dtype()
            )));
        }
        if view.shape() != shape {
            return Err(err(format!(
                "tensor `{name}` has shape {:?}, expected {shape:?}",
                view.shape()
            )));
        }
        let values: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        Ok(Tensor::from_data(
            TensorData::new(values, shape),
            self.device,
        ))
    }

    /// A PyTorch Linear ([out, in] weight) as Burn's ([in, out]).
    pub fn linear(&self, prefix: &str, d_in: usize, d_out: usize) -> Result<Linear, ModelError> {
        let mut lin = LinearConfig::new(d_in, d_out).init(self.device);
        lin.weight = Param::from_tensor(
            self.get(&format!("{prefix}.weight"), [d_out, d_in])?
                .transpose(),
        );
        lin.bias = Some(Param::from_tensor(
            self.get(&format!("{prefix}.bias"), [d_out])?,
        ));
        Ok(lin)
    }

    pub fn layer_norm(&self, prefix: &str, d: usize, eps: f64) -> Result<LayerNorm, ModelError> {
        let mut ln = LayerNormConfig::new(d).with_epsilon(eps).init(self.device);
        ln.gamma = Param::from_tensor(self.get(&format!("{prefix}.weight"), [d])?);
        ln.beta = Some(Param::from_tensor(
            self.get(&format!("{prefix}.bias"), [d])?,
        ));
        Ok(ln)
    }

    pub fn embedding(&self, name: &str, n: usize, d: usize) -> Result<Embedding, ModelError> {
        let mut e = EmbeddingConfig::new(n, d).init(self.device);
        e.weight = Param::from_tensor(self.get(name, [n, d])?);
        Ok(e)
    }
}

/// Where one pre-norm transformer layer's tensors sit under the layer's prefix.
pub(crate) struct PreNormNames {
    pub query: &'static str,
    pub key: &'static str,
    pub value: &'static str,
    pub out: &'static str,
    pub ln_attn: &'static str,
    pub ln_mlp: &'static str,
    pub fc: &'static str,
    pub proj: &'static str,
}

/// The sizes of one pre-norm layer.
pub(crate) struct PreNormShape {
    pub width: usize,
    pub heads: usize,
    pub mlp: usize,
    pub eps: f64,
    /// Whether query, key and value have biases (the output projection always has).
    pub qkv_bias: bool,
    pub activation: Activation,
}

impl HfWeights<'_> {
    /// A PyTorch Linear, with or without its bias.
    pub fn linear_maybe_bias(
        &self,
        prefix: &str,
        d_in: usize,
        d_out: usize,
        bias: bool,
    ) -> Result<Linear, ModelError> {
        if bias {
            return self.linear(prefix, d_in, d_out);
        }
        let mut lin = LinearConfig::new(d_in, d_out)
            .with_bias(false)
            .init(self.device);
        lin.weight = Param::from_tensor(
            self.get(&format!("{prefix}.weight"), [d_out, d_in])?
                .transpose(),
        );
        Ok(lin)
    }

    /// The layer under `prefix` as reinbot's [`Block`].
    pub fn pre_norm_block(
        &self,
        prefix: &str,
        names: &PreNormNames,
        shape: &PreNormShape,
    ) -> Result<Block, ModelError> {
        let (d, eps, bias) = (shape.width, shape.eps, shape.qkv_bias);
        let name = |part: &str| format!("{prefix}.{part}");
        let mut attn = AttentionConfig::new(d, shape.heads).init(self.device);
        attn.query = self.linear_maybe_bias(&name(names.query), d, d, bias)?;
        attn.key = self.linear_maybe_bias(&name(names.key), d, d, bias)?;
        attn.value = self.linear_maybe_bias(&name(names.value), d, d, bias)?;
        attn.out = self.linear(&name(names.out), d, d)?;
        Ok(Block::from_parts(
            self.layer_norm(&name(names.ln_attn), d, eps)?,
            attn,
            self.layer_norm(&name(names.ln_mlp), d, eps)?,
            self.linear(&name(names.fc), d, shape.mlp)?,
            self.linear(&name(names.proj), shape.mlp, d)?,
            shape.activation,
        ))
    }
}

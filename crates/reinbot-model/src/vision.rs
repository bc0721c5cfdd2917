//! The image side: a ViT over each camera (CLS + patch tokens), then GR-1's perceiver resampler
//! that squeezes the patch tokens into a few latents, projected to the backbone width.
//!
//! The ViT is the part a user may freeze (pretrained MAE); [`VisionEncoder::features`] is then
//! a pure function of the frame and can be cached, and [`VisionEncoder::tokens`] does the
//! trainable rest.

use burn::module::Param;
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use burn::tensor::activation::gelu;

use crate::attention::{Attention, AttentionConfig};
use crate::block::{Activation, BlockConfig, Stack};
use crate::config::{CameraConfig, ResamplerConfig, VisionConfig};
use crate::random::normal_param;

/// `[n, 3, h, w]` → `[n, (h/p)·(w/p), p·p·3]`, patches row-major, pixels (row, col, channel)
/// as MAE's `patchify`.
pub fn patchify(images: Tensor<4>, patch: usize) -> Tensor<3> {
    let [n, c, h, w] = images.dims();
    let (gh, gw) = (h / patch, w / patch);
    images
        .reshape([n, c, gh, patch, gw, patch])
        .permute([0, 2, 4, 3, 5, 1])
        .reshape([n, gh * gw, patch * patch * c])
}

/// A ViT shared by the cameras; each camera has its own position table (their sizes differ).
#[derive(Module, Debug)]
pub struct Vit {
    patch_embed: Linear,
    cls: Param<Tensor<3>>,
    /// One `[1, 1 + patches, width]` table per camera.
    positions: Vec<Param<Tensor<3>>>,
    blocks: Stack,
    patch: usize,
}

impl Vit {
    pub fn new(cfg: &VisionConfig, cameras: &[CameraConfig], device: &Device) -> Self {
        let p = cfg.patch;
        Self {
            patch_embed: LinearConfig::new(p * p * 3, cfg.width).init(device),
            cls: normal_param([1, 1, cfg.width], 0.02, device),
            positions: cameras
                .iter()
                .map(|c| {
                    let n = (c.size[0] / p) * (c.size[1] / p);
                    normal_param([1, 1 + n, cfg.width], 0.02, device)
                })
                .collect(),
            blocks: Stack::new(
                cfg.layers,
                &BlockConfig::new(cfg.width, cfg.heads)
                    .with_mlp_ratio(cfg.mlp_ratio)
                    .with_activation(Activation::Gelu),
                device,
            ),
            patch: p,
        }
    }

    /// A ViT from its parts: the patch embedding on patches flattened as `patchify` does, the
    /// CLS token [1, 1, width] and one position table [1, 1 + patches, width].
    pub fn from_parts(
        patch_embed: Linear,
        cls: Tensor<3>,
        positions: Tensor<3>,
        blocks: Stack,
        patch: usize,
    ) -> Self {
        Self {
            patch_embed,
            cls: Param::from_tensor(cls),
            positions: vec![Param::from_tensor(positions)],
            blocks,
            patch,
        }
    }

    /// The same ViT on images `x` where it expected `scale·x + shift` per channel: the affine
    /// map folded into the patch embedding (exact, so preprocessing costs nothing per frame).
    pub fn with_input_affine(mut self, scale: [f32; 3], shift: [f32; 3]) -> Self {
        let w = self.patch_embed.weight.val();
        let [k, d] = w.dims();
        let device = w.device();
        let per_input = |v: [f32; 3]| {
            let values: Vec<f32> = (0..k).map(|i| v[i % 3]).collect();
            Tensor::<1>::from_data(TensorData::new(values, [k]), &device)
        };
        let bias = match &self.patch_embed.bias {
            Some(b) => b.val(),
            None => Tensor::zeros([d], &device),
        };
        let bias = bias
            + per_input(shift)
                .reshape([1, k])
                .matmul(w.clone())
                .reshape([d]);
        let weight = w * per_input(scale).reshape([k, 1]);
        self.patch_embed.weight = Param::from_tensor(weight);
        self.patch_embed.bias = Some(Param::from_tensor(bias));
        self
    }

    /// The ViT with its first camera's position table given to each of `cameras` cameras.
    pub fn shared_by(mut self, cameras: usize) -> Self {
        let table = self.positions[0].val();
        self.positions = (0..cameras)
            .map(|_| Param::from_tensor(table.clone()))
            .collect();
        self
    }

    /// `images`: [n, 3, h, w] from `camera` → [n, 1 + patches, width], CLS first.
    pub fn forward(&self, images: Tensor<4>, camera: usize) -> Tensor<3> {
        let n = images.dims()[0];
        let x = self.patch_embed.forward(patchify(images, self.patch));
        let width = x.dims()[2];
        let cls = self.cls.val().expand([n, 1, width]);
        let x = Tensor::cat(vec![cls, x], 1) + self.positions[camera].val();
        self.blocks.forward(x, None)
    }
}

/// One perceiver layer: latents attend to [media; latents], then a GELU MLP.
#[derive(Module, Debug)]
struct PerceiverLayer {
    ln_media: LayerNorm,
    ln_latents: LayerNorm,
    attn: Attention,
    ln_mlp: LayerNorm,
    fc: Linear,
    proj: Linear,
}

impl PerceiverLayer {
    fn new(width: usize, cfg: &ResamplerConfig, device: &Device) -> Self {
        Self {
            ln_media: LayerNormConfig::new(width).init(device),
            ln_latents: LayerNormConfig::new(width).init(device),
            attn: AttentionConfig::new(width, cfg.heads)
                .with_head_dim(Some(cfg.head_dim))
                .with_bias(false)
                .init(device),
            ln_mlp: LayerNormConfig::new(width).init(device),
            fc: LinearConfig::new(width, 4 * width)
                .with_bias(false)
                .init(device),
            proj: LinearConfig::new(4 * width, width)
                .with_bias(false)
                .init(device),
        }
    }

    fn forward(&self, media: Tensor<3>, latents: Tensor<3>) -> Tensor<3> {
        let m = self.ln_media.forward(media);
        let l = self.ln_latents.forward(latents.clone());
        let context = Tensor::cat(vec![m, l.clone()], 1);
        let latents = latents + self.attn.forward(l, context, None);
        let h = self.ln_mlp.forward(latents.clone());
        latents + self.proj.forward(gelu(self.fc.forward(h)))
    }
}

/// GR-1's perceiver resampler, shared by the cameras.
#[derive(Module, Debug)]
pub struct Resampler {
    latents: Param<Tensor<2>>,
    layers: Vec<PerceiverLayer>,
    ln_out: LayerNorm,
}

impl Resampler {
    pub fn new(width: usize, cfg: &ResamplerConfig, device: &Device) -> Self {
        Self {
            latents: normal_param([cfg.latents, width], 1.0, device),
            layers: (0..cfg.depth)
                .map(|_| PerceiverLayer::new(width, cfg, device))
                .collect(),
            ln_out: LayerNormConfig::new(width).init(device),
        }
    }

    /// `patches`: [n, patches, width] → [n, latents, width].
    pub fn forward(&self, patches: Tensor<3>) -> Tensor<3> {
        let [n, _, width] = patches.dims();
        let l = self.latents.dims()[0];
        let mut x = self
            .latents
            .val()
            .reshape([1, l, width])
            .expand([n, l, width]);
        for layer in &self.layers {
            x = layer.forward(patches.clone(), x);
        }
        self.ln_out.forward(x)
    }
}

/// ViT → resampler → backbone width, for every camera.
#[derive(Module, Debug)]
pub struct VisionEncoder {
    pub vit: Vit,
    resampler: Resampler,
    embed_patch: Linear,
    embed_cls: Linear,
}

impl VisionEncoder {
    pub fn new(
        cfg: &VisionConfig,
        resampler: &ResamplerConfig,
        cameras: &[CameraConfig],
        hidden: usize,
        device: &Device,
    ) -> Self {
        let vit = Vit::new(cfg, cameras, device);
        Self {
            vit: if cfg.frozen { vit.no_grad() } else { vit },
            resampler: Resampler::new(cfg.width, resampler, device),
            embed_patch: LinearConfig::new(cfg.width, hidden).init(device),
            embed_cls: LinearConfig::new(cfg.width, hidden).init(device),
        }
    }

    /// The ViT's output for `camera`: [n, 1 + patches, vit width]. Cacheable when frozen.
    pub fn features(&self, images: Tensor<4>, camera: usize) -> Tensor<3> {
        self.vit.forward(images, camera)
    }

    /// ViT features → the camera's backbone tokens [n, latents + 1, hidden]: resampled patches
    /// then CLS, as GR-1 lays them out.
    pub fn tokens(&self, features: Tensor<3>) -> Tensor<3> {
        let [n, len, width] = features.dims();
        let cls = features.clone().slice([0..n, 0..1, 0..width]);
        let patches = features.slice([0..n, 1..len, 0..width]);
        let latents = self.embed_patch.forward(self.resampler.forward(patches));
        Tensor::cat(vec![latents, self.embed_cls.forward(cls)], 1)
    }

    /// Frames of `camera` [n, 3, h, w] → tokens [n, latents + 1, hidden].
    pub fn encode(&self, images: Tensor<4>, camera: usize) -> Tensor<3> {
        self.tokens(self.features(images, camera))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::CameraConfig;

    #[test]
    fn an_input_affine_folded_into_the_patch_embedding_changes_no_output() {
        let device = Device::flex();
        device.seed(4);
        let cfg = VisionConfig {
            patch: 4,
            width: 16,
            layers: 1,
            heads: 2,
            mlp_ratio: 2,
            frozen: true,
            weights: None,
        };
        let cam = CameraConfig {
            key: "cam".into(),
            size: [8, 12],
        };
        let vit = Vit::new(&cfg, &[cam], &device);
        let (scale, shift) = ([4.4f32, 4.5, 4.6], [-2.1f32, -2.0, -1.8]);
        let x = Tensor::<4>::random([2, 3, 8, 12], burn::tensor::Distribution::Default, &device);
        let affine = |c: usize| x.clone().narrow(1, c, 1) * scale[c] + shift[c];
        let normalised = Tensor::cat((0..3).map(affine).collect(), 1);
        let expected = vit.forward(normalised, 0);
        let got = vit
            .with_input_affine(scale, shift)
            .shared_by(2)
            .forward(x, 1);
        let diff: f32 = (got - expected).abs().max().into_scalar::<f32>();
        assert!(diff < 1e-4, "{diff}");
    }
}

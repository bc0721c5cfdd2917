//! GR-1's MAE-style future-image decoder P_ν: the \[IMAGE\] outputs of a camera, followed by one
//! mask token per patch carrying fixed 2-D sin-cos positions, through a few blocks; the mask
//! tokens' outputs become the patch pixels of the frame Δ steps ahead.

use burn::module::Param;
use burn::nn::{Linear, LinearConfig};
use burn::prelude::*;

use crate::block::{Activation, BlockConfig, Stack};
use crate::config::{CameraConfig, ImageDecoderConfig};
use crate::random::normal_param;

/// MAE's fixed 2-D sin-cos table: `[gh·gw, width]`, half the width for rows, half for columns.
pub fn sincos_2d(gh: usize, gw: usize, width: usize) -> Vec<f32> {
    let quarter = width / 4;
    let mut out = vec![0.0f32; gh * gw * width];
    for r in 0..gh {
        for c in 0..gw {
            let row = &mut out[(r * gw + c) * width..(r * gw + c + 1) * width];
            for (half, pos) in [(0, c as f64), (1, r as f64)] {
                for i in 0..quarter {
                    let omega = 1.0 / 10000f64.powf(i as f64 / quarter as f64);
                    row[half * 2 * quarter + i] = (pos * omega).sin() as f32;
                    row[half * 2 * quarter + quarter + i] = (pos * omega).cos() as f32;
                }
            }
        }
    }
    out
}

#[derive(Module, Debug)]
pub struct ImageDecoder {
    embed: Linear,
    mask_token: Param<Tensor<3>>,
    blocks: Stack,
    to_pixels: Linear,
    #[module(skip)]
    grids: Vec<[usize; 2]>,
    queries: usize,
}

impl ImageDecoder {
    pub fn new(
        cfg: &ImageDecoderConfig,
        cameras: &[CameraConfig],
        hidden: usize,
        device: &Device,
    ) -> Self {
        Self {
            embed: LinearConfig::new(hidden, cfg.width).init(device),
            mask_token: normal_param([1, 1, cfg.width], 0.02, device),
            blocks: Stack::new(
                cfg.layers,
                &BlockConfig::new(cfg.width, cfg.heads).with_activation(Activation::Gelu),
                device,
            ),
            to_pixels: LinearConfig::new(cfg.width, cfg.patch * cfg.patch * 3).init(device),
            grids: cameras
                .iter()
                .map(|c| [c.size[0] / cfg.patch, c.size[1] / cfg.patch])
                .collect(),
            queries: cfg.queries,
        }
    }

    /// `image_tokens`: one camera's \[IMAGE\] outputs [n, queries, hidden] → predicted patches
    /// [n, patches, patch·patch·3] (per-patch normalised pixels).
    pub fn forward(&self, image_tokens: Tensor<3>, camera: usize) -> Tensor<3> {
        let n = image_tokens.dims()[0];
        let device = image_tokens.device();
        let [gh, gw] = self.grids[camera];
        let width = self.mask_token.dims()[2];
        let positions = Tensor::<1>::from_floats(sincos_2d(gh, gw, width).as_slice(), &device)
            .reshape([1, gh * gw, width]);
        let masks = self.mask_token.val().expand([n, gh * gw, width]) + positions;
        let x = Tensor::cat(vec![self.embed.forward(image_tokens), masks], 1);
        let q = self.queries;
        let out = self
            .blocks
            .forward(x, None)
            .slice([0..n, q..q + gh * gw, 0..width]);
        self.to_pixels.forward(out)
    }
}

//! The CVAE action decoder P_ω (ACT / GR-MG). In training an encoder reads the true action
//! chunk and gives a style latent z; the decoder turns [z, condition, k query tokens] into the
//! chunk. At inference z = 0 and the encoder is not run.

use burn::module::Param;
use burn::nn::{Embedding, EmbeddingConfig, Linear, LinearConfig};
use burn::prelude::*;

use crate::block::{Activation, BlockConfig, Stack};
use crate::config::CvaeConfig;
use crate::random::normal_param;

/// The chunk's arm actions [n, k, arm] and gripper states [n, k] (1 open, 0 closed), with
/// `present` [n, k] false past the end of an episode.
#[derive(Debug, Clone)]
pub struct ActionChunk {
    pub arm: Tensor<3>,
    pub gripper_open: Tensor<2, Int>,
    pub present: Tensor<2, Bool>,
    /// ε [n, latent] for z = μ + ε·σ; drawn from the backend's RNG when None. A trainer that
    /// must be reproducible across processes passes its own.
    pub noise: Option<Tensor<2>>,
}

#[derive(Module, Debug)]
struct StyleEncoder {
    embed_arm: Linear,
    embed_gripper: Embedding,
    join: Linear,
    cls: Param<Tensor<3>>,
    /// [1, 1 + k, width]
    positions: Param<Tensor<3>>,
    blocks: Stack,
    to_moments: Linear,
}

impl StyleEncoder {
    /// → (mu, logvar), each [n, latent].
    fn forward(&self, chunk: &ActionChunk) -> (Tensor<2>, Tensor<2>) {
        let [n, k, _] = chunk.arm.dims();
        let width = self.cls.dims()[2];
        let actions = self.join.forward(Tensor::cat(
            vec![
                self.embed_arm.forward(chunk.arm.clone()),
                self.embed_gripper.forward(chunk.gripper_open.clone()),
            ],
            2,
        ));
        let x = Tensor::cat(vec![self.cls.val().expand([n, 1, width]), actions], 1)
            + self.positions.val();
        // Keys past the episode end are not read; CLS is always present.
        let cls_present = Tensor::<2, Bool>::full([n, 1], true, &x.device());
        let absent = Tensor::cat(vec![cls_present, chunk.present.clone()], 1).bool_not();
        let blocked = absent.reshape([n, 1, k + 1]).expand([n, k + 1, k + 1]);
        let out = self.blocks.forward(x, Some(blocked));
        let cls_out = out.slice([0..n, 0..1, 0..width]).reshape([n, width]);
        let moments = self.to_moments.forward(cls_out);
        let latent = moments.dims()[1] / 2;
        (
            moments.clone().slice([0..n, 0..latent]),
            moments.slice([0..n, latent..2 * latent]),
        )
    }
}

#[derive(Module, Debug)]
pub struct ActionDecoder {
    style: StyleEncoder,
    embed_z: Linear,
    embed_condition: Linear,
    /// [1, 2 + k, width]: learned positions of [z, condition, queries…].
    positions: Param<Tensor<3>>,
    queries: Param<Tensor<3>>,
    blocks: Stack,
    arm_head: Linear,
    gripper_head: Linear,
    latent: usize,
}

/// The decoded chunk and, in training, the style posterior.
#[derive(Debug, Clone)]
pub struct ActionPrediction {
    /// [n, k, arm]
    pub arm: Tensor<3>,
    /// [n, k] logits of "gripper open"
    pub gripper_logits: Tensor<2>,
    /// [n, latent] each; present when the encoder ran.
    pub posterior: Option<(Tensor<2>, Tensor<2>)>,
}

impl ActionDecoder {
    pub fn new(
        cfg: &CvaeConfig,
        condition_dim: usize,
        arm_dim: usize,
        chunk: usize,
        device: &Device,
    ) -> Self {
        let w = cfg.width;
        let block = BlockConfig::new(w, cfg.heads).with_activation(Activation::Gelu);
        Self {
            style: StyleEncoder {
                embed_arm: LinearConfig::new(arm_dim, w).init(device),
                embed_gripper: EmbeddingConfig::new(2, w).init(device),
                join: LinearConfig::new(2 * w, w).init(device),
                cls: normal_param([1, 1, w], 0.02, device),
                positions: normal_param([1, 1 + chunk, w], 0.02, device),
                blocks: Stack::new(cfg.encoder_layers, &block, device),
                to_moments: LinearConfig::new(w, 2 * cfg.latent).init(device),
            },
            embed_z: LinearConfig::new(cfg.latent, w).init(device),
            embed_condition: LinearConfig::new(condition_dim, w).init(device),
            positions: normal_param([1, 2 + chunk, w], 0.02, device),
            queries: normal_param([1, chunk, w], 0.02, device),
            blocks: Stack::new(cfg.decoder_layers, &block, device),
            arm_head: LinearConfig::new(w, arm_dim).init(device),
            gripper_head: LinearConfig::new(w, 1).init(device),
            latent: cfg.latent,
        }
    }

    /// `condition`: [n, condition_dim] (h_action ⊕ ĝ_hidden). With `chunk` (training) z is
    /// sampled from the encoder's posterior; without it z = 0.
    pub fn forward(&self, condition: Tensor<2>, chunk: Option<&ActionChunk>) -> ActionPrediction {
        let n = condition.dims()[0];
        let device = condition.device();
        let (z, posterior) = match chunk {
            Some(chunk) => {
                let (mu, logvar) = self.style.forward(chunk);
                let eps = chunk.noise.clone().unwrap_or_else(|| {
                    Tensor::<2>::random(
                        [n, self.latent],
                        burn::tensor::Distribution::Normal(0.0, 1.0),
                        &device,
                    )
                });
                let z = mu.clone() + eps * (logvar.clone() * 0.5).exp();
                (z, Some((mu, logvar)))
            }
            None => (Tensor::<2>::zeros([n, self.latent], &device), None),
        };
        let [_, k, w] = self.queries.dims();
        let x = Tensor::cat(
            vec![
                self.embed_z.forward(z).reshape([n, 1, w]),
                self.embed_condition.forward(condition).reshape([n, 1, w]),
                self.queries.val().expand([n, k, w]),
            ],
            1,
        ) + self.positions.val();
        let out = self.blocks.forward(x, None).slice([0..n, 2..2 + k, 0..w]);
        let gripper_logits = self.gripper_head.forward(out.clone()).reshape([n, k]);
        ActionPrediction {
            arm: self.arm_head.forward(out),
            gripper_logits,
            posterior,
        }
    }
}

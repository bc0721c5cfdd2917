//! The processor (LeRobot's term): raw dataset or robot values ↔ the network's normalised
//! inputs and outputs. It is saved in every checkpoint (`processor.json`) so evaluation and
//! the policy server turn observations into inputs exactly as training did.

use serde::{Deserialize, Serialize};

use crate::image::Image;
use crate::vocab::{PerComponent, RewardMode, Variant};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Processor {
    pub state_arm: Vec<usize>,
    pub state_gripper: usize,
    pub action_arm: Vec<usize>,
    pub action_gripper: usize,
    pub action_dim: usize,
    pub state_mean: Vec<f32>,
    pub state_std: Vec<f32>,
    pub action_mean: Vec<f32>,
    pub action_std: Vec<f32>,
    /// Normalisation of the scene-state token's input (`observation.environment_state`);
    /// empty when the network has no scene token (and in checkpoints made before it existed).
    #[serde(default)]
    pub scene_mean: Vec<f32>,
    #[serde(default)]
    pub scene_std: Vec<f32>,
    /// RTG targets are divided by this (1 for raw returns; see `RtgScale`).
    pub rtg_scale: f32,
    pub reward_mode: RewardMode,
    pub components: PerComponent<bool>,
    /// Dataset keys of the cameras, in model order, and their sizes [h, w].
    pub cameras: Vec<(String, [usize; 2])>,
    pub variant: Variant,
}

impl Processor {
    /// A processor that leaves values as they are (zero mean, unit scale), for the built-in
    /// simulator's layout (state: arm = the first `state_arm_dim` values, gripper at index 11;
    /// action: arm first, gripper last). Benchmarks and tests of untrained networks use it.
    pub fn identity(
        state_arm_dim: usize,
        action_arm_dim: usize,
        cameras: Vec<(String, [usize; 2])>,
    ) -> Self {
        let (s, a) = (state_arm_dim, action_arm_dim);
        Self {
            state_arm: (0..s).collect(),
            state_gripper: 11,
            action_arm: (0..a).collect(),
            action_gripper: a,
            action_dim: a + 1,
            state_mean: vec![0.0; s],
            state_std: vec![1.0; s],
            action_mean: vec![0.0; a],
            action_std: vec![1.0; a],
            scene_mean: Vec::new(),
            scene_std: Vec::new(),
            rtg_scale: 1.0,
            reward_mode: RewardMode::DenseFull,
            components: [true; _],
            cameras,
            variant: Variant::Reinbot,
        }
    }

    /// The largest state index the processor reads (a state row must be longer).
    pub fn state_len_needed(&self) -> usize {
        self.state_arm
            .iter()
            .chain([&self.state_gripper])
            .max()
            .map_or(0, |i| i + 1)
    }

    /// A raw state row → (normalised arm part, gripper open 0/1).
    pub fn state(&self, raw: &[f32]) -> (Vec<f32>, i64) {
        let arm = self
            .state_arm
            .iter()
            .enumerate()
            .map(|(k, &i)| (raw[i] - self.state_mean[k]) / self.state_std[k])
            .collect();
        (arm, (raw[self.state_gripper] > 0.0) as i64)
    }

    /// Values a raw scene-state row must have (0 without a scene token).
    pub fn scene_len(&self) -> usize {
        self.scene_mean.len()
    }

    /// A raw scene-state row → the scene token's normalised input (its first
    /// [`Self::scene_len`] values; the caller checks the length).
    pub fn scene(&self, raw: &[f32]) -> Vec<f32> {
        raw.iter()
            .zip(self.scene_mean.iter().zip(&self.scene_std))
            .map(|(x, (m, s))| (x - m) / s)
            .collect()
    }

    /// A raw action row → (normalised arm part, gripper open 0/1).
    pub fn action(&self, raw: &[f32]) -> (Vec<f32>, f32) {
        let arm = self
            .action_arm
            .iter()
            .enumerate()
            .map(|(k, &i)| (raw[i] - self.action_mean[k]) / self.action_std[k])
            .collect();
        (arm, (raw[self.action_gripper] > 0.0) as i64 as f32)
    }

    /// The network's output → a raw action (gripper +1 open / −1 closed).
    pub fn to_action(&self, arm: &[f32], open_probability: f32) -> Vec<f32> {
        let mut out = vec![0.0f32; self.action_dim];
        for (k, &i) in self.action_arm.iter().enumerate() {
            out[i] = arm[k] * self.action_std[k] + self.action_mean[k];
        }
        out[self.action_gripper] = if open_probability > 0.5 { 1.0 } else { -1.0 };
        out
    }
}

/// An image of the wrong size for the network.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("an image is {found_h}×{found_w}, the model expects {expected_h}×{expected_w}")]
pub struct ImageSizeError {
    pub found_h: usize,
    pub found_w: usize,
    pub expected_h: usize,
    pub expected_w: usize,
}

/// An RGB image → `[3, h, w]` floats in [0, 1], shifted by (dx, dy) ∈ [−pad, pad]² with edge
/// replication (DrQ / GR-1's random shift: pad, then crop at a random offset).
pub fn image_chw(
    img: &Image,
    expected: [usize; 2],
    shift: (i32, i32),
    out: &mut Vec<f32>,
) -> Result<(), ImageSizeError> {
    let (w, h) = (img.width as usize, img.height as usize);
    if [h, w] != expected {
        return Err(ImageSizeError {
            found_h: h,
            found_w: w,
            expected_h: expected[0],
            expected_w: expected[1],
        });
    }
    for c in 0..3 {
        for y in 0..h {
            let sy = (y as i32 + shift.1).clamp(0, h as i32 - 1) as usize;
            for x in 0..w {
                let sx = (x as i32 + shift.0).clamp(0, w as i32 - 1) as usize;
                out.push(img.data[(sy * w + sx) * 3 + c] as f32 / 255.0);
            }
        }
    }
    Ok(())
}

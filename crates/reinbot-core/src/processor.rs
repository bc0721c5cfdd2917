//! The processor (LeRobot's term): raw dataset or robot values ↔ the network's normalised
//! inputs and outputs. It is saved in every checkpoint (`processor.json`) so evaluation and
//! the policy server turn observations into inputs exactly as training did.

use serde::{Deserialize, Serialize};

use crate::embodiment::Embodiment;
use crate::image::{Image, fit_to};
use crate::vocab::{CameraFit, GripperKind, PerComponent, RewardMode, Variant};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Processor {
    /// The robot's conventions: indices, the gripper's units and sign, the cameras.
    pub embodiment: Embodiment,
    /// Normalisation of the state values the network reads
    /// ([`Embodiment::state_inputs`]), in that order.
    pub state_mean: Vec<f32>,
    pub state_std: Vec<f32>,
    /// Normalisation of the action values the network regresses
    /// ([`Embodiment::action_outputs`]), in that order.
    pub action_mean: Vec<f32>,
    pub action_std: Vec<f32>,
    /// Normalisation of the scene-state token's input (`observation.environment_state`);
    /// empty when the network has no scene token.
    #[serde(default)]
    pub scene_mean: Vec<f32>,
    #[serde(default)]
    pub scene_std: Vec<f32>,
    /// RTG targets are divided by this (1 for raw returns; see `RtgScale`).
    pub rtg_scale: f32,
    pub reward_mode: RewardMode,
    pub components: PerComponent<bool>,
    /// Dataset keys of the cameras, in model order, and the network's input size [h, w].
    pub cameras: Vec<(String, [usize; 2])>,
    pub variant: Variant,
}

impl Processor {
    /// A processor that leaves values as they are (zero mean, unit scale) for a simulator-like
    /// layout of the given widths (state: the arm, then a binary gripper; action: the arm,
    /// then a binary gripper, both ±1). Benchmarks and tests of untrained networks use it.
    pub fn identity(
        state_arm_dim: usize,
        action_arm_dim: usize,
        cameras: Vec<(String, [usize; 2])>,
    ) -> Self {
        let (s, a) = (state_arm_dim, action_arm_dim);
        let keys: Vec<&str> = cameras.iter().map(|(k, _)| k.as_str()).collect();
        let mut embodiment = Embodiment::reinbot_sim(&keys);
        embodiment.state_dim = s + 1;
        embodiment.action_dim = a + 1;
        embodiment.state_arm = (0..s).collect();
        embodiment.gripper.state.index = s;
        embodiment.gripper.action.index = a;
        embodiment.subgoal_joints = [0, s.max(1)];
        Self {
            embodiment,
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

    /// Values a raw state row must have.
    pub fn state_len_needed(&self) -> usize {
        self.embodiment.state_dim
    }

    /// Values of a raw action row.
    pub fn action_dim(&self) -> usize {
        self.embodiment.action_dim
    }

    /// State values the network reads as numbers.
    pub fn state_inputs(&self) -> Vec<usize> {
        self.embodiment.state_inputs()
    }

    /// Action values the network regresses.
    pub fn action_outputs(&self) -> Vec<usize> {
        self.embodiment.action_outputs()
    }

    /// How camera `c` (model order) is fitted to the network's input.
    pub fn camera_fit(&self, c: usize) -> CameraFit {
        let key = &self.cameras[c].0;
        self.embodiment
            .cameras
            .iter()
            .find(|cam| &cam.key == key)
            .map_or(CameraFit::Crop, |cam| cam.fit)
    }

    /// A raw state row → (normalised inputs, gripper open 0/1 in the data's own convention).
    pub fn state(&self, raw: &[f32]) -> (Vec<f32>, i64) {
        let inputs = self
            .state_inputs()
            .iter()
            .enumerate()
            .map(|(k, &i)| (raw[i] - self.state_mean[k]) / self.state_std[k])
            .collect();
        let g = self.embodiment.gripper.state;
        (inputs, g.is_open(raw[g.index]) as i64)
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

    /// A raw action row → (normalised regressed values, gripper open 0/1).
    pub fn action(&self, raw: &[f32]) -> (Vec<f32>, f32) {
        let out = self
            .action_outputs()
            .iter()
            .enumerate()
            .map(|(k, &i)| (raw[i] - self.action_mean[k]) / self.action_std[k])
            .collect();
        let g = self.embodiment.gripper.action;
        (out, g.is_open(raw[g.index]) as i64 as f32)
    }

    /// The network's output → a raw action in the data's units: a binary gripper sent as the
    /// data's open or closed value, a continuous one as its regressed value within range.
    pub fn to_action(&self, regressed: &[f32], open_probability: f32) -> Vec<f32> {
        let mut out = vec![0.0f32; self.action_dim()];
        for (k, &i) in self.action_outputs().iter().enumerate() {
            out[i] = regressed[k] * self.action_std[k] + self.action_mean[k];
        }
        let g = self.embodiment.gripper.action;
        out[g.index] = match g.kind {
            GripperKind::Binary => g.value(open_probability > 0.5),
            GripperKind::Continuous => g.clamp(out[g.index]),
        };
        out
    }

    /// An action averaged over chunks, its gripper put back into the data's units.
    pub fn snap_gripper(&self, action: &mut [f32]) {
        let g = self.embodiment.gripper.action;
        action[g.index] = g.snap(action[g.index]);
    }

    /// The action that holds still: each regressed value at the data's mean, the gripper
    /// open (before a policy's first plan).
    pub fn idle_action(&self) -> Vec<f32> {
        let mut out = vec![0.0f32; self.action_dim()];
        for (k, &i) in self.action_outputs().iter().enumerate() {
            out[i] = self.action_mean[k];
        }
        let g = self.embodiment.gripper.action;
        out[g.index] = g.value(true);
        out
    }
}

/// An RGB image → `[3, h, w]` floats in [0, 1] at the network's input size `expected`
/// (fitted by [`fit_to`] where the camera's size differs), shifted by (dx, dy) ∈ [−pad, pad]²
/// with edge replication (DrQ / GR-1's random shift: pad, then crop at a random offset).
pub fn image_chw(
    img: &Image,
    expected: [usize; 2],
    fit: CameraFit,
    shift: (i32, i32),
    out: &mut Vec<f32>,
) {
    let fitted;
    let img = if [img.height as usize, img.width as usize] == expected {
        img
    } else {
        fitted = fit_to(img, expected, fit);
        &fitted
    };
    let (w, h) = (img.width as usize, img.height as usize);
    for c in 0..3 {
        for y in 0..h {
            let sy = (y as i32 + shift.1).clamp(0, h as i32 - 1) as usize;
            for x in 0..w {
                let sx = (x as i32 + shift.0).clamp(0, w as i32 - 1) as usize;
                out.push(img.data[(sy * w + sx) * 3 + c] as f32 / 255.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::embodiment::GripperChannel;

    #[test]
    fn a_binary_gripper_that_closes_at_plus_one_is_sent_back_in_its_own_sign() {
        let mut p = Processor::identity(3, 3, Vec::new());
        p.embodiment.gripper.action = GripperChannel {
            index: 3,
            closed: 1.0,
            open: -1.0,
            kind: GripperKind::Binary,
        };
        p.embodiment.gripper.state = GripperChannel {
            index: 3,
            closed: 0.0,
            open: 1.0,
            kind: GripperKind::Binary,
        };
        assert_eq!(p.to_action(&[0.0; 3], 0.9)[3], -1.0);
        assert_eq!(p.to_action(&[0.0; 3], 0.1)[3], 1.0);
        assert_eq!(p.action(&[0.0, 0.0, 0.0, 1.0]).1, 0.0, "+1 is closed");
        assert_eq!(p.state(&[0.0, 0.0, 0.0, 0.8]).1, 1, "0.8 of 1 is open");
        assert_eq!(p.state(&[0.0, 0.0, 0.0, 0.2]).1, 0);
        let mut a = vec![0.0, 0.0, 0.0, 0.3];
        p.snap_gripper(&mut a);
        assert_eq!(a[3], 1.0);
    }

    #[test]
    fn images_of_another_size_are_fitted_not_refused() {
        let img = Image::new(84, 84);
        let mut out = Vec::new();
        image_chw(&img, [32, 32], CameraFit::Crop, (0, 0), &mut out);
        assert_eq!(out.len(), 3 * 32 * 32);
    }
}

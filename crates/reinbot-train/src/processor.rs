//! The processor (LeRobot's term): raw dataset or robot values ↔ the network's normalised
//! inputs and outputs. It is saved in every checkpoint (`processor.json`) so evaluation and
//! the policy server turn observations into inputs exactly as training did.

use reinbot_data::episode::{ACTION, STATE};
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_model::ModelConfig;
use reinbot_reward::dataset::RTG;
use reinbot_sim::render::Image;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::config::TrainConfig;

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
    /// RTG targets are divided by this (the dataset's largest |total RTG|).
    pub rtg_scale: f32,
    pub reward_mode: String,
    pub components: [bool; 4],
    /// Dataset keys of the cameras, in model order, and their sizes [h, w].
    pub cameras: Vec<(String, [usize; 2])>,
    pub variant: String,
}

fn stat(v: &[f64], idx: &[usize], what: &str, key: &str) -> Result<Vec<f32>, TrainError> {
    idx.iter()
        .map(|&i| {
            v.get(i).map(|x| *x as f32).ok_or_else(|| {
                TrainError::Data(format!("stats of `{key}` have no {what} for index {i}"))
            })
        })
        .collect()
}

impl Processor {
    /// From the dataset's `meta/stats.json` and the run config.
    pub fn from_dataset(
        ds: &LeRobotDataset,
        cfg: &TrainConfig,
        model: &ModelConfig,
    ) -> Result<Self, TrainError> {
        let missing = |key: &str| TrainError::Data(format!("meta/stats.json has no `{key}` entry"));
        let s = ds.stats(STATE).ok_or_else(|| missing(STATE))?;
        let a = ds.stats(ACTION).ok_or_else(|| missing(ACTION))?;
        let action_dim = a.mean.len();
        if cfg.data.action_gripper >= action_dim {
            return Err(TrainError::Config {
                path: "data.action_gripper".into(),
                message: format!(
                    "index {} but actions have {action_dim} values",
                    cfg.data.action_gripper
                ),
            });
        }
        let action_arm: Vec<usize> = (0..action_dim)
            .filter(|&i| i != cfg.data.action_gripper)
            .collect();
        if action_arm.len() != model.embodiment.action_arm_dim {
            return Err(TrainError::Config {
                path: "model.embodiment.action_arm_dim".into(),
                message: format!(
                    "{} but the dataset's actions have {} arm values",
                    model.embodiment.action_arm_dim,
                    action_arm.len()
                ),
            });
        }
        if cfg.data.state_arm.len() != model.embodiment.state_arm_dim {
            return Err(TrainError::Config {
                path: "data.state_arm".into(),
                message: format!(
                    "{} indices but model.embodiment.state_arm_dim is {}",
                    cfg.data.state_arm.len(),
                    model.embodiment.state_arm_dim
                ),
            });
        }
        if cfg.data.state_gripper >= s.mean.len() {
            return Err(TrainError::Config {
                path: "data.state_gripper".into(),
                message: format!(
                    "index {} but the state has {} values",
                    cfg.data.state_gripper,
                    s.mean.len()
                ),
            });
        }
        let floor = |v: Vec<f32>| v.into_iter().map(|x| x.max(1e-4)).collect::<Vec<f32>>();
        let rtg_scale = ds
            .stats(RTG)
            .map(|r| r.max[0].abs().max(r.min[0].abs()) as f32)
            .filter(|x| *x > 1e-6)
            .unwrap_or(1.0);
        for c in &model.cameras {
            if !ds.features().iter().any(|(k, _)| k == &c.key) {
                return Err(TrainError::Data(format!(
                    "the dataset has no camera `{}` (model.cameras)",
                    c.key
                )));
            }
        }
        Ok(Self {
            state_mean: stat(&s.mean, &cfg.data.state_arm, "mean", STATE)?,
            state_std: floor(stat(&s.std, &cfg.data.state_arm, "std", STATE)?),
            action_mean: stat(&a.mean, &action_arm, "mean", ACTION)?,
            action_std: floor(stat(&a.std, &action_arm, "std", ACTION)?),
            state_arm: cfg.data.state_arm.clone(),
            state_gripper: cfg.data.state_gripper,
            action_arm,
            action_gripper: cfg.data.action_gripper,
            action_dim,
            rtg_scale,
            reward_mode: cfg.reward_mode.clone(),
            components: cfg.components,
            cameras: model
                .cameras
                .iter()
                .map(|c| (c.key.clone(), c.size))
                .collect(),
            variant: cfg.variant.name().into(),
        })
    }

    /// A processor that leaves values as they are (zero mean, unit scale), for the built-in
    /// simulator's layout (state: arm = the first `state_arm_dim` values, gripper at index 11;
    /// action: arm first, gripper last). Benchmarks and tests of untrained networks use it.
    pub fn identity(model: &ModelConfig) -> Self {
        let (s, a) = (
            model.embodiment.state_arm_dim,
            model.embodiment.action_arm_dim,
        );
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
            rtg_scale: 1.0,
            reward_mode: "dense_full".into(),
            components: [true; 4],
            cameras: model
                .cameras
                .iter()
                .map(|c| (c.key.clone(), c.size))
                .collect(),
            variant: "reinbot".into(),
        }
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

/// An RGB image → `[3, h, w]` floats in [0, 1], shifted by (dx, dy) ∈ [−pad, pad]² with edge
/// replication (DrQ / GR-1's random shift: pad, then crop at a random offset).
pub fn image_chw(
    img: &Image,
    expected: [usize; 2],
    shift: (i32, i32),
    out: &mut Vec<f32>,
) -> Result<(), TrainError> {
    let (w, h) = (img.width as usize, img.height as usize);
    if [h, w] != expected {
        return Err(TrainError::Data(format!(
            "an image is {h}×{w}, the model expects {}×{}",
            expected[0], expected[1]
        )));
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

//! The processor ([`reinbot_core::Processor`]) a training run fits from its dataset's
//! statistics and saves in every checkpoint.

use reinbot_core::RtgScale;
use reinbot_core::columns::{ACTION, ENV_STATE, STATE};
pub use reinbot_core::processor::{Processor, image_chw};
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_model::ModelConfig;

use crate::TrainError;
use crate::config::TrainConfig;

fn stat(v: &[f64], idx: &[usize], what: &str, key: &str) -> Result<Vec<f32>, TrainError> {
    idx.iter()
        .map(|&i| {
            v.get(i).map(|x| *x as f32).ok_or_else(|| {
                TrainError::Data(format!("stats of `{key}` have no {what} for index {i}"))
            })
        })
        .collect()
}

/// The processor of a run: from the dataset's `meta/stats.json` and the run config.
pub fn processor_from_dataset(
    ds: &LeRobotDataset,
    cfg: &TrainConfig,
    model: &ModelConfig,
) -> Result<Processor, TrainError> {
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
    let rtg_scale = match cfg.data.rtg_scale {
        RtgScale::Raw => 1.0,
        RtgScale::DatasetMax => ds
            .stats(cfg.reward_mode.rtg_column())
            .map(|r| r.max[0].abs().max(r.min[0].abs()) as f32)
            .filter(|x| *x > 1e-6)
            .unwrap_or(1.0),
    };
    for c in &model.cameras {
        if !ds.features().iter().any(|(k, _)| k == &c.key) {
            return Err(TrainError::Data(format!(
                "the dataset has no camera `{}` (model.cameras)",
                c.key
            )));
        }
    }
    let (scene_mean, scene_std) = match model.embodiment.scene_dim {
        None => (Vec::new(), Vec::new()),
        Some(d) => {
            let e = ds.stats(ENV_STATE).ok_or_else(|| missing(ENV_STATE))?;
            if e.mean.len() != d || e.std.len() != d {
                return Err(TrainError::Config {
                    path: "model.embodiment.scene_dim".into(),
                    message: format!(
                        "{d} but the dataset's `{ENV_STATE}` has {} values",
                        e.mean.len()
                    ),
                });
            }
            let all: Vec<usize> = (0..d).collect();
            (
                stat(&e.mean, &all, "mean", ENV_STATE)?,
                floor(stat(&e.std, &all, "std", ENV_STATE)?),
            )
        }
    };
    Ok(Processor {
        scene_mean,
        scene_std,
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
        reward_mode: cfg.reward_mode,
        components: cfg.components,
        cameras: model
            .cameras
            .iter()
            .map(|c| (c.key.clone(), c.size))
            .collect(),
        variant: cfg.variant,
    })
}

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

/// The processor of a run: from the dataset's `meta/stats.json`, the run's embodiment
/// ([`TrainConfig::embodiment`], resolved by [`TrainConfig::fit_to_dataset`]) and config.
pub fn processor_from_dataset(
    ds: &LeRobotDataset,
    cfg: &TrainConfig,
    model: &ModelConfig,
) -> Result<Processor, TrainError> {
    let missing = |key: &str| TrainError::Data(format!("meta/stats.json has no `{key}` entry"));
    let embodiment = match &cfg.embodiment {
        Some(e) => {
            reinbot_data::embodiment::check_against(e, ds).map_err(|e| TrainError::Config {
                path: format!("embodiment.{}", e.field),
                message: format!("{}: {}", ds.root().display(), e.message),
            })?;
            e.clone()
        }
        None => reinbot_data::embodiment::resolve(ds, None)?.embodiment,
    };
    let s = ds.stats(STATE).ok_or_else(|| missing(STATE))?;
    let a = ds.stats(ACTION).ok_or_else(|| missing(ACTION))?;
    let (state_inputs, action_outputs) = (embodiment.state_inputs(), embodiment.action_outputs());
    if action_outputs.len() != model.embodiment.action_arm_dim {
        return Err(TrainError::Config {
            path: "model.embodiment.action_arm_dim".into(),
            message: format!(
                "{} but the embodiment's actions have {} regressed values",
                model.embodiment.action_arm_dim,
                action_outputs.len()
            ),
        });
    }
    if state_inputs.len() != model.embodiment.state_arm_dim {
        return Err(TrainError::Config {
            path: "model.embodiment.state_arm_dim".into(),
            message: format!(
                "{} but the embodiment's state has {} input values",
                model.embodiment.state_arm_dim,
                state_inputs.len()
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
        state_mean: stat(&s.mean, &state_inputs, "mean", STATE)?,
        state_std: floor(stat(&s.std, &state_inputs, "std", STATE)?),
        action_mean: stat(&a.mean, &action_outputs, "mean", ACTION)?,
        action_std: floor(stat(&a.std, &action_outputs, "std", ACTION)?),
        embodiment,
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

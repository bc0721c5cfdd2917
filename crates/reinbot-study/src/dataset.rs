//! The study's dataset: a recipe collected from the simulator (or a dataset given), then
//! rewarded.

use std::path::{Path, PathBuf};
use std::time::Instant;

use reinbot_data::collect::Recipe;
use reinbot_reward::dataset::{CONFIG_FILE, reward_dataset};
use reinbot_reward::reward::RewardConfig;

use crate::StudyError;
use crate::recipe::bar;

/// Whether `data` holds a rewarded dataset to reuse (never when `force`).
fn rewarded_already(data: &Path, force: bool) -> bool {
    let reuse = !force && data.join("meta").join(CONFIG_FILE).exists();
    if reuse {
        tracing::info!("using the dataset in {}", data.display());
    }
    reuse
}

/// Collects `recipe` into `data` and computes its rewards under `rewards`, unless a rewarded
/// dataset is already there and `force` is off. Returns `data`.
pub fn prepare_dataset(
    recipe: &Recipe,
    rewards: &RewardConfig,
    data: &Path,
    force: bool,
    progress: bool,
) -> Result<PathBuf, StudyError> {
    if rewarded_already(data, force) {
        return Ok(data.to_path_buf());
    }
    let t = Instant::now();
    let s = crate::recipe::collect_recipe(recipe, data, 0, true, None, progress)?;
    tracing::info!(
        "collected {} episodes ({} frames) in {:.0} s",
        s.written.episodes,
        s.written.frames,
        t.elapsed().as_secs_f64()
    );
    reward(rewards, data, progress)
}

/// Copies the dataset `given` into `data` (the original is not touched) and computes its
/// rewards under `rewards`, unless a rewarded dataset is already there and `force` is off.
pub fn prepare_given_dataset(
    given: &Path,
    rewards: &RewardConfig,
    data: &Path,
    force: bool,
    progress: bool,
) -> Result<PathBuf, StudyError> {
    if rewarded_already(data, force) {
        return Ok(data.to_path_buf());
    }
    let b = bar(progress, "copy");
    let s = reinbot_data::merge::merge(&[given.to_path_buf()], data, true, &|d, n| {
        b.set_length(n as u64);
        b.set_position(d as u64);
    })?;
    b.finish_and_clear();
    tracing::info!(
        "copied {} episodes ({} frames) from {}",
        s.episodes,
        s.frames,
        given.display()
    );
    reward(rewards, data, progress)
}

fn reward(rewards: &RewardConfig, data: &Path, progress: bool) -> Result<PathBuf, StudyError> {
    let b = bar(progress, "reward");
    let t = Instant::now();
    reward_dataset(data, rewards, true, 0, &|d, n| {
        b.set_length(n as u64);
        b.set_position(d as u64);
    })?;
    b.finish_and_clear();
    tracing::info!("rewards computed in {:.0} s", t.elapsed().as_secs_f64());
    Ok(data.to_path_buf())
}

//! Does the return rank behaviour? Episodes of known quality (clean expert > action noise
//! 0.05 > 0.1 > 0.15 > failed, under noise 0.5 or scripted) are collected per task and
//! rewarded; per task, the Spearman correlation between quality and the return-to-go at the
//! first step, and at the episode's first recorded sub-goal (matched task progress); and how
//! much of the return-to-go over all steps is only the share of the episode still to come.

use std::path::Path;

use reinbot_core::{RewardMode, Source};
use reinbot_data::collect::{BuiltInRecipe, Recipe, collect};
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_reward::dataset::reward_dataset;
use reinbot_reward::rank::{pearson, spearman};
use reinbot_reward::reward::RewardConfig;
use reinbot_sim::Task;
use serde::Serialize;

use crate::StudyError;

/// The noise levels ranked below the clean expert, best first.
pub const NOISE_LEVELS: [f32; 3] = [0.05, 0.1, 0.15];
/// Rollouts at this noise supply the failures (its successes are left out).
pub const FAILURE_NOISE: f32 = 0.5;

/// One task's ranking.
#[derive(Debug, Clone, Serialize)]
pub struct TaskRanking {
    pub task: String,
    pub episodes: usize,
    pub failed: usize,
    /// Spearman ρ of (quality, RTG at t = 0).
    pub spearman_start: f64,
    /// Spearman ρ of (quality, RTG at the first recorded sub-goal).
    pub spearman_progress: f64,
    /// Mean RTG at t = 0 per quality level, best first (expert, 0.05, 0.1, 0.15, failed).
    pub mean_start: Vec<f64>,
    /// Mean task progress r2 at the last step per quality level, best first: the share of
    /// sub-goals the episodes got through (with reference sub-goals, of the clean demo's).
    pub mean_progress: Vec<f64>,
    /// R² of the return-to-go at every step of these episodes on the share of the episode left,
    /// (len − t) / len: near 1 when the return mostly counts down with time, and so tells the
    /// policy little beyond where in the episode it is.
    pub time_r2: f64,
}

/// Quality level of an episode: 4 clean expert … 1 noise 0.15, 0 failed; `None` for what the
/// order leaves out (play, successes at the failure noise).
fn quality(source: Source, noise: f32, success: bool) -> Option<usize> {
    if !success {
        return Some(0);
    }
    match source {
        Source::Expert => Some(4),
        Source::Noisy => NOISE_LEVELS
            .iter()
            .position(|l| (l - noise).abs() < 1e-6)
            .map(|i| 3 - i),
        _ => None,
    }
}

/// Collects `per_task` episodes per task and quality level into `dir` (without the clean
/// expert level unless `clean_demos`, as a robot's own data label none), rewards them with
/// `rewards`, and ranks each task's episodes under `mode`'s return.
pub fn rank_returns(
    tasks: &[Task],
    per_task: usize,
    clean_demos: bool,
    seed: u64,
    rewards: &RewardConfig,
    mode: RewardMode,
    dir: &Path,
) -> Result<Vec<TaskRanking>, StudyError> {
    let mut recipe = Recipe::built_in(BuiltInRecipe::Tiny);
    recipe.seed = seed;
    recipe.tasks = tasks.to_vec();
    recipe.expert_per_task = if clean_demos { per_task } else { 0 };
    recipe.noisy_per_task = per_task;
    recipe.noise_levels = NOISE_LEVELS
        .iter()
        .copied()
        .chain([FAILURE_NOISE])
        .collect();
    // Failures of both kinds: under heavy noise, and scripted ones of every mode (stall short
    // of the object, miss it by an offset, run the sibling task's motion).
    recipe.failed_per_task = per_task.div_ceil(4);
    recipe.failure_modes = reinbot_core::FailureMode::ALL.to_vec();
    recipe.play_chains = 0;
    recipe.sloppiness = 0.3;
    recipe.sim.static_camera = [32, 32];
    recipe.sim.gripper_camera = [16, 16];
    collect(&recipe, dir, 0, true, &|_, _| {})?;
    reward_dataset(dir, rewards, true, 0, &|_, _| {})?;
    let ds = LeRobotDataset::open(dir)?;
    let mut out = Vec::new();
    for task in tasks {
        let (mut q, mut start, mut progress) = (Vec::new(), Vec::new(), Vec::new());
        let mut final_r2 = Vec::new();
        let (mut left, mut every) = (Vec::new(), Vec::new());
        for e in 0..ds.num_episodes() {
            let meta = ds.episode_meta(e);
            if meta.sim_task != task.name() {
                continue;
            }
            let Some(level) = quality(meta.source, meta.noise, meta.success) else {
                continue;
            };
            let ep = ds.read_episode(e)?;
            let Some((d, g)) = ep.f32(mode.rtg_column()) else {
                continue;
            };
            let at = meta
                .subgoals
                .first()
                .map_or(0, |s| *s as usize)
                .min(ep.len() - 1);
            let r2 = ep
                .f32(reinbot_reward::dataset::COMPONENTS)
                .map_or(f64::NAN, |(d, c)| c[(ep.len() - 1) * d + 1] as f64);
            q.push(level as f64);
            start.push(g[0] as f64);
            progress.push(g[at * d] as f64);
            final_r2.push(r2);
            let n = ep.len();
            left.extend((0..n).map(|t| (n - t) as f64 / n as f64));
            every.extend((0..n).map(|t| g[t * d] as f64));
        }
        let per_level = |values: &[f64]| -> Vec<f64> {
            (0..5)
                .rev()
                .map(|l| {
                    let v: Vec<f64> = q
                        .iter()
                        .zip(values)
                        .filter(|(x, _)| **x as usize == l)
                        .map(|(_, g)| *g)
                        .collect();
                    if v.is_empty() {
                        f64::NAN
                    } else {
                        v.iter().sum::<f64>() / v.len() as f64
                    }
                })
                .collect()
        };
        let (mean_start, mean_progress) = (per_level(&start), per_level(&final_r2));
        out.push(TaskRanking {
            task: task.name(),
            episodes: q.len(),
            failed: q.iter().filter(|x| **x == 0.0).count(),
            spearman_start: spearman(&q, &start),
            spearman_progress: spearman(&q, &progress),
            mean_start,
            mean_progress,
            time_r2: pearson(&left, &every).powi(2),
        });
    }
    Ok(out)
}

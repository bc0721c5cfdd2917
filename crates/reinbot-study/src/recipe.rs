//! A recipe collected whole: its simulator parts, then, where it asks for them
//! (`policy_rollouts`), a weak policy trained briefly on those parts and its noisy rollouts in
//! another scene, merged into one dataset: the paper's CALVIN setting in one command.

use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use reinbot_core::{ChunkExecution, Shard};
use reinbot_data::collect::{CollectSummary, PolicyRollouts, Recipe, collect_shard};
use reinbot_data::lerobot::{LeRobotDataset, WriteSummary};
use reinbot_data::video::VideoOptions;
use reinbot_eval::{NetworkPolicy, RolloutConfig, RolloutSummary, collect_rollouts};
use reinbot_train::{TrainConfig, TrainOptions, train};
use serde::Serialize;

use crate::{StudyError, io_error};

/// An episode-count bar for one stage of preparing a dataset (hidden unless `show`).
pub(crate) fn bar(show: bool, stage: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{stage:<7} {{bar:30}} {{pos}}/{{len}} episodes [{{elapsed}} < {{eta}}]"
        ))
        .expect("static template"),
    );
    bar
}

/// What [`collect_recipe`] wrote.
#[derive(Debug, Clone, Serialize)]
pub struct RecipeSummary {
    /// The whole dataset.
    #[serde(flatten)]
    pub written: WriteSummary,
    /// The simulator parts (expert demos, chains, play, noisy and failed episodes).
    pub demos: CollectSummary,
    /// The weak policy's rollouts, where the recipe asks for them.
    pub rollouts: Option<RolloutSummary>,
    /// Where the weak policy's run was kept (beside the dataset).
    pub weak_policy: Option<PathBuf>,
    pub seconds: f64,
}

/// `path` with `suffix` appended to its last component (`data/calvin` → `data/calvin.parts`).
fn beside(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(suffix);
    path.with_file_name(name)
}

/// Collects every part of `recipe` into a new dataset at `out` (atomically: the parts are
/// written under `<out>.parts` and merged at the end). With `policy_rollouts`, the weak policy's
/// run is kept at `<out>.weak_policy`. `workers` as in [`collect_shard`] (0: one per core).
pub fn collect_recipe(
    recipe: &Recipe,
    out: &Path,
    workers: usize,
    overwrite: bool,
    video: Option<VideoOptions>,
    progress: bool,
) -> Result<RecipeSummary, StudyError> {
    let started = Instant::now();
    let collect_bar = bar(progress, "collect");
    let tick = |done: usize, total: usize| {
        collect_bar.set_length(total as u64);
        collect_bar.set_position(done as u64);
    };
    let Some(plan) = &recipe.policy_rollouts else {
        let demos = collect_shard(recipe, Shard::WHOLE, out, workers, overwrite, video, &tick)?;
        collect_bar.finish_and_clear();
        return Ok(RecipeSummary {
            written: demos.written.clone(),
            demos,
            rollouts: None,
            weak_policy: None,
            seconds: started.elapsed().as_secs_f64(),
        });
    };
    if out.exists() && !overwrite {
        return Err(StudyError::Config(format!(
            "{} exists; pass --force to replace it",
            out.display()
        )));
    }
    let parts = beside(out, ".parts");
    if parts.exists() {
        std::fs::remove_dir_all(&parts).map_err(io_error(&parts))?;
    }
    std::fs::create_dir_all(&parts).map_err(io_error(&parts))?;

    let demos_dir = parts.join("demos");
    let demos = collect_shard(
        recipe,
        Shard::WHOLE,
        &demos_dir,
        workers,
        true,
        video.clone(),
        &tick,
    )?;
    collect_bar.finish_and_clear();
    tracing::info!(
        "collected the recipe's demos: {} episodes, {} frames",
        demos.written.episodes,
        demos.written.frames
    );

    let weak_dir = parts.join("weak_policy");
    train_weak_policy(plan, recipe.seed, &demos_dir, &weak_dir, progress)?;

    let rollouts_dir = parts.join("rollouts");
    let rollouts = roll_out(plan, recipe, &weak_dir, &rollouts_dir, video, progress)?;

    let merge_bar = bar(progress, "merge");
    let written = reinbot_data::merge::merge(
        &[demos_dir, rollouts_dir],
        out,
        overwrite,
        &|done, total| {
            merge_bar.set_length(total as u64);
            merge_bar.set_position(done as u64);
        },
    )?;
    merge_bar.finish_and_clear();
    let kept = beside(out, ".weak_policy");
    if kept.exists() {
        std::fs::remove_dir_all(&kept).map_err(io_error(&kept))?;
    }
    std::fs::rename(&weak_dir, &kept).map_err(io_error(&kept))?;
    std::fs::remove_dir_all(&parts).map_err(io_error(&parts))?;
    Ok(RecipeSummary {
        written,
        demos,
        rollouts: Some(rollouts),
        weak_policy: Some(kept),
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// Trains the policy whose rollouts are the low-quality data, on the recipe's other parts.
fn train_weak_policy(
    plan: &PolicyRollouts,
    seed: u64,
    demos: &Path,
    out: &Path,
    progress: bool,
) -> Result<(), StudyError> {
    let mut cfg = TrainConfig::for_preset(plan.preset, demos, out);
    cfg.variant = plan.variant;
    cfg.seed = seed;
    cfg.optim.max_steps = Some(plan.train_steps);
    cfg.optim.batch = plan.batch;
    cfg.fit_to_dataset(&LeRobotDataset::open(demos)?)?;
    cfg.use_cameras(&plan.cameras)?;
    let s = train(
        &cfg,
        &TrainOptions {
            resume: false,
            progress,
            stop_after: None,
            device: Default::default(),
        },
    )?;
    tracing::info!(
        "trained the weak {} policy: {} steps in {:.0} s",
        plan.variant,
        s.steps,
        s.seconds
    );
    Ok(())
}

/// The weak policy's noisy rollouts through chains of the recipe's tasks in `plan.scene`.
fn roll_out(
    plan: &PolicyRollouts,
    recipe: &Recipe,
    policy_dir: &Path,
    out: &Path,
    video: Option<VideoOptions>,
    progress: bool,
) -> Result<RolloutSummary, StudyError> {
    let cfg = RolloutConfig {
        chains: plan.chains,
        noise_levels: plan.noise_levels.clone(),
        scene: plan.scene,
        seed: recipe.seed,
        tasks: recipe.tasks.clone(),
        ep_len: plan.ep_len,
        envs: 10,
        progress,
        video,
    };
    let mut policy = NetworkPolicy::load(
        policy_dir,
        cfg.envs.min(cfg.chains).max(1),
        ChunkExecution::Ensemble,
        reinbot_core::DeviceSpec::CPU,
    )
    .map_err(reinbot_eval::EvalError::from)?;
    let name = format!("weak {} policy ({} steps)", plan.variant, plan.train_steps);
    let s = collect_rollouts(&mut policy, &name, &recipe.sim, &cfg, out, true)?;
    for (noise, level) in cfg.noise_levels.iter().zip(&s.per_level) {
        tracing::info!(
            "rollouts at noise {noise}: {} chains in scene {}, average length {:.2}",
            level.chains,
            level.scene,
            level.avg_seq_len
        );
    }
    Ok(s)
}

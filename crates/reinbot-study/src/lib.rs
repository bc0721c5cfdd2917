//! # reinbot-study
//!
//! reinbot's main job as a library: a mixed-quality dataset collected from the built-in
//! simulator and rewarded ([`prepare_dataset`]), one policy trained per study row
//! (pre-training on all data, fine-tuning on the annotated episodes), each evaluated on
//! CALVIN-protocol chains, and the table and figures written ([`run_study`]), once or once per
//! seed with every chain of every seed pooled ([`run_seeded_study`]). `reinbot demo` and
//! `reinbot-lab run table1|table2|fig3|fig5|two-mode` all go through it; the command line keeps only
//! flags and printing.

#[cfg(feature = "clap")]
pub mod cli;
mod dataset;
mod figures;
mod recipe;
pub mod returns;
pub mod rows;
mod seeds;
mod studies;
pub mod subgoals;
mod sweep;
mod train;

use std::path::{Path, PathBuf};
use std::time::Instant;

use reinbot_core::{ChunkExecution, Preset, SceneName, Suite};
use reinbot_data::collect::{BuiltInRecipe, RecipeSource};
use reinbot_eval::{EvalConfig, EvalResults, NetworkPolicy, evaluate, table};
use reinbot_sim::Task;
use reinbot_sim::config::SimConfig;
use serde::Serialize;

pub use dataset::prepare_dataset;
pub use recipe::{RecipeSummary, collect_recipe};
pub use rows::Row;
pub use seeds::{SeededOutcome, SeededRow, run_seeded_study};
pub use studies::{Runner, Study};
pub use sweep::{Fig3Outcome, SweepPoint, run_fig3};

#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("study: {0}")]
    Config(String),
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error(transparent)]
    Data(#[from] reinbot_data::DataError),
    #[error(transparent)]
    Reward(#[from] reinbot_reward::dataset::RewardError),
    #[error(transparent)]
    Train(#[from] reinbot_train::TrainError),
    #[error(transparent)]
    Eval(#[from] reinbot_eval::EvalError),
    #[error(transparent)]
    Image(#[from] reinbot_core::CoreError),
}

pub(crate) fn io_error(path: &Path) -> impl Fn(std::io::Error) -> StudyError + '_ {
    move |source| StudyError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Everything a study's rows share: the data, the training budget, the evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct StudyConfig {
    /// The data recipe: built in, or a TOML file.
    pub recipe: RecipeSource,
    /// Train on this dataset (copied, then rewarded) instead of collecting the recipe; the
    /// recipe still names the tasks chains are drawn from.
    #[serde(default)]
    pub dataset: Option<PathBuf>,
    pub preset: Preset,
    /// Pre-training steps on all data.
    pub pretrain_steps: usize,
    /// Fine-tuning steps on the annotated episodes.
    pub finetune_steps: usize,
    pub batch: usize,
    /// Evaluation chains per row.
    pub chains: usize,
    /// Steps per subtask.
    pub ep_len: u32,
    /// Tasks per chain (CALVIN: 5; 1 gives single-task success rates).
    pub chain_len: usize,
    /// The table layout evaluation chains run in.
    #[serde(default)]
    pub eval_scene: SceneName,
    pub seed: u64,
    /// How the dataset is rewarded (the demo: `RewardConfig::ranked`).
    pub rewards: reinbot_reward::reward::RewardConfig,
    /// Environments stepped together in evaluation.
    pub envs: usize,
    pub execution: ChunkExecution,
    /// Collect and evaluate these tasks only (empty: the recipe's).
    pub tasks: Vec<Task>,
    /// Cameras the networks use (model camera keys, or `none`; empty: all the dataset has).
    pub cameras: reinbot_core::CameraChoice,
    /// Whether the networks read the scene-state token (`train --scene-state`).
    #[serde(default)]
    pub scene_state: bool,
    /// Recollect the dataset and retrain every row.
    pub force: bool,
    /// Progress bars on the terminal.
    #[serde(skip)]
    pub progress: bool,
    /// Where the rows train and act (`--device`; the recipe's weak policy stays on the CPU).
    #[serde(skip)]
    pub device: reinbot_core::Devices,
    /// GIFs of the first chains of each row.
    pub gifs: usize,
    /// The command that ran the study, recorded in `table.md`.
    pub command: String,
}

impl Default for StudyConfig {
    /// `reinbot demo`'s settings: the tiny network from proprioception and language, trained
    /// long enough to act (on 2 cores the whole demo takes about 4 minutes after the build).
    fn default() -> Self {
        Self {
            recipe: BuiltInRecipe::Demo.into(),
            dataset: None,
            preset: Preset::Tiny,
            pretrain_steps: 3000,
            finetune_steps: 1000,
            batch: 32,
            chains: 50,
            ep_len: 240,
            chain_len: reinbot_eval::CALVIN_CHAIN_LEN,
            eval_scene: SceneName::A,
            seed: 0,
            rewards: reinbot_reward::reward::RewardConfig::ranked(),
            envs: 10,
            execution: ChunkExecution::Ensemble,
            tasks: Vec::new(),
            cameras: reinbot_core::CameraChoice::NoVision,
            scene_state: false,
            force: false,
            progress: false,
            device: Default::default(),
            gifs: 2,
            command: String::new(),
        }
    }
}

/// What a study produced.
#[derive(Debug, Clone)]
pub struct StudyOutcome {
    /// Each row's name and evaluation, in row order.
    pub rows: Vec<(String, EvalResults)>,
    /// `table.md` as written.
    pub markdown: String,
    pub seconds: f64,
    pub out: PathBuf,
}

#[derive(Serialize)]
struct StudyRecord<'a> {
    rows: Vec<(String, &'a EvalResults, f64)>,
    #[serde(flatten)]
    config: &'a StudyConfig,
    tasks: &'a [Task],
    seconds: f64,
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect::<String>()
        .split('-')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}

/// Trains and evaluates every row on the study's dataset (collected and rewarded into
/// `out/data` unless it is there); writes `table.md`, `table.json`, each row's
/// `results.json` and the RTG figures into `out`.
pub fn run_study(
    title: &str,
    rows: &[Row],
    cfg: &StudyConfig,
    out: &Path,
) -> Result<StudyOutcome, StudyError> {
    let started = Instant::now();
    std::fs::create_dir_all(out).map_err(io_error(out))?;
    // The study collects and evaluates `cfg.tasks`, else the recipe's.
    let mut recipe = cfg.recipe.load()?;
    recipe.seed = cfg.seed;
    if !cfg.tasks.is_empty() {
        recipe.tasks = cfg.tasks.clone();
    }
    let tasks = recipe.tasks.clone();
    let data = match &cfg.dataset {
        Some(given) => dataset::prepare_given_dataset(
            given,
            &cfg.rewards,
            &out.join("data"),
            cfg.force,
            cfg.progress,
        )?,
        None => prepare_dataset(
            &recipe,
            &cfg.rewards,
            &out.join("data"),
            cfg.force,
            cfg.progress,
        )?,
    };
    let mut results = Vec::new();
    let mut returns = figures::DatasetReturns::new(&data);
    for row in rows {
        let dir = out.join(slug(&row.name));
        let model = train::train_row(row, cfg, &data, &dir)?;
        let eval = EvalConfig {
            chains: cfg.chains,
            seed: cfg.seed,
            ep_len: cfg.ep_len,
            suite: Suite::Standard,
            scene: cfg.eval_scene,
            envs: cfg.envs,
            gifs: cfg.gifs,
            gif_dir: Some(dir.join("gifs")),
            progress: cfg.progress,
            tasks: tasks.clone(),
            chain_len: cfg.chain_len,
            action_noise: 0.0,
        };
        tracing::info!("{}: evaluating {} chains", row.name, eval.chains);
        let mut policy = NetworkPolicy::load(
            &model,
            eval.envs.min(eval.chains).max(1),
            cfg.execution,
            cfg.device.main(),
        )
        .map_err(reinbot_eval::EvalError::from)?;
        let r = evaluate(&mut policy, &row.name, &SimConfig::default(), &eval)?;
        let path = dir.join("results.json");
        std::fs::write(&path, to_json(&r)).map_err(io_error(&path))?;
        if !r.predicted_rtg.is_empty() {
            let title = format!(
                "{}: predicted RTG during evaluation vs the dataset's RTG",
                r.policy
            );
            let path = dir.join("rtg_predicted_vs_data.png");
            returns.figure(row.reward_mode(), &title, &[&r], &path)?;
        }
        results.push((row.name.clone(), r));
    }
    returns.dense_rows_figure(rows, &results, out)?;
    let seconds = started.elapsed().as_secs_f64();
    let only: Vec<EvalResults> = results.iter().map(|r| r.1.clone()).collect();
    let markdown = format!(
        "# {title}\n\n{}, tasks: {}, seed {}; {seconds:.0} s in all (`{}`).\n\n{}",
        settings(cfg),
        if tasks.is_empty() {
            format!("all {}", reinbot_sim::Task::all().len())
        } else {
            let names: Vec<String> = tasks.iter().map(Task::name).collect();
            names.join(", ")
        },
        cfg.seed,
        cfg.command,
        table(&only)
    );
    let path = out.join("table.md");
    std::fs::write(&path, &markdown).map_err(io_error(&path))?;
    let record = StudyRecord {
        rows: results
            .iter()
            .map(|(n, r)| (n.clone(), r, r.avg_seq_len))
            .collect(),
        config: cfg,
        tasks: &tasks,
        seconds,
    };
    let path = out.join("table.json");
    std::fs::write(&path, to_json(&record)).map_err(io_error(&path))?;
    Ok(StudyOutcome {
        rows: results,
        markdown,
        seconds,
        out: out.to_path_buf(),
    })
}

/// What every row of a study shares, as its table's header line says it.
/// The reward preset `rewards` is, or `custom`.
fn reward_name(rewards: &reinbot_reward::reward::RewardConfig) -> String {
    reinbot_core::RewardPreset::ALL
        .iter()
        .find(|p| reinbot_reward::reward::RewardConfig::preset(**p) == *rewards)
        .map_or("custom".into(), |p| p.to_string())
}

pub(crate) fn settings(cfg: &StudyConfig) -> String {
    format!(
        "preset `{}`, cameras {}{}, recipe `{}`, rewards `{}`, pre-training {} + fine-tuning {} steps at batch {}, {} chains of {} in scene {}, EP_LEN {}, execution `{}`",
        cfg.preset,
        cfg.cameras,
        if cfg.scene_state {
            " + scene-state token"
        } else {
            ""
        },
        cfg.recipe,
        reward_name(&cfg.rewards),
        cfg.pretrain_steps,
        cfg.finetune_steps,
        cfg.batch,
        cfg.chains,
        cfg.chain_len,
        cfg.eval_scene,
        cfg.ep_len,
        cfg.execution,
    )
}

fn to_json(v: &impl Serialize) -> String {
    serde_json::to_string_pretty(v).expect("study records serialise")
}

//! The flags of the studies (`reinbot demo`, `reinbot-lab run STUDY`) and their printing; the
//! work is [`crate::run_study`]. With the `clap` feature.

use std::path::{Path, PathBuf};

use clap::Args;
use reinbot_core::{ChunkExecution, Preset, RewardPreset, SceneName};
use reinbot_data::collect::RecipeSource;
use reinbot_reward::reward::RewardConfig;
use reinbot_sim::Task;

use crate::{Row, StudyConfig, StudyError, run_seeded_study, run_study};

type Result<T> = std::result::Result<T, StudyError>;

/// Logs to standard error, filtered by `RUST_LOG` (default `info`), coloured on a terminal:
/// how `reinbot` and `reinbot-lab` start.
pub fn init_logging() {
    use std::io::IsTerminal;
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .init();
}

/// Lets a closed stdout end the process quietly, as `ls | head` does: Rust ignores SIGPIPE, so
/// `reinbot … | head` would otherwise panic in `println!`. A command that `serves` keeps
/// ignoring it, so a client that hangs up is an error on that connection, not the end.
/// Call it once at start-up, before any thread is spawned.
pub fn default_sigpipe(serves: bool) {
    if !serves {
        // SAFETY: called once at start-up, before any thread is spawned; SIG_DFL is a valid
        // disposition for SIGPIPE.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
}

#[derive(Args, Clone)]
pub struct StudyArgs {
    /// Output folder (dataset, runs, tables, plots).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Data recipe: tiny, demo, articulated, two_mode, calvin, paper or a TOML file.
    #[arg(long, default_value = "demo")]
    pub recipe: RecipeSource,
    /// Train on this dataset (e.g. recipe demos merged with `collect --policy` rollouts;
    /// copied, then rewarded) instead of collecting the recipe, which still names the tasks.
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Model preset (`small` or `paper` with cameras need CPU hours per row).
    #[arg(long, value_enum, default_value_t = Preset::Tiny)]
    pub preset: Preset,
    /// Pre-training steps on all data.
    #[arg(long, default_value_t = 3000)]
    pub pretrain_steps: usize,
    /// Fine-tuning steps on the annotated episodes.
    #[arg(long, default_value_t = 1000)]
    pub finetune_steps: usize,
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Evaluation chains per variant.
    #[arg(long, default_value_t = 50)]
    pub chains: usize,
    #[arg(long, default_value_t = 240)]
    pub ep_len: u32,
    /// Tasks per chain (CALVIN: 5; 1 gives single-task success rates).
    #[arg(long, default_value_t = reinbot_eval::CALVIN_CHAIN_LEN)]
    pub chain_len: usize,
    /// The table layout evaluation chains run in (a recipe's parts choose where data is
    /// collected).
    #[arg(long, value_enum, default_value_t = SceneName::A)]
    pub eval_scene: SceneName,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run the whole study once per seed (each under OUT/seed-N: its own episodes, training and
    /// chains) and pool them into one table; replaces --seed.
    #[arg(long, value_delimiter = ',')]
    pub seeds: Vec<u64>,
    #[arg(long, default_value_t = 10)]
    pub envs: usize,
    /// How predicted chunks become actions. Ensemble is the default because re-planning every
    /// step hesitates where the data hesitates (`turn_on_led`, 30 clean demos, tiny GR-1:
    /// first 0/16, ensemble 16/16).
    #[arg(long, value_enum, default_value_t = ChunkExecution::Ensemble)]
    pub execution: ChunkExecution,
    /// Collect and evaluate these tasks only (comma-separated; default: the recipe's, else
    /// all 33). Chains of five need at least five task categories.
    #[arg(long, value_delimiter = ',')]
    pub tasks: Vec<Task>,
    /// Run only the rows whose name contains one of these (case-insensitive), separated by
    /// commas, or by semicolons where a pattern holds a comma: `--rows "GR-1 (all;(dense, full)"`;
    /// a part of one row's name is taken whole: `--rows "(dense, full, value)"`.
    #[arg(long)]
    pub rows: Option<String>,
    /// Cameras the networks use: `none` (proprio + language; the simulator's drawer, door,
    /// button and switch stay where they are) or comma-separated keys, e.g.
    /// `observation.images.static,observation.images.gripper` (CPU hours per row).
    #[arg(long, default_value = "none")]
    pub cameras: reinbot_core::CameraChoice,
    /// The networks also read the scene-state token (the dataset's
    /// `observation.environment_state`; `train --scene-state`).
    #[arg(long)]
    pub scene_state: bool,
    /// How the dataset is rewarded (`ranked`: physical-unit smoothness and a completion term
    /// that ranks behaviour; `paper`: the paper's weights).
    #[arg(long, value_enum, default_value_t = RewardPreset::Ranked)]
    pub rewards: RewardPreset,
    /// Reward the dataset with this config instead (TOML, fields of RewardConfig, e.g.
    /// `configs/reward_ranked.toml` edited); the table's header then says `custom`.
    #[arg(long, conflicts_with = "rewards")]
    pub reward_config: Option<std::path::PathBuf>,
    /// Recollect the dataset and retrain everything.
    #[arg(long)]
    pub force: bool,
    /// Where the rows train and act: `cpu`, `wgpu[:N]`, `vulkan[:N]` or `cuda[:N]` (the GPU backends
    /// are cargo features; `reinbot devices` lists what this build and machine offer).
    #[arg(long, default_value = "cpu")]
    pub device: reinbot_core::Devices,
}

impl StudyArgs {
    pub fn config(&self) -> Result<StudyConfig> {
        Ok(StudyConfig {
            recipe: self.recipe.clone(),
            dataset: self.dataset.clone(),
            preset: self.preset,
            pretrain_steps: self.pretrain_steps,
            finetune_steps: self.finetune_steps,
            batch: self.batch,
            chains: self.chains,
            ep_len: self.ep_len,
            chain_len: self.chain_len,
            eval_scene: self.eval_scene,
            seed: self.seed,
            envs: self.envs,
            execution: self.execution,
            tasks: self.tasks.clone(),
            cameras: self.cameras.clone(),
            scene_state: self.scene_state,
            force: self.force,
            progress: true,
            device: self.device.clone(),
            gifs: 2,
            command: std::env::args().collect::<Vec<_>>().join(" "),
            rewards: RewardConfig::resolve(self.reward_config.as_deref(), self.rewards)?,
        })
    }
}

/// Runs the rows of `study` that `--rows` selects, writing under `--out` (default the
/// study's), and prints the table.
pub fn run_table(study: &crate::Study, args: &StudyArgs) -> Result<()> {
    let rows = select_rows(study.rows.clone(), &args.rows)?;
    let out = args.out.clone().unwrap_or_else(|| study.out.clone());
    run_rows(&study.title, &rows, &args.config()?, &args.seeds, &out)
}

/// The rows whose name contains one of `patterns` (`--rows`); an error listing every row's
/// name when none does.
pub fn select_rows(rows: Vec<Row>, patterns: &Option<String>) -> Result<Vec<Row>> {
    let names: Vec<String> = rows.iter().map(|r| r.name.clone()).collect();
    let patterns = row_patterns(patterns.as_deref().unwrap_or(""), &names);
    crate::rows::select(rows, &patterns).ok_or_else(|| {
        StudyError::Config(format!(
            "--rows {patterns:?} matches none of the rows: {}",
            names.join("; ")
        ))
    })
}

/// `--rows`' patterns: split on semicolons when there are any; else the whole argument where
/// a row's name contains it (`--rows "(dense, full, value)"`), or its comma-separated parts.
fn row_patterns(arg: &str, names: &[String]) -> Vec<String> {
    let whole = arg.trim().to_lowercase();
    let separator = if arg.contains(';') {
        ';'
    } else if !whole.is_empty() && names.iter().any(|n| n.to_lowercase().contains(&whole)) {
        return vec![arg.trim().to_string()];
    } else {
        ','
    };
    arg.split(separator)
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .map(String::from)
        .collect()
}

/// Runs `rows` under `cfg`, once or once per seed, and prints the table.
pub fn run_rows(
    title: &str,
    rows: &[Row],
    cfg: &StudyConfig,
    seeds: &[u64],
    out: &Path,
) -> Result<()> {
    let (markdown, seconds) = if seeds.is_empty() {
        let o = run_study(title, rows, cfg, out)?;
        (o.markdown, o.seconds)
    } else {
        let o = run_seeded_study(title, rows, cfg, seeds, out)?;
        (o.markdown, o.seconds)
    };
    println!("{markdown}");
    println!("{seconds:.0} s; tables and plots in {}", out.display());
    Ok(())
}

/// `reinbot-lab run two_mode`: return conditioning where imitation fails most of the time.
#[derive(Args, Clone)]
pub struct TwoModeArgs {
    /// Output folder (dataset, runs, tables) [default: the study's].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Data recipe [default: the study's `recipe`, else the built-in `two_mode`: open_drawer,
    /// 12 clean demos and 20 that run the closing motion, all annotated].
    #[arg(long)]
    pub recipe: Option<RecipeSource>,
    /// Seeds: each collects its own episodes, trains every row and evaluates it.
    #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
    pub seeds: Vec<u64>,
    /// Training steps on all (annotated) data (at 1,500, value conditioning still ran the
    /// failing motion in 30% of one seed's episodes out of nine).
    #[arg(long, default_value_t = 3000)]
    pub steps: usize,
    #[arg(long, default_value_t = 16)]
    pub batch: usize,
    /// Evaluation episodes per row and seed.
    #[arg(long, default_value_t = 40)]
    pub episodes: usize,
    /// Steps an evaluation episode may take before it counts as failed [default: the study's
    /// `ep_len`, else 240].
    #[arg(long)]
    pub ep_len: Option<u32>,
    /// How the data are rewarded [default: the study's `rewards`, else `paper`].
    #[arg(long, value_enum)]
    pub rewards: Option<RewardPreset>,
    /// Reward the data with this config instead (TOML, fields of RewardConfig).
    #[arg(long, conflicts_with = "rewards")]
    pub reward_config: Option<PathBuf>,
    /// Run only the rows whose name contains one of these (case-insensitive; separated as
    /// for the tables' `--rows`).
    #[arg(long)]
    pub rows: Option<String>,
    /// Recollect the datasets and retrain everything.
    #[arg(long)]
    pub force: bool,
    /// Where the rows train and act (as `run --device`).
    #[arg(long, default_value = "cpu")]
    pub device: reinbot_core::Devices,
}

impl TwoModeArgs {
    /// Tiny, proprio + language only (the drawer sits where it always does), single tasks;
    /// rewarded by `--reward-config`, else `--rewards`, else the study's `rewards`, else
    /// the paper's config.
    pub fn config(&self, study_rewards: Option<RewardPreset>) -> Result<StudyConfig> {
        // The paper's reward by default: value conditioning 1.00 on two_mode, 0.67 under `ranked`.
        let preset = self
            .rewards
            .or(study_rewards)
            .unwrap_or(RewardPreset::Paper);
        let rewards = RewardConfig::resolve(self.reward_config.as_deref(), preset)?;
        Ok(StudyConfig {
            recipe: self
                .recipe
                .clone()
                .unwrap_or(reinbot_data::collect::BuiltInRecipe::TwoMode.into()),
            preset: Preset::Tiny,
            pretrain_steps: self.steps,
            finetune_steps: 0,
            batch: self.batch,
            chains: self.episodes,
            ep_len: self.ep_len.unwrap_or(240),
            chain_len: 1,
            envs: 10,
            cameras: reinbot_core::CameraChoice::NoVision,
            rewards,
            force: self.force,
            progress: true,
            device: self.device.clone(),
            gifs: 1,
            command: std::env::args().collect::<Vec<_>>().join(" "),
            ..StudyConfig::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    fn table1() -> Vec<Row> {
        crate::Study::load("table1").unwrap().rows
    }

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        study: StudyArgs,
    }

    /// `--reward-config` rewards the study's data with a file's config; `--rewards` names a
    /// preset; the two exclude each other, and a bad file is named in the error.
    #[test]
    fn a_study_takes_its_rewards_from_a_preset_or_a_config_file() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("rewards.toml");
        std::fs::write(
            &file,
            "weights = [0.1, 0.1, 5e-6, 5.0]\nsmoothness = \"physical\"\n",
        )
        .unwrap();
        let parse = |args: &[&str]| {
            Cli::try_parse_from(std::iter::once("study").chain(args.iter().copied()))
        };
        let from_file = parse(&["--reward-config", file.to_str().unwrap()]).unwrap();
        let rewards = from_file.study.config().unwrap().rewards;
        assert_eq!(rewards.weights, [0.1, 0.1, 5e-6, 5.0]);
        assert_eq!(
            rewards.smoothness,
            reinbot_reward::reward::SmoothnessUnits::Physical
        );
        let preset = parse(&["--rewards", "untimed"]).unwrap();
        assert_eq!(
            preset.study.config().unwrap().rewards,
            RewardConfig::preset(RewardPreset::Untimed)
        );
        assert!(parse(&["--rewards", "paper", "--reward-config", "x.toml"]).is_err());
        std::fs::write(&file, "weights = \"heavy\"\n").unwrap();
        let err = from_file.study.config().unwrap_err().to_string();
        assert!(
            err.contains("rewards.toml") && err.contains("RewardConfig"),
            "{err}"
        );
    }

    #[test]
    fn row_patterns_split_on_semicolons_or_commas_unless_the_whole_argument_names_a_row() {
        let names: Vec<String> = table1().into_iter().map(|r| r.name).collect();
        assert_eq!(row_patterns("GR-1,full)", &names), ["GR-1", "full)"]);
        assert_eq!(
            row_patterns("GR-1 (all; (dense, full) ;", &names),
            ["GR-1 (all", "(dense, full)"]
        );
        // One row's whole name, commas and all, is one pattern.
        assert_eq!(
            row_patterns("(dense, full, success)", &names),
            ["(dense, full, success)"]
        );
        let rows = select_rows(table1(), &Some("(dense, full);(sparse, value)".into())).unwrap();
        let names: Vec<&str> = rows.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["ReinboT (dense, full)", "ReinboT (sparse, value)"]);
        assert!(select_rows(table1(), &Some("nothing".into())).is_err());
    }
}

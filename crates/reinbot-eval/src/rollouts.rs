//! Rollouts of a learned policy as a dataset: the paper's low-quality data is a trained policy
//! acting in the evaluation scene under Gaussian action noise (0.05, 0.1, 0.15), every step
//! recorded and each subtask stored as an episode, failures kept. Unlike noise on a
//! closed-loop expert, a weak policy's failures depend on the state (it stalls, goes the wrong
//! way, overshoots), so imitating them costs something.

use std::path::Path;

use reinbot_core::{SceneName, Source};
use reinbot_data::collect::Recorder;
use reinbot_data::episode::EpisodeMeta;
use reinbot_data::lerobot::{DatasetWriter, WriteSummary, WriterOptions};
use reinbot_sim::config::SimConfig;
use reinbot_sim::env::Observation;
use reinbot_sim::tasks::Task;
use serde::{Deserialize, Serialize};

use crate::harness::{EvalConfig, StepRecorder, evaluate_recorded};
use crate::policy::{ACTION_DIM, Policy};
use crate::{EvalError, EvalResults};

/// What to roll out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RolloutConfig {
    /// Chains per noise level.
    pub chains: usize,
    /// One pass over fresh chains per level (the paper: 0.05, 0.1, 0.15).
    pub noise_levels: Vec<f32>,
    pub scene: SceneName,
    /// Seeds the chains (not the evaluation's chains of the same seed) and the noise.
    pub seed: u64,
    /// Chains from these tasks only (empty: all).
    pub tasks: Vec<reinbot_sim::Task>,
    /// Steps per subtask before it counts as failed.
    pub ep_len: u32,
    /// Environments stepped together.
    pub envs: usize,
    pub progress: bool,
    /// Store the cameras as MP4 encoded this way (else PNG frames in the parquet).
    pub video: Option<reinbot_data::video::VideoOptions>,
}

impl Default for RolloutConfig {
    fn default() -> Self {
        Self {
            chains: 50,
            noise_levels: vec![0.05, 0.1, 0.15],
            scene: SceneName::D,
            seed: 0,
            tasks: Vec::new(),
            ep_len: 240,
            envs: 10,
            progress: false,
            video: None,
        }
    }
}

/// What a rollout collection wrote.
#[derive(Debug, Clone, Serialize)]
pub struct RolloutSummary {
    #[serde(flatten)]
    pub written: WriteSummary,
    /// Subtask episodes that succeeded.
    pub successes: usize,
    /// The harness's numbers per noise level.
    pub per_level: Vec<EvalResults>,
}

/// Keeps the chains' steps and writes each subtask as an episode when it ends.
struct DatasetRecorder<'a> {
    writer: &'a mut DatasetWriter,
    scene: SceneName,
    noise: f32,
    /// The steps of each chain's current subtask, by chain index.
    runs: Vec<Recorder>,
    successes: usize,
}

impl StepRecorder for DatasetRecorder<'_> {
    fn step(
        &mut self,
        chain: usize,
        obs: &Observation,
        action: &[f32; ACTION_DIM],
        _plan: Option<&crate::policy::Plan>,
    ) {
        if self.runs.len() <= chain {
            self.runs
                .resize_with(chain + 1, || Recorder::new(self.scene));
        }
        self.runs[chain].record_observed(obs, action);
    }

    fn subtask_end(&mut self, chain: usize, task: Task, success: bool) -> Result<(), EvalError> {
        let Some(run) = self.runs.get_mut(chain) else {
            return Ok(());
        };
        let steps = run.len();
        let run = std::mem::replace(run, Recorder::new(self.scene));
        if steps < 2 {
            return Ok(());
        }
        let meta = EpisodeMeta {
            source: Source::Rollout,
            sim_task: task.name(),
            noise: self.noise,
            success,
            subgoals: Vec::new(),
            scene: self.scene,
        };
        // Stored without an instruction, as the paper's rollouts are.
        let episode = run.episode(0, steps, String::new(), meta);
        self.writer.add(&episode)?;
        self.successes += success as usize;
        Ok(())
    }
}

/// The chain seed of noise level `level`: apart from the evaluation's chains under the same
/// seed, and from the other levels'.
pub fn rollout_chain_seed(seed: u64, level: usize) -> u64 {
    seed ^ 0x0a11_0075 ^ ((level as u64) << 32)
}

/// Runs `policy` through `cfg.chains` chains per noise level in `cfg.scene` and writes every
/// subtask as an unannotated `rollout` episode to `out` (atomically: a crash leaves no partial
/// dataset there).
pub fn collect_rollouts(
    policy: &mut dyn Policy,
    name: &str,
    sim: &SimConfig,
    cfg: &RolloutConfig,
    out: &Path,
    overwrite: bool,
) -> Result<RolloutSummary, EvalError> {
    if cfg.noise_levels.is_empty() || cfg.chains == 0 {
        return Err(EvalError::Config(
            "rollouts need at least one chain and one noise level".into(),
        ));
    }
    let mut writer = DatasetWriter::create(
        out,
        WriterOptions {
            fps: sim.control_hz.round() as u32,
            overwrite,
            video: cfg.video.clone(),
            embodiment: Some(reinbot_data::collect::sim_embodiment()),
            ..Default::default()
        },
    )?;
    let mut per_level = Vec::new();
    let mut successes = 0;
    for (k, &noise) in cfg.noise_levels.iter().enumerate() {
        let eval = EvalConfig {
            chains: cfg.chains,
            seed: rollout_chain_seed(cfg.seed, k),
            ep_len: cfg.ep_len,
            scene: cfg.scene,
            envs: cfg.envs,
            progress: cfg.progress,
            tasks: cfg.tasks.clone(),
            action_noise: noise,
            ..EvalConfig::default()
        };
        let mut recorder = DatasetRecorder {
            writer: &mut writer,
            scene: cfg.scene,
            noise,
            runs: Vec::new(),
            successes: 0,
        };
        let r = evaluate_recorded(policy, name, sim, &eval, Some(&mut recorder))?;
        successes += recorder.successes;
        per_level.push(r);
    }
    let written = writer.finish()?;
    Ok(RolloutSummary {
        written,
        successes,
        per_level,
    })
}

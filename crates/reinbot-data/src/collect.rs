//! `reinbot collect`: a mixed-quality dataset from the simulator, following a recipe.
//!
//! A recipe (TOML) lists parts: annotated expert demos (from the home pose, and the subtasks of
//! expert chains), noisy rollouts at several action-noise levels (failures kept, with their
//! success flag), scripted systematic failures, and unlabeled play (expert-executed task chains
//! stored without instructions, cut into episodes). Episodes are generated in
//! parallel, written in a fixed order, so the same seed gives the same dataset whatever the
//! number of workers.

use std::path::{Path, PathBuf};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use reinbot_core::{FailureMode, Preset, SceneName, Shard, Variant};
use reinbot_sim::{
    ACTION_DIM, ChainSampler, Detours, Env, ExpertEpisode, ExpertStyle, Observation, SimConfig,
    Task, prepare, run_detours, run_expert, run_failure,
};
use serde::{Deserialize, Serialize};

use crate::DataError;
use crate::episode::{
    ACTION, Column, DONE, ENV_STATE, Episode, EpisodeMeta, STATE, SUCCESS, Source,
};
use crate::lerobot::{DatasetWriter, WriteSummary, WriterOptions};

pub use reinbot_core::columns::{GRIPPER_CAMERA, STATIC_CAMERA};

/// A collection recipe.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    #[serde(default)]
    pub seed: u64,
    /// Simulator settings (defaults when absent).
    #[serde(default)]
    pub sim: SimConfig,
    /// Table layouts every part is collected in, each part's counts once per scene (empty:
    /// `sim.scene` alone). CALVIN's split: `["A", "B", "C"]`, evaluation on D.
    #[serde(default)]
    pub scenes: Vec<SceneName>,
    /// Where the noisy rollouts and the scripted failures are collected instead (empty: as
    /// `scenes`). The paper's low-quality data comes from the evaluation scene: `["D"]`.
    #[serde(default)]
    pub low_quality_scenes: Vec<SceneName>,
    /// Tasks to collect, by name (empty: all).
    #[serde(default)]
    pub tasks: Vec<Task>,
    /// Annotated expert demos per task (noise 0).
    #[serde(default)]
    pub expert_per_task: usize,
    /// Spread of expert styles, 0 (clean) to 1 (slow, hesitant, indirect, jerky).
    #[serde(default = "default_sloppiness")]
    pub sloppiness: f32,
    /// Noisy rollouts per task at each level in `noise_levels`.
    #[serde(default)]
    pub noisy_per_task: usize,
    #[serde(default = "default_noise_levels")]
    pub noise_levels: Vec<f32>,
    /// Scripted failures per task for each mode in `failure_modes` (source `failed`): the
    /// expert stalls, misses or runs the sibling task's motion from the same kind of start.
    #[serde(default)]
    pub failed_per_task: usize,
    #[serde(default = "default_failure_modes")]
    pub failure_modes: Vec<FailureMode>,
    /// Expert demos with detours per task (source `detour`): before some moves the arm backs
    /// away and comes back, so good and bad actions are taken from the same states.
    #[serde(default)]
    pub detour_per_task: usize,
    /// How often and how far those demos back away.
    #[serde(default = "default_detours")]
    pub detours: Detours,
    /// Expert chains (5 of the recipe's tasks each, CALVIN's protocol) whose subtasks are
    /// stored as annotated expert demos, each starting where the previous one ended: the starts
    /// a policy meets from the second task of an evaluation chain on. Their own chain seed, so
    /// they are not the evaluation's chains.
    #[serde(default)]
    pub expert_chains: usize,
    /// Play chains (5 tasks each) recorded without instructions.
    #[serde(default)]
    pub play_chains: usize,
    /// Play chains are cut into episodes of at most this many steps.
    #[serde(default = "default_play_len")]
    pub play_episode_len: usize,
    /// Sources whose episodes keep their instruction; the others are stored unannotated, as
    /// the paper's low-quality data is (fine-tuning then sees only these). Default: the clean
    /// expert demonstrations.
    #[serde(default = "default_annotated")]
    pub annotated: Vec<Source>,
    /// A learned policy's noisy rollouts as the low-quality part (the paper's CALVIN setting):
    /// a weak policy trained briefly on the parts above, rolled out through chains. Collected by
    /// `reinbot collect` and the studies (`reinbot_study::collect_recipe`), which can train;
    /// [`collect`] itself writes the parts above only.
    #[serde(default)]
    pub policy_rollouts: Option<PolicyRollouts>,
}

/// How a recipe's policy rollouts are made: which policy is trained on the recipe's other parts,
/// and how it acts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyRollouts {
    /// Network size of the weak policy.
    #[serde(default = "default_rollout_preset")]
    pub preset: Preset,
    /// What it is (the paper's rollouts came from RoboFlamingo, an imitation policy).
    #[serde(default = "default_rollout_variant")]
    pub variant: Variant,
    /// Training steps: few, so that the policy is weak.
    pub train_steps: usize,
    #[serde(default = "default_rollout_batch")]
    pub batch: usize,
    /// Model camera keys it sees, or `["none"]` for proprio + language (empty: every camera).
    #[serde(default)]
    pub cameras: reinbot_core::CameraChoice,
    /// Where it acts (the paper: the evaluation scene D).
    #[serde(default = "default_rollout_scene")]
    pub scene: SceneName,
    /// Chains per noise level; each subtask of a chain is one unannotated `rollout` episode,
    /// failures kept.
    pub chains: usize,
    #[serde(default = "default_rollout_noise")]
    pub noise_levels: Vec<f32>,
    /// Steps per subtask before it counts as failed.
    #[serde(default = "default_rollout_ep_len")]
    pub ep_len: u32,
}

impl PolicyRollouts {
    fn validate(&self) -> Result<(), DataError> {
        let field = |name: &str, why: &str| {
            Err(DataError::Invalid(format!(
                "recipe field `policy_rollouts.{name}`: {why}"
            )))
        };
        if self.train_steps == 0 || self.batch == 0 {
            return field("train_steps` / `batch", "must be at least 1");
        }
        if self.chains == 0 || self.ep_len == 0 {
            return field("chains` / `ep_len", "must be at least 1");
        }
        if self.noise_levels.is_empty() {
            return field(
                "noise_levels",
                "give at least one level, e.g. [0.05, 0.1, 0.15]",
            );
        }
        if let Some(n) = self
            .noise_levels
            .iter()
            .find(|n| !(n.is_finite() && **n >= 0.0))
        {
            return field("noise_levels", &format!("{n} is not a finite number ≥ 0"));
        }
        Ok(())
    }
}

fn default_rollout_preset() -> Preset {
    Preset::Tiny
}
fn default_rollout_variant() -> Variant {
    Variant::Gr1
}
fn default_rollout_batch() -> usize {
    32
}
fn default_rollout_scene() -> SceneName {
    SceneName::D
}
fn default_rollout_noise() -> Vec<f32> {
    vec![0.05, 0.1, 0.15]
}
fn default_rollout_ep_len() -> u32 {
    240
}

fn default_sloppiness() -> f32 {
    0.5
}
fn default_noise_levels() -> Vec<f32> {
    vec![0.05, 0.1, 0.15, 0.5]
}
fn default_failure_modes() -> Vec<FailureMode> {
    FailureMode::ALL.to_vec()
}
fn default_detours() -> Detours {
    Detours {
        probability: 0.5,
        length: 0.06,
    }
}
fn default_play_len() -> usize {
    120
}
fn default_annotated() -> Vec<Source> {
    vec![Source::Expert]
}

/// A built-in recipe: the file of its name in `recipes/`, compiled in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BuiltInRecipe {
    /// A few tasks and episodes, for tests.
    Tiny,
    /// The one-command demo's mixed data.
    Demo,
    /// The eight articulated-object tasks.
    Articulated,
    /// Succeed or fail from the same start.
    TwoMode,
    /// Clean demos and demos that back away before some moves and come back.
    Detours,
    /// The paper's CALVIN setting at 2-core size.
    Calvin,
    /// About 50 annotated demos per task.
    Paper,
}

impl BuiltInRecipe {
    pub const ALL: [BuiltInRecipe; 7] = [
        BuiltInRecipe::Tiny,
        BuiltInRecipe::Demo,
        BuiltInRecipe::Articulated,
        BuiltInRecipe::TwoMode,
        BuiltInRecipe::Detours,
        BuiltInRecipe::Calvin,
        BuiltInRecipe::Paper,
    ];

    pub fn name(self) -> &'static str {
        match self {
            BuiltInRecipe::Tiny => "tiny",
            BuiltInRecipe::Demo => "demo",
            BuiltInRecipe::Articulated => "articulated",
            BuiltInRecipe::TwoMode => "two_mode",
            BuiltInRecipe::Detours => "detours",
            BuiltInRecipe::Calvin => "calvin",
            BuiltInRecipe::Paper => "paper",
        }
    }

    /// The recipe's TOML text, as in `recipes/NAME.toml`.
    pub fn text(self) -> &'static str {
        match self {
            BuiltInRecipe::Tiny => include_str!("../../../recipes/tiny.toml"),
            BuiltInRecipe::Demo => include_str!("../../../recipes/demo.toml"),
            BuiltInRecipe::Articulated => include_str!("../../../recipes/articulated.toml"),
            BuiltInRecipe::TwoMode => include_str!("../../../recipes/two_mode.toml"),
            BuiltInRecipe::Detours => include_str!("../../../recipes/detours.toml"),
            BuiltInRecipe::Calvin => include_str!("../../../recipes/calvin.toml"),
            BuiltInRecipe::Paper => include_str!("../../../recipes/paper.toml"),
        }
    }

    pub fn recipe(self) -> Recipe {
        let file = format!("recipes/{}.toml", self.name());
        // Compiled-in text, parsed by a test (`every_built_in_recipe_is_its_file`).
        Recipe::from_toml_str(self.text(), &file).expect("built-in recipe")
    }

    pub fn from_name(name: &str) -> Option<BuiltInRecipe> {
        BuiltInRecipe::ALL.into_iter().find(|r| r.name() == name)
    }

    /// Every built-in name, comma-separated, for help and errors.
    pub fn names() -> String {
        BuiltInRecipe::ALL.map(BuiltInRecipe::name).join(", ")
    }
}

/// Where a recipe comes from, as a flag or a config spells it: a built-in name, else a path
/// to a recipe TOML file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "String", into = "String")]
pub enum RecipeSource {
    BuiltIn(BuiltInRecipe),
    File(PathBuf),
}

impl RecipeSource {
    /// The recipe, read and validated; a file that does not exist is an error that lists the
    /// built-in names.
    pub fn load(&self) -> Result<Recipe, DataError> {
        match self {
            RecipeSource::BuiltIn(r) => Ok(r.recipe()),
            RecipeSource::File(path) if !path.exists() => Err(DataError::Invalid(format!(
                "no built-in recipe `{}` (have {}) and no such file",
                path.display(),
                BuiltInRecipe::names()
            ))),
            RecipeSource::File(path) => Recipe::from_toml(path),
        }
    }
}

impl From<BuiltInRecipe> for RecipeSource {
    fn from(r: BuiltInRecipe) -> RecipeSource {
        RecipeSource::BuiltIn(r)
    }
}

impl From<String> for RecipeSource {
    fn from(text: String) -> RecipeSource {
        match BuiltInRecipe::from_name(&text) {
            Some(r) => RecipeSource::BuiltIn(r),
            None => RecipeSource::File(PathBuf::from(text)),
        }
    }
}

impl std::str::FromStr for RecipeSource {
    type Err = std::convert::Infallible;

    fn from_str(text: &str) -> Result<RecipeSource, Self::Err> {
        Ok(RecipeSource::from(text.to_string()))
    }
}

impl std::fmt::Display for RecipeSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RecipeSource::BuiltIn(r) => f.pad(r.name()),
            RecipeSource::File(path) => f.pad(&path.display().to_string()),
        }
    }
}

impl From<RecipeSource> for String {
    fn from(source: RecipeSource) -> String {
        source.to_string()
    }
}

impl Recipe {
    /// A built-in recipe (see [`BuiltInRecipe`]).
    pub fn built_in(which: BuiltInRecipe) -> Recipe {
        which.recipe()
    }

    pub fn from_toml(path: &Path) -> Result<Recipe, DataError> {
        let text = std::fs::read_to_string(path).map_err(crate::io_error(path))?;
        Recipe::from_toml_str(&text, &path.display().to_string())
    }

    /// A recipe from TOML text, validated; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Recipe, DataError> {
        let recipe: Recipe =
            toml::from_str(text).map_err(|e| DataError::Invalid(format!("{file}: {e}")))?;
        recipe
            .job_count()
            .map_err(|e| DataError::Invalid(format!("{file}: {e}")))?;
        Ok(recipe)
    }

    /// How many collection jobs the recipe asks for (an episode each, a chain each for expert
    /// and play chains), after checking its fields: known tasks, a valid simulator, finite
    /// noise, and no more than [`Recipe::MAX_JOBS`] jobs (a count that would not fit in memory
    /// is refused before any job is planned).
    pub fn job_count(&self) -> Result<usize, DataError> {
        self.sim.validate()?;
        let tasks = self.task_list().len();
        let finite = |v: f32| v.is_finite() && v >= 0.0;
        if !finite(self.sloppiness) {
            return Err(DataError::Invalid(format!(
                "recipe field `sloppiness`: {} is not a finite number ≥ 0",
                self.sloppiness
            )));
        }
        if let Some(n) = self.noise_levels.iter().find(|n| !finite(**n)) {
            return Err(DataError::Invalid(format!(
                "recipe field `noise_levels`: {n} is not a finite number ≥ 0"
            )));
        }
        self.detours
            .validate("detours")
            .map_err(|e| DataError::Invalid(format!("recipe field {e}")))?;
        if self.play_chains > 0 && self.play_episode_len == 0 {
            return Err(DataError::Invalid(
                "recipe field `play_episode_len`: must be at least 1".into(),
            ));
        }
        if let Some(p) = &self.policy_rollouts {
            p.validate()?;
        }
        let (clean, low) = (self.scene_list().len(), self.low_quality_scene_list().len());
        let per_task = [
            self.expert_per_task.checked_mul(clean),
            self.noisy_per_task
                .checked_mul(self.noise_levels.len())
                .and_then(|n| n.checked_mul(low)),
            self.failed_per_task
                .checked_mul(self.failure_modes.len())
                .and_then(|n| n.checked_mul(low)),
            self.detour_per_task.checked_mul(low),
        ];
        let count = per_task
            .into_iter()
            .try_fold(0usize, |sum, n| sum.checked_add(n?.checked_mul(tasks)?))
            .and_then(|n| n.checked_add(self.expert_chains.checked_mul(clean)?))
            .and_then(|n| n.checked_add(self.play_chains.checked_mul(clean)?))
            .filter(|n| *n <= Recipe::MAX_JOBS);
        count.ok_or_else(|| {
            DataError::Invalid(format!(
                "the recipe asks for more than {} jobs (episodes and chains)",
                Recipe::MAX_JOBS
            ))
        })
    }

    /// The scenes the clean parts (expert demos and chains, play) are collected in.
    pub fn scene_list(&self) -> Vec<SceneName> {
        if self.scenes.is_empty() {
            vec![self.sim.scene]
        } else {
            self.scenes.clone()
        }
    }

    /// The scenes the noisy rollouts and scripted failures are collected in.
    pub fn low_quality_scene_list(&self) -> Vec<SceneName> {
        if self.low_quality_scenes.is_empty() {
            self.scene_list()
        } else {
            self.low_quality_scenes.clone()
        }
    }

    /// The most collection jobs one recipe may ask for.
    pub const MAX_JOBS: usize = 10_000_000;

    /// The tasks to collect: `tasks`, else all.
    pub fn task_list(&self) -> Vec<Task> {
        if self.tasks.is_empty() {
            Task::all()
        } else {
            self.tasks.clone()
        }
    }

    fn jobs(&self) -> Result<Vec<Job>, DataError> {
        let count = self.job_count()?;
        let tasks = self.task_list();
        let mut jobs = Vec::with_capacity(count);
        let (clean, low) = (self.scene_list(), self.low_quality_scene_list());
        for &scene in &clean {
            for t in &tasks {
                for _ in 0..self.expert_per_task {
                    let work = Work::Demo {
                        task: *t,
                        noise: 0.0,
                    };
                    jobs.push(Job { scene, work });
                }
            }
        }
        for &scene in &low {
            for &noise in &self.noise_levels {
                for t in &tasks {
                    for _ in 0..self.noisy_per_task {
                        let work = Work::Demo { task: *t, noise };
                        jobs.push(Job { scene, work });
                    }
                }
            }
            for &mode in &self.failure_modes {
                for t in &tasks {
                    for _ in 0..self.failed_per_task {
                        let work = Work::Failure { task: *t, mode };
                        jobs.push(Job { scene, work });
                    }
                }
            }
            for t in &tasks {
                for _ in 0..self.detour_per_task {
                    jobs.push(Job {
                        scene,
                        work: Work::Detour { task: *t },
                    });
                }
            }
        }
        // Chains are numbered across scenes, so that each scene records other chains.
        for (k, &scene) in clean.iter().enumerate() {
            for c in 0..self.expert_chains {
                let chain = (k * self.expert_chains + c) as u64;
                jobs.push(Job {
                    scene,
                    work: Work::Chain { chain },
                });
            }
        }
        for (k, &scene) in clean.iter().enumerate() {
            for c in 0..self.play_chains {
                let chain = (k * self.play_chains + c) as u64;
                jobs.push(Job {
                    scene,
                    work: Work::Play { chain },
                });
            }
        }
        Ok(jobs)
    }
}

/// One collection job: what to record, and in which scene.
#[derive(Debug, Clone, Copy)]
struct Job {
    scene: SceneName,
    work: Work,
}

#[derive(Debug, Clone, Copy)]
enum Work {
    Demo { task: Task, noise: f32 },
    Failure { task: Task, mode: FailureMode },
    Detour { task: Task },
    Chain { chain: u64 },
    Play { chain: u64 },
}

/// The seeds of the chain samplers: play and annotated chains differ from each other and from
/// the evaluation's (seeded with the study's seed itself).
const PLAY_CHAIN_SEED: u64 = 0x5eed;
const EXPERT_CHAIN_SEED: u64 = 0xa770_c4a1;
/// Tasks per recorded chain (CALVIN's).
const CHAIN_LEN: usize = 5;

/// One task of a recorded chain: its steps `start..end` of the recording.
struct ChainPart {
    task: Task,
    start: usize,
    end: usize,
    out: ExpertEpisode,
}

/// Runs the expert through `chain` from its start state, recording every step, until a task
/// fails or is not applicable. Each task ends at its success, as in evaluation.
fn run_chain(
    recipe: &Recipe,
    env: &mut Env,
    chain: &reinbot_sim::chain::Chain,
    rng: &mut ChaCha8Rng,
    rec: &mut Recorder,
) -> Result<(Vec<ChainPart>, bool), DataError> {
    let ep_len = env.config().ep_len;
    env.reset_to(&chain.initial);
    let mut parts = Vec::new();
    for &task in &chain.tasks {
        let start = rec.len();
        let style = ExpertStyle::sample(rng, recipe.sloppiness, 0.0);
        match run_expert(env, task, style, rng.random(), ep_len, true, |env, a| {
            rec.record(env, a)
        }) {
            Ok(out) => {
                let success = out.success;
                parts.push(ChainPart {
                    task,
                    start,
                    end: rec.len(),
                    out,
                });
                if !success {
                    return Ok((parts, false));
                }
            }
            Err(reinbot_sim::SimError::NotApplicable { .. }) => return Ok((parts, false)),
            Err(e) => return Err(e.into()),
        }
    }
    Ok((parts, true))
}

/// What a collection produced and how fast.
#[derive(Debug, Clone, Serialize)]
pub struct CollectSummary {
    #[serde(flatten)]
    pub written: WriteSummary,
    pub seconds: f64,
    pub frames_per_s: f64,
    pub successes: usize,
}

/// Records a run step by step (the observation before each action, and the action) and
/// cuts episodes out of it: the simulator's recording format, shared by collection and by
/// rollouts of a learned policy.
pub struct Recorder {
    scene: SceneName,
    state: Vec<f32>,
    env_state: Vec<f32>,
    actions: Vec<f32>,
    static_frames: Vec<reinbot_sim::Image>,
    gripper_frames: Vec<reinbot_sim::Image>,
}

impl Recorder {
    /// An empty recording of a run in `scene`.
    pub fn new(scene: SceneName) -> Self {
        Self {
            scene,
            state: Vec::new(),
            env_state: Vec::new(),
            actions: Vec::new(),
            static_frames: Vec::new(),
            gripper_frames: Vec::new(),
        }
    }
    fn record(&mut self, env: &mut Env, action: &[f32; ACTION_DIM]) {
        let obs = env.observe(true);
        self.record_observed(&obs, action);
    }
    /// One step from an observation that carries both camera images.
    ///
    /// # Panics
    /// If `obs` was made without images (`Env::observe(true)` makes them).
    pub fn record_observed(&mut self, obs: &Observation, action: &[f32; ACTION_DIM]) {
        self.state.extend_from_slice(&obs.robot_obs);
        self.env_state.extend_from_slice(&obs.scene_obs);
        self.actions.extend_from_slice(action);
        let image = |i: &Option<reinbot_sim::Image>| i.clone().expect("observed with images");
        self.static_frames.push(image(&obs.rgb_static));
        self.gripper_frames.push(image(&obs.rgb_gripper));
    }
    /// Steps recorded so far.
    pub fn len(&self) -> usize {
        self.actions.len() / ACTION_DIM
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The scene the run is recorded in.
    pub fn scene(&self) -> SceneName {
        self.scene
    }
    /// Steps `a..b` as an episode.
    pub fn episode(&self, a: usize, b: usize, instruction: String, meta: EpisodeMeta) -> Episode {
        let mut ep = Episode::new(instruction, meta);
        let n = b - a;
        let slice = |v: &[f32], d: usize| v[a * d..b * d].to_vec();
        ep.columns.insert(
            STATE.into(),
            Column::F32 {
                dim: 12,
                values: slice(&self.state, 12),
            },
        );
        ep.columns.insert(
            ENV_STATE.into(),
            Column::F32 {
                dim: 24,
                values: slice(&self.env_state, 24),
            },
        );
        ep.columns.insert(
            ACTION.into(),
            Column::F32 {
                dim: ACTION_DIM,
                values: slice(&self.actions, ACTION_DIM),
            },
        );
        let success = ep.meta.success;
        ep.columns.insert(
            DONE.into(),
            Column::Bool((0..n).map(|t| t == n - 1).collect()),
        );
        ep.columns.insert(
            SUCCESS.into(),
            Column::Bool((0..n).map(|t| t == n - 1 && success).collect()),
        );
        ep.images
            .insert(STATIC_CAMERA.into(), self.static_frames[a..b].to_vec());
        ep.images
            .insert(GRIPPER_CAMERA.into(), self.gripper_frames[a..b].to_vec());
        ep
    }
}

/// A recorded single-task run as an episode: one of the task's training instructions (kept
/// only if the recipe annotates `source`) and the run's outcome and sub-goals.
#[allow(clippy::too_many_arguments)] // One call site; a struct of these would be read once.
fn task_episode(
    recipe: &Recipe,
    rec: &Recorder,
    steps: std::ops::Range<usize>,
    task: Task,
    out: &ExpertEpisode,
    source: Source,
    noise: f32,
    rng: &mut ChaCha8Rng,
) -> Episode {
    let train = task.training_instructions();
    let mut instruction = train[rng.random_range(0..train.len())].clone();
    if !recipe.annotated.contains(&source) {
        instruction.clear();
    }
    let meta = EpisodeMeta {
        source,
        sim_task: task.name(),
        noise,
        success: out.success,
        subgoals: out.boundaries.iter().map(|b| b.step).collect(),
        scene: rec.scene,
    };
    rec.episode(steps.start, steps.end, instruction, meta)
}

/// One scripted single-task run (a failure or a demo with detours) from a prepared start, with
/// a sampled clean style, recorded as an episode of `source`.
fn scripted_episode(
    recipe: &Recipe,
    env: &mut Env,
    scene: SceneName,
    task: Task,
    source: Source,
    rng: &mut ChaCha8Rng,
    run: impl FnOnce(
        &mut Env,
        ExpertStyle,
        u64,
        &mut Recorder,
    ) -> Result<ExpertEpisode, reinbot_sim::SimError>,
) -> Result<Vec<Episode>, DataError> {
    prepare(env, task, rng.random())?;
    let style = ExpertStyle::sample(rng, recipe.sloppiness, 0.0);
    let mut rec = Recorder::new(scene);
    let out = run(env, style, rng.random(), &mut rec)?;
    Ok(vec![task_episode(
        recipe,
        &rec,
        0..rec.len(),
        task,
        &out,
        source,
        0.0,
        rng,
    )])
}

fn run_job(
    recipe: &Recipe,
    env: &mut Env,
    job: Job,
    index: usize,
) -> Result<Vec<Episode>, DataError> {
    let mut rng =
        ChaCha8Rng::seed_from_u64(recipe.seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let ep_len = env.config().ep_len;
    match job.work {
        Work::Demo { task, noise } => {
            prepare(env, task, rng.random())?;
            let style = ExpertStyle::sample(&mut rng, recipe.sloppiness, noise);
            let mut rec = Recorder::new(job.scene);
            let out = run_expert(env, task, style, rng.random(), ep_len, false, |env, a| {
                rec.record(env, a)
            })?;
            let source = match (out.success, noise > 0.0) {
                (false, _) => Source::Failed,
                (true, false) => Source::Expert,
                (true, true) => Source::Noisy,
            };
            Ok(vec![task_episode(
                recipe,
                &rec,
                0..rec.len(),
                task,
                &out,
                source,
                noise,
                &mut rng,
            )])
        }
        Work::Failure { task, mode } => scripted_episode(
            recipe,
            env,
            job.scene,
            task,
            Source::Failed,
            &mut rng,
            |env, s, seed, rec| {
                run_failure(env, task, mode, s, seed, ep_len, |env, a| {
                    rec.record(env, a)
                })
            },
        ),
        Work::Detour { task } => {
            let detours = recipe.detours;
            scripted_episode(
                recipe,
                env,
                job.scene,
                task,
                Source::Detour,
                &mut rng,
                |env, s, seed, rec| {
                    run_detours(env, task, detours, s, seed, ep_len, |env, a| {
                        rec.record(env, a)
                    })
                },
            )
        }
        Work::Chain { chain } => {
            let sampler = ChainSampler::with_tasks(
                recipe.seed ^ EXPERT_CHAIN_SEED,
                env.config().variation.distractors as usize,
                &recipe.tasks,
                CHAIN_LEN,
            )
            .map_err(|e| DataError::Invalid(format!("recipe field `expert_chains`: {e}")))?
            .in_scene(job.scene);
            let chain = sampler.chain(chain);
            let mut rec = Recorder::new(job.scene);
            let (parts, _) = run_chain(recipe, env, &chain, &mut rng, &mut rec)?;
            Ok(parts
                .iter()
                .filter(|p| p.end - p.start >= 2)
                .map(|p| {
                    let source = if p.out.success {
                        Source::Expert
                    } else {
                        Source::Failed
                    };
                    task_episode(
                        recipe,
                        &rec,
                        p.start..p.end,
                        p.task,
                        &p.out,
                        source,
                        0.0,
                        &mut rng,
                    )
                })
                .collect())
        }
        Work::Play { chain } => {
            let sampler = ChainSampler::new(
                recipe.seed ^ PLAY_CHAIN_SEED,
                env.config().variation.distractors as usize,
            )
            .in_scene(job.scene);
            let chain = sampler.chain(chain);
            let mut rec = Recorder::new(job.scene);
            let (parts, all_ok) = run_chain(recipe, env, &chain, &mut rng, &mut rec)?;
            let subgoals: Vec<u32> = parts
                .iter()
                .flat_map(|p| p.out.boundaries.iter().map(|b| b.step + p.start as u32))
                .collect();
            let mut episodes = Vec::new();
            let step = recipe.play_episode_len.max(2);
            let mut a = 0;
            while a < rec.len() {
                let b = (a + step).min(rec.len());
                let local: Vec<u32> = subgoals
                    .iter()
                    .filter(|s| (a as u32..b as u32).contains(s))
                    .map(|s| s - a as u32)
                    .collect();
                let meta = EpisodeMeta {
                    source: Source::Play,
                    sim_task: String::new(),
                    noise: 0.0,
                    success: all_ok,
                    subgoals: local,
                    scene: job.scene,
                };
                if b - a >= 2 {
                    episodes.push(rec.episode(a, b, String::new(), meta));
                }
                a = b;
            }
            Ok(episodes)
        }
    }
}

/// A worker's environments, one per scene it has met (an environment keeps its layout).
struct SceneEnvs {
    sim: SimConfig,
    envs: Vec<(SceneName, Env)>,
}

impl SceneEnvs {
    fn new(sim: &SimConfig) -> Self {
        Self {
            sim: sim.clone(),
            envs: Vec::new(),
        }
    }
    fn get(&mut self, scene: SceneName) -> &mut Env {
        let at = match self.envs.iter().position(|(s, _)| *s == scene) {
            Some(at) => at,
            None => {
                let sim = SimConfig {
                    scene,
                    ..self.sim.clone()
                };
                let env = Env::new(sim).expect("sim config validated above");
                self.envs.push((scene, env));
                self.envs.len() - 1
            }
        };
        &mut self.envs[at].1
    }
}

/// Runs `recipe` and writes the dataset to `out` (atomically). `workers = 0` uses every
/// core. `tick(done, total)` reports progress in jobs.
pub fn collect(
    recipe: &Recipe,
    out: &Path,
    workers: usize,
    overwrite: bool,
    tick: &(dyn Fn(usize, usize) + Sync),
) -> Result<CollectSummary, DataError> {
    collect_shard(recipe, Shard::WHOLE, out, workers, overwrite, None, tick)
}

/// [`collect`] for one part of the recipe's jobs (an episode each, or a chain's episodes):
/// every job keeps the seed it has in the unsharded run, so merging the parts in order
/// (`reinbot dataset merge`) gives the unsharded dataset. With `video`, the cameras are stored
/// as MP4 files encoded that way instead of PNG frames.
pub fn collect_shard(
    recipe: &Recipe,
    shard: Shard,
    out: &Path,
    workers: usize,
    overwrite: bool,
    video: Option<crate::video::VideoOptions>,
    tick: &(dyn Fn(usize, usize) + Sync),
) -> Result<CollectSummary, DataError> {
    let all = recipe.jobs()?;
    let part = shard.range(all.len());
    let first = part.start;
    let jobs = &all[part];
    if jobs.is_empty() {
        return Err(DataError::Invalid(if all.is_empty() {
            "the recipe asks for no episodes".into()
        } else {
            format!(
                "shard {shard} of the recipe's {} jobs is empty (use fewer shards)",
                all.len()
            )
        }));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(workers)
        .build()
        .map_err(|e| DataError::Invalid(format!("cannot start {workers} workers: {e}")))?;
    let fps = recipe.sim.control_hz.round() as u32;
    let mut writer = DatasetWriter::create(
        out,
        WriterOptions {
            fps,
            overwrite,
            video,
            embodiment: Some(sim_embodiment()),
            ..Default::default()
        },
    )?;
    let start = std::time::Instant::now();
    let batch = pool.current_num_threads() * 4;
    let mut successes = 0;
    for (b, chunk) in jobs.chunks(batch).enumerate() {
        let results: Vec<Result<Vec<Episode>, DataError>> = pool.install(|| {
            chunk
                .par_iter()
                .enumerate()
                .map_init(
                    || SceneEnvs::new(&recipe.sim),
                    |envs, (i, job)| {
                        run_job(recipe, envs.get(job.scene), *job, first + b * batch + i)
                    },
                )
                .collect()
        });
        for r in results {
            for ep in r? {
                successes += ep.meta.success as usize;
                writer.add(&ep)?;
            }
        }
        tick(((b + 1) * batch).min(jobs.len()), jobs.len());
    }
    let written = writer.finish()?;
    let seconds = start.elapsed().as_secs_f64();
    Ok(CollectSummary {
        frames_per_s: written.frames as f64 / seconds,
        written,
        seconds,
        successes,
    })
}

/// The built-in simulator's embodiment with both of its cameras, as its datasets store it.
pub fn sim_embodiment() -> reinbot_core::Embodiment {
    reinbot_core::Embodiment::reinbot_sim(&[
        reinbot_core::columns::STATIC_CAMERA,
        reinbot_core::columns::GRIPPER_CAMERA,
    ])
}

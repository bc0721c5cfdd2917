//! The CALVIN protocol (docs/DESIGN.md §5) in reinbot-sim: seeded chains of five instructions, EP_LEN
//! steps per subtask, the policy reset per subtask, the task oracle judging against the scene
//! at the subtask's start, a failure ending the chain. Many environments step together and the
//! policy acts for all of them in one batch.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use reinbot_core::{Image, SceneName, Suite};
use reinbot_sim::chain::ChainSampler;
use reinbot_sim::config::{SimConfig, Variation};
use reinbot_sim::env::{Env, Observation};
use reinbot_sim::state::SceneState;
use reinbot_sim::tasks::Task;
use serde::{Deserialize, Serialize};

use crate::EvalError;
use crate::policy::Policy;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalConfig {
    pub chains: usize,
    pub seed: u64,
    /// Steps per subtask (CALVIN: 360 at 30 Hz; our 20 Hz sim: 240).
    pub ep_len: u32,
    pub suite: Suite,
    /// The table layout chains run in (CALVIN's ABC→D: train on A–C, evaluate on D).
    #[serde(default)]
    pub scene: SceneName,
    /// Environments stepped together.
    pub envs: usize,
    /// GIFs of the first this many chains (static camera).
    pub gifs: usize,
    pub gif_dir: Option<PathBuf>,
    pub progress: bool,
    /// Draw chains from these tasks only (empty: all of them), e.g. the tasks a dataset covers.
    #[serde(default)]
    pub tasks: Vec<Task>,
    /// Tasks per chain: 5 in the CALVIN protocol; 1 measures single-task success.
    #[serde(default = "calvin_chain_len")]
    pub chain_len: usize,
    /// Standard deviation of Gaussian noise added to every action before it is executed
    /// (clipped to [-1, 1]); 0 in evaluation, the paper's 0.05–0.15 for rollout collection.
    #[serde(default)]
    pub action_noise: f32,
}

/// Tasks per chain in the CALVIN protocol.
pub const CALVIN_CHAIN_LEN: usize = 5;

fn calvin_chain_len() -> usize {
    CALVIN_CHAIN_LEN
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            chains: 100,
            seed: 0,
            ep_len: 240,
            suite: Suite::Standard,
            scene: SceneName::A,
            envs: 16,
            gifs: 0,
            gif_dir: None,
            progress: false,
            tasks: Vec::new(),
            chain_len: calvin_chain_len(),
            action_noise: 0.0,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalResults {
    pub policy: String,
    pub suite: Suite,
    #[serde(default)]
    pub scene: SceneName,
    pub seed: u64,
    pub chains: usize,
    /// The tasks chains were drawn from (empty: all).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tasks: Vec<Task>,
    pub avg_seq_len: f64,
    /// Success rate of 1..5 chained instructions.
    pub chain_sr: Vec<f64>,
    /// 95% bootstrap interval of the average length over chains.
    pub avg_seq_len_interval: [f64; 2],
    /// Per task: attempts, successes, rate.
    pub per_task: BTreeMap<String, (usize, usize, f64)>,
    pub env_steps: u64,
    pub seconds: f64,
    pub env_steps_per_s: f64,
    /// The policy's predicted total RTG at each step (ReinboT), for the RTG analysis.
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub predicted_rtg: Vec<f32>,
}

/// 95% percentile-bootstrap interval of the mean (1000 resamples, seeded).
pub fn bootstrap_interval(values: &[f64], seed: u64) -> [f64; 2] {
    if values.is_empty() {
        return [0.0, 0.0];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xB007);
    let n = values.len();
    let mut means: Vec<f64> = (0..1000)
        .map(|_| (0..n).map(|_| values[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(|a, b| a.partial_cmp(b).unwrap());
    [means[25], means[974]]
}

/// Sees every executed step of an evaluation and every subtask's end: how rollouts of a
/// policy are recorded.
pub trait StepRecorder {
    /// Chain `chain`'s observation (with both camera images) before `action` is executed;
    /// `plan` is the policy's latest prediction for the chain (network policies).
    fn step(
        &mut self,
        chain: usize,
        obs: &Observation,
        action: &[f32; crate::policy::ACTION_DIM],
        plan: Option<&crate::policy::Plan>,
    );
    /// Chain `chain`'s subtask `task` ended, successfully or not; its steps are those since the
    /// chain's previous subtask ended.
    fn subtask_end(&mut self, chain: usize, task: Task, success: bool) -> Result<(), EvalError>;
    /// Whether the observations passed to `step` for `chain` need their camera images (a blind
    /// policy's evaluation renders them only for the chains a recorder keeps).
    fn wants_images(&self, _chain: usize) -> bool {
        true
    }
}

struct Running {
    chain: usize,
    /// Draws the action noise of this chain (`EvalConfig::action_noise`).
    noise: ChaCha8Rng,
    tasks: Vec<Task>,
    current: usize,
    start: SceneState,
    steps: u32,
    frames: Vec<Image>,
    outcome: Vec<(String, bool)>,
}

/// Runs `cfg.chains` chains with `policy` and reports the CALVIN numbers.
pub fn evaluate(
    policy: &mut dyn Policy,
    name: &str,
    sim: &SimConfig,
    cfg: &EvalConfig,
) -> Result<EvalResults, EvalError> {
    evaluate_recorded(policy, name, sim, cfg, None)
}

/// [`evaluate`], with every executed step and subtask end shown to `recorder`.
pub fn evaluate_recorded(
    policy: &mut dyn Policy,
    name: &str,
    sim: &SimConfig,
    cfg: &EvalConfig,
    mut recorder: Option<&mut dyn StepRecorder>,
) -> Result<EvalResults, EvalError> {
    let noise = match cfg.action_noise {
        0.0 => None,
        sd => Some(Normal::new(0.0, sd).map_err(|_| {
            EvalError::Config(format!(
                "action_noise {sd}: expected a finite standard deviation >= 0"
            ))
        })?),
    };
    let variation = Variation::for_suite(cfg.suite);
    let sim = SimConfig {
        variation,
        ep_len: cfg.ep_len,
        scene: cfg.scene,
        ..sim.clone()
    };
    let heldout = cfg.suite.heldout_instructions();
    let sampler = ChainSampler::with_tasks(
        cfg.seed,
        sim.variation.distractors as usize,
        &cfg.tasks,
        cfg.chain_len,
    )
    .map_err(|e| EvalError::Config(format!("evaluation tasks: {e}")))?
    .in_scene(cfg.scene);
    let n_envs = cfg.envs.clamp(1, cfg.chains.max(1));
    let mut envs: Vec<Env> = (0..n_envs)
        .map(|_| Env::new(sim.clone()))
        .collect::<Result<_, _>>()?;
    let mut running: Vec<Option<Running>> = (0..n_envs).map(|_| None).collect();
    let mut next_chain = 0usize;
    let mut done: Vec<(usize, Vec<(String, bool)>)> = Vec::new();
    let bar = if cfg.progress {
        ProgressBar::new(cfg.chains as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} chains {msg} [{elapsed} < {eta}]")
            .expect("template"),
    );
    let started = Instant::now();
    let mut env_steps = 0u64;
    let policy_sees = policy.needs_images();

    let begin = |policy: &mut dyn Policy, slot: usize, r: &Running, env: &Env| {
        let task = r.tasks[r.current];
        let pool = if heldout {
            task.heldout_instructions()
        } else {
            task.training_instructions()
        };
        let mut rng =
            ChaCha8Rng::seed_from_u64(cfg.seed ^ ((r.chain as u64) << 16) ^ r.current as u64);
        let instruction = pool[rng.random_range(0..pool.len())].clone();
        policy.begin(slot, task, &instruction, env, rng.random());
    };

    loop {
        // Fill free slots with the next chains.
        for slot in 0..n_envs {
            if running[slot].is_none() && next_chain < cfg.chains {
                let chain = sampler.chain(next_chain as u64);
                envs[slot].reset_to(&chain.initial);
                let r = Running {
                    chain: next_chain,
                    noise: ChaCha8Rng::seed_from_u64(
                        cfg.seed ^ 0x6e01_5e00 ^ (next_chain as u64).wrapping_mul(0x9E37_79B9),
                    ),
                    tasks: chain.tasks,
                    current: 0,
                    start: envs[slot].state(),
                    steps: 0,
                    frames: Vec::new(),
                    outcome: Vec::new(),
                };
                begin(policy, slot, &r, &envs[slot]);
                running[slot] = Some(r);
                next_chain += 1;
            }
        }
        let active: Vec<usize> = (0..n_envs).filter(|&s| running[s].is_some()).collect();
        if active.is_empty() {
            break;
        }
        let render: Vec<bool> = (0..n_envs)
            .map(|s| {
                let recorded = |r: &Running| {
                    recorder
                        .as_deref()
                        .is_some_and(|rec| rec.wants_images(r.chain))
                };
                policy_sees || running[s].as_ref().is_some_and(recorded)
            })
            .collect();
        let obs: Vec<_> = envs
            .par_iter_mut()
            .enumerate()
            .filter(|(s, _)| running[*s].is_some())
            .map(|(s, e)| e.observe(render[s]))
            .collect();
        let env_refs: Vec<&Env> = active.iter().map(|&s| &envs[s]).collect();
        let mut actions = policy.act(&active, &obs, &env_refs)?;
        for (i, &s) in active.iter().enumerate() {
            let r = running[s].as_mut().expect("active");
            if let Some(n) = &noise {
                for v in actions[i].iter_mut().take(4) {
                    *v = (*v + n.sample(&mut r.noise)).clamp(-1.0, 1.0);
                }
            }
            if let Some(rec) = recorder.as_deref_mut() {
                rec.step(r.chain, &obs[i], &actions[i], policy.last_plan(s));
            }
        }
        // Record frames for the GIFs.
        for (i, &s) in active.iter().enumerate() {
            let r = running[s].as_mut().expect("active");
            if r.chain < cfg.gifs
                && r.steps.is_multiple_of(2)
                && let Some(img) = obs[i]
                    .rgb_static
                    .clone()
                    .or_else(|| Some(envs[s].render()[0].clone()))
            {
                r.frames.push(img);
            }
        }
        let mut per_slot: Vec<Option<[f32; crate::policy::ACTION_DIM]>> = vec![None; n_envs];
        for (&s, a) in active.iter().zip(&actions) {
            per_slot[s] = Some(*a);
        }
        let stepped: Vec<Result<(), reinbot_sim::SimError>> = envs
            .par_iter_mut()
            .zip(per_slot.par_iter())
            .filter_map(|(e, a)| a.map(|a| e.step(&a)))
            .collect();
        for r in stepped {
            r?;
        }
        env_steps += active.len() as u64;
        for &s in &active {
            let finished = {
                let r = running[s].as_mut().expect("active");
                r.steps += 1;
                let task = r.tasks[r.current];
                let now = envs[s].state();
                let success = task.success(&r.start, &now);
                if let Some(rec) = recorder.as_deref_mut()
                    && (success || r.steps >= cfg.ep_len)
                {
                    rec.subtask_end(r.chain, task, success)?;
                }
                if success {
                    r.outcome.push((task.name(), true));
                    r.current += 1;
                    r.steps = 0;
                    r.start = now;
                    r.current >= r.tasks.len()
                } else if r.steps >= cfg.ep_len {
                    r.outcome.push((task.name(), false));
                    true
                } else {
                    false
                }
            };
            let r = running[s].as_ref().expect("active");
            if finished {
                let r = running[s].take().expect("active");
                if let (Some(dir), false) = (&cfg.gif_dir, r.frames.is_empty()) {
                    let _ = std::fs::create_dir_all(dir);
                    let _ = reinbot_core::image::write_gif(
                        &dir.join(format!("chain_{:03}.gif", r.chain)),
                        &r.frames,
                        10,
                    );
                }
                done.push((r.chain, r.outcome));
                bar.inc(1);
                let lengths: Vec<usize> = done
                    .iter()
                    .map(|(_, o)| o.iter().take_while(|x| x.1).count())
                    .collect();
                bar.set_message(format!(
                    "avg len {:.2}",
                    lengths.iter().sum::<usize>() as f64 / lengths.len() as f64
                ));
            } else if r.steps == 0 {
                begin(policy, s, r, &envs[s]);
            }
        }
    }
    bar.finish_and_clear();
    done.sort_by_key(|d| d.0);
    let outcomes: Vec<Vec<(String, bool)>> = done.into_iter().map(|d| d.1).collect();
    let report = reinbot_sim::report::summarise_chains(&outcomes, cfg.seed);
    let lengths: Vec<f64> = outcomes
        .iter()
        .map(|o| o.iter().take_while(|x| x.1).count() as f64)
        .collect();
    let seconds = started.elapsed().as_secs_f64();
    Ok(EvalResults {
        policy: name.into(),
        suite: cfg.suite,
        scene: cfg.scene,
        seed: cfg.seed,
        chains: report.chains,
        tasks: cfg.tasks.clone(),
        avg_seq_len: report.avg_seq_len,
        chain_sr: report.chain_sr,
        avg_seq_len_interval: bootstrap_interval(&lengths, cfg.seed),
        per_task: report
            .per_task
            .into_iter()
            .map(|(k, (a, s))| (k, (a, s, s as f64 / a.max(1) as f64)))
            .collect(),
        env_steps,
        seconds,
        env_steps_per_s: env_steps as f64 / seconds.max(1e-9),
        predicted_rtg: policy.predicted_rtg().to_vec(),
    })
}

/// The CALVIN table: one row per result.
pub fn table(results: &[EvalResults]) -> String {
    let mut s = String::from(
        "| policy | scene | suite | chains | 1 | 2 | 3 | 4 | 5 | avg len (95% CI) |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        s.push_str(&format!(
            "| {} | {} | {} | {} |",
            r.policy, r.scene, r.suite, r.chains
        ));
        for v in &r.chain_sr {
            s.push_str(&format!(" {:.1}% |", v * 100.0));
        }
        s.push_str(&format!(
            " {:.2} ({:.2}–{:.2}) |\n",
            r.avg_seq_len, r.avg_seq_len_interval[0], r.avg_seq_len_interval[1]
        ));
    }
    s
}

/// Each chain's length (0–chain length), recovered from the chain success rates.
pub fn chain_lengths(r: &EvalResults) -> Vec<f64> {
    let mut lengths = Vec::with_capacity(r.chains);
    let at_least = |k: usize| -> usize {
        match k {
            0 => r.chains,
            k => (r.chain_sr.get(k - 1).copied().unwrap_or(0.0) * r.chains as f64).round() as usize,
        }
    };
    for k in 0..=r.chain_sr.len() {
        let exactly = at_least(k).saturating_sub(at_least(k + 1));
        lengths.extend(std::iter::repeat_n(k as f64, exactly));
    }
    lengths
}

/// One result from the same policy's results under several seeds: rates and the average
/// length over all their chains, the interval a bootstrap over the pooled chains.
pub fn pool_seeds(results: &[EvalResults]) -> Option<EvalResults> {
    let first = results.first()?;
    let chains: usize = results.iter().map(|r| r.chains).sum();
    let lengths: Vec<f64> = results.iter().flat_map(chain_lengths).collect();
    let weighted = |f: &dyn Fn(&EvalResults) -> f64| {
        results.iter().map(|r| f(r) * r.chains as f64).sum::<f64>() / chains.max(1) as f64
    };
    let mut per_task: BTreeMap<String, (usize, usize, f64)> = BTreeMap::new();
    for r in results {
        for (task, (attempts, successes, _)) in &r.per_task {
            let e = per_task.entry(task.clone()).or_default();
            e.0 += attempts;
            e.1 += successes;
        }
    }
    for e in per_task.values_mut() {
        e.2 = e.1 as f64 / e.0.max(1) as f64;
    }
    let seconds: f64 = results.iter().map(|r| r.seconds).sum();
    let env_steps: u64 = results.iter().map(|r| r.env_steps).sum();
    Some(EvalResults {
        policy: first.policy.clone(),
        suite: first.suite,
        scene: first.scene,
        seed: first.seed,
        chains,
        tasks: first.tasks.clone(),
        avg_seq_len: weighted(&|r| r.avg_seq_len),
        chain_sr: (0..first.chain_sr.len())
            .map(|k| weighted(&|r| r.chain_sr.get(k).copied().unwrap_or(0.0)))
            .collect(),
        avg_seq_len_interval: bootstrap_interval(&lengths, first.seed),
        per_task,
        env_steps,
        seconds,
        env_steps_per_s: env_steps as f64 / seconds.max(1e-9),
        predicted_rtg: results
            .iter()
            .flat_map(|r| r.predicted_rtg.clone())
            .collect(),
    })
}

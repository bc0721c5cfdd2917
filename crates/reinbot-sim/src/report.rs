//! Expert success rates per task and over chains: what `reinbot sim experts` prints.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::chain::ChainSampler;
use crate::config::SimConfig;
use crate::env::Env;
use crate::expert::{ExpertStyle, prepare, run_expert};
use crate::tasks::Task;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TaskRate {
    pub success_rate: f64,
    pub episodes: usize,
    pub mean_steps: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ExpertReport {
    pub noise: f32,
    pub sloppiness: f32,
    pub seed: u64,
    pub episodes_per_task: usize,
    pub mean_success_rate: f64,
    pub tasks: BTreeMap<String, TaskRate>,
}

/// Seed of episode `i` of task `t` under `seed`: independent of how work is split.
fn episode_seed(seed: u64, task: usize, episode: usize) -> u64 {
    seed.wrapping_mul(0x100_0000_01B3) ^ ((task as u64) << 32) ^ episode as u64
}

/// Runs `episodes` seeded expert episodes per task (in parallel) and reports success rates.
/// `tick` is called once per finished episode (for a progress bar).
pub fn expert_rates(
    cfg: &SimConfig,
    tasks: &[Task],
    episodes: usize,
    noise: f32,
    sloppiness: f32,
    seed: u64,
    tick: &(dyn Fn() + Sync),
) -> Result<ExpertReport, SimError> {
    cfg.validate()?;
    let jobs: Vec<(usize, usize)> = (0..tasks.len())
        .flat_map(|t| (0..episodes).map(move |e| (t, e)))
        .collect();
    let results: Vec<(usize, bool, u32)> = jobs
        .par_iter()
        .map_init(
            || Env::new(cfg.clone()).expect("config validated above"),
            |env, &(t, e)| {
                let s = episode_seed(seed, t, e);
                let mut rng = ChaCha8Rng::seed_from_u64(s);
                prepare(env, tasks[t], rng.random())?;
                let style = ExpertStyle::sample(&mut rng, sloppiness, noise);
                let ep = run_expert(
                    env,
                    tasks[t],
                    style,
                    rng.random(),
                    cfg.ep_len,
                    true,
                    |_, _| {},
                )?;
                tick();
                Ok((t, ep.success, ep.steps))
            },
        )
        .collect::<Result<_, SimError>>()?;
    let mut by_task: BTreeMap<String, TaskRate> = BTreeMap::new();
    for (t, task) in tasks.iter().enumerate() {
        let mine: Vec<&(usize, bool, u32)> = results.iter().filter(|r| r.0 == t).collect();
        let n = mine.len().max(1) as f64;
        by_task.insert(
            task.name(),
            TaskRate {
                success_rate: mine.iter().filter(|r| r.1).count() as f64 / n,
                episodes: mine.len(),
                mean_steps: mine.iter().map(|r| r.2 as f64).sum::<f64>() / n,
            },
        );
    }
    let mean = by_task.values().map(|r| r.success_rate).sum::<f64>() / by_task.len().max(1) as f64;
    Ok(ExpertReport {
        noise,
        sloppiness,
        seed,
        episodes_per_task: episodes,
        mean_success_rate: mean,
        tasks: by_task,
    })
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ChainReport {
    pub chains: usize,
    pub seed: u64,
    /// Fraction of chains whose first k tasks all succeeded, k = 1..=5.
    pub chain_sr: Vec<f64>,
    pub avg_seq_len: f64,
    /// Per task: (attempts, successes) within chains.
    pub per_task: BTreeMap<String, (usize, usize)>,
}

/// The scripted expert run through CALVIN-protocol chains: a failure ends the chain.
pub fn expert_chains(
    cfg: &SimConfig,
    chains: usize,
    seed: u64,
    tick: &(dyn Fn() + Sync),
) -> Result<ChainReport, SimError> {
    cfg.validate()?;
    let sampler = ChainSampler::new(seed, cfg.variation.distractors as usize).in_scene(cfg.scene);
    let results: Vec<Vec<(String, bool)>> = (0..chains as u64)
        .into_par_iter()
        .map_init(
            || Env::new(cfg.clone()).expect("config validated above"),
            |env, i| {
                let chain = sampler.chain(i);
                env.reset_to(&chain.initial);
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (i << 20));
                let mut outcome = Vec::new();
                for task in chain.tasks.iter().copied() {
                    let style = ExpertStyle::sample(&mut rng, 0.3, 0.0);
                    let ok = match run_expert(
                        env,
                        task,
                        style,
                        rng.random(),
                        cfg.ep_len,
                        true,
                        |_, _| {},
                    ) {
                        Ok(ep) => ep.success,
                        // The scene drifted from what the chain assumed: the subtask fails.
                        Err(SimError::NotApplicable { .. }) => false,
                        Err(e) => return Err(e),
                    };
                    outcome.push((task.name(), ok));
                    if !ok {
                        break;
                    }
                }
                tick();
                Ok(outcome)
            },
        )
        .collect::<Result<_, SimError>>()?;
    Ok(summarise_chains(&results, seed))
}

/// Chain success rates and average length from per-chain outcomes (a chain stops at its
/// first failure).
pub fn summarise_chains(results: &[Vec<(String, bool)>], seed: u64) -> ChainReport {
    let n = results.len().max(1) as f64;
    let lengths: Vec<usize> = results
        .iter()
        .map(|r| r.iter().take_while(|(_, ok)| *ok).count())
        .collect();
    let chain_sr = (1..=5)
        .map(|k| lengths.iter().filter(|l| **l >= k).count() as f64 / n)
        .collect();
    let mut per_task: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for (name, ok) in results.iter().flatten() {
        let e = per_task.entry(name.clone()).or_default();
        e.0 += 1;
        e.1 += *ok as usize;
    }
    ChainReport {
        chains: results.len(),
        seed,
        chain_sr,
        avg_seq_len: lengths.iter().sum::<usize>() as f64 / n,
        per_task,
    }
}

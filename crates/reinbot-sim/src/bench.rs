//! Simulator throughput: physics only, with both cameras rendered, and vectorized.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::config::SimConfig;
use crate::env::{ACTION_DIM, Env};
use crate::vec_env::VecEnv;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchReport {
    /// Control steps per second, one environment, no rendering.
    pub steps_per_s_physics: f64,
    /// Control steps per second, one environment, both cameras rendered every step.
    pub steps_per_s_rendered: f64,
    /// Control steps per second summed over `vectorized_envs` environments on
    /// `vectorized_threads` threads, both cameras rendered.
    pub steps_per_s_vectorized: f64,
    pub vectorized_envs: usize,
    pub vectorized_threads: usize,
    /// Rendered vectorized throughput over one-env rendered throughput.
    pub vectorized_speedup: f64,
    pub steps: u64,
    pub physics_substeps: u32,
}

/// A deterministic action sequence that moves the arm about and opens and closes the hand.
fn wander(step: u64) -> [f32; ACTION_DIM] {
    let t = step as f32 * 0.07;
    [
        (t).sin(),
        (t * 0.7).cos(),
        (t * 0.5).sin() * 0.8,
        (t * 0.3).sin() * 0.5,
        if (step / 25).is_multiple_of(2) {
            1.0
        } else {
            -1.0
        },
    ]
}

fn run_single(cfg: &SimConfig, steps: u64, render: bool) -> Result<f64, SimError> {
    let mut env = Env::new(cfg.clone())?;
    env.reset(1);
    let start = Instant::now();
    for i in 0..steps {
        if i % 200 == 0 {
            env.reset(i);
        }
        env.step(&wander(i))?;
        if render {
            std::hint::black_box(env.render());
        }
    }
    Ok(steps as f64 / start.elapsed().as_secs_f64())
}

/// Measures throughput over `steps` control steps for each setting (episodes reset every
/// 200 steps so sleeping bodies do not flatter the numbers).
pub fn run(
    cfg: &SimConfig,
    steps: u64,
    envs: usize,
    threads: usize,
) -> Result<BenchReport, SimError> {
    let physics = run_single(cfg, steps, false)?;
    let rendered = run_single(cfg, steps, true)?;
    let mut venv = VecEnv::new(cfg.clone(), envs, threads)?;
    venv.for_each(|i, e| {
        e.reset(i as u64);
    });
    let rounds = (steps / envs as u64).max(1);
    let start = Instant::now();
    for r in 0..rounds {
        let actions: Vec<[f32; ACTION_DIM]> =
            (0..envs).map(|i| wander(r + 13 * i as u64)).collect();
        venv.step(&actions)?;
        std::hint::black_box(venv.observe(true));
    }
    let vectorized = (rounds * envs as u64) as f64 / start.elapsed().as_secs_f64();
    Ok(BenchReport {
        steps_per_s_physics: physics,
        steps_per_s_rendered: rendered,
        steps_per_s_vectorized: vectorized,
        vectorized_envs: envs,
        vectorized_threads: venv.threads(),
        vectorized_speedup: vectorized / rendered,
        steps,
        physics_substeps: cfg.substeps,
    })
}

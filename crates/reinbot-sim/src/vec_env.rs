//! Many environments stepped together on worker threads, for batched evaluation.

use rayon::prelude::*;

use crate::SimError;
use crate::config::SimConfig;
use crate::env::{ACTION_DIM, Env, Observation};

/// N environments that step in parallel. Each environment is independent, so results do
/// not depend on the number of threads.
pub struct VecEnv {
    envs: Vec<Env>,
    pool: rayon::ThreadPool,
}

impl VecEnv {
    /// `threads = 0` uses one thread per core.
    pub fn new(cfg: SimConfig, n: usize, threads: usize) -> Result<Self, SimError> {
        let envs = (0..n)
            .map(|_| Env::new(cfg.clone()))
            .collect::<Result<Vec<_>, _>>()?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| SimError::ThreadPool {
                threads,
                message: e.to_string(),
            })?;
        Ok(Self { envs, pool })
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }
    pub fn envs_mut(&mut self) -> &mut [Env] {
        &mut self.envs
    }
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Steps every environment with its action. Actions are all checked first, so a bad one
    /// leaves every environment unchanged.
    pub fn step(&mut self, actions: &[[f32; ACTION_DIM]]) -> Result<(), SimError> {
        if actions.len() != self.envs.len() {
            return Err(SimError::BatchSize {
                envs: self.envs.len(),
                actions: actions.len(),
            });
        }
        for a in actions {
            if let Some(index) = a.iter().position(|v| !v.is_finite()) {
                return Err(SimError::ActionNotFinite {
                    index,
                    value: a[index],
                });
            }
        }
        let envs = &mut self.envs;
        self.pool.install(|| {
            envs.par_iter_mut()
                .zip(actions.par_iter())
                .try_for_each(|(env, a)| env.step(a))
        })
    }

    /// Observes every environment (rendering in parallel when asked).
    pub fn observe(&mut self, render: bool) -> Vec<Observation> {
        let envs = &mut self.envs;
        self.pool
            .install(|| envs.par_iter_mut().map(|e| e.observe(render)).collect())
    }

    /// Runs `f` on every environment in parallel.
    pub fn for_each(&mut self, f: impl Fn(usize, &mut Env) + Sync) {
        let envs = &mut self.envs;
        self.pool
            .install(|| envs.par_iter_mut().enumerate().for_each(|(i, e)| f(i, e)));
    }
}

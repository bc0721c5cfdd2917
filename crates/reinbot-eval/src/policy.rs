//! Policies the harness can run: the scripted expert, and a trained network that acts from
//! camera images, proprioception and the instruction alone (Alg. 1: one forward pass per
//! control step, no return given, no reward read).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reinbot_core::{CameraRole, Image};
pub use reinbot_model::{NetworkPolicy, Plan};
use reinbot_sim::env::{Env, Observation};
use reinbot_sim::expert::{Expert, ExpertStyle};
use reinbot_sim::tasks::Task;

use crate::EvalError;

pub const ACTION_DIM: usize = reinbot_sim::env::ACTION_DIM;

pub trait Policy {
    /// Whether `act` needs the camera images.
    fn needs_images(&self) -> bool;
    /// A new subtask starts in environment slot `slot` (the policy is reset per subtask).
    fn begin(&mut self, slot: usize, task: Task, instruction: &str, env: &Env, seed: u64);
    /// Actions for the slots `slots`, whose observations (and environments) are given.
    fn act(
        &mut self,
        slots: &[usize],
        obs: &[Observation],
        envs: &[&Env],
    ) -> Result<Vec<[f32; ACTION_DIM]>, EvalError>;
    /// The total RTG the policy predicted at each step so far (ReinboT only).
    fn predicted_rtg(&self) -> &[f32] {
        &[]
    }
    /// The latest prediction for `slot` (network policies: RTG and action chunk).
    fn last_plan(&self, _slot: usize) -> Option<&Plan> {
        None
    }
}

/// The scripted expert, planned afresh per subtask.
pub struct ExpertPolicy {
    experts: Vec<Option<Expert>>,
}

impl ExpertPolicy {
    pub fn new(slots: usize) -> Self {
        Self {
            experts: (0..slots).map(|_| None).collect(),
        }
    }
}

impl Policy for ExpertPolicy {
    fn needs_images(&self) -> bool {
        false
    }
    fn begin(&mut self, slot: usize, task: Task, _: &str, env: &Env, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let style = ExpertStyle::sample(&mut rng, 0.3, 0.0);
        // A subtask whose plan cannot start (the scene drifted) simply fails.
        self.experts[slot] = Expert::plan(task, env, style, rng.random()).ok();
    }
    fn act(
        &mut self,
        slots: &[usize],
        _: &[Observation],
        envs: &[&Env],
    ) -> Result<Vec<[f32; ACTION_DIM]>, EvalError> {
        Ok(slots
            .iter()
            .zip(envs)
            .map(|(&s, env)| match self.experts[s].as_mut() {
                Some(e) if !e.done() => e.act(env),
                _ => [0.0, 0.0, 0.0, 0.0, 1.0],
            })
            .collect())
    }
}

impl Policy for NetworkPolicy {
    fn needs_images(&self) -> bool {
        NetworkPolicy::needs_images(self)
    }

    fn begin(&mut self, slot: usize, _: Task, instruction: &str, _: &Env, _: u64) {
        self.reset_slot(slot, instruction);
    }

    fn act(
        &mut self,
        slots: &[usize],
        obs: &[Observation],
        _: &[&Env],
    ) -> Result<Vec<[f32; ACTION_DIM]>, EvalError> {
        let cfg = self.net.config();
        let mut images: Vec<Vec<&Image>> = Vec::with_capacity(obs.len());
        for o in obs {
            let mut per = Vec::new();
            for cam in &cfg.cameras {
                let img = match CameraRole::of_key(&cam.key) {
                    CameraRole::Gripper => o.rgb_gripper.as_ref(),
                    CameraRole::Static => o.rgb_static.as_ref(),
                };
                per.push(img.ok_or_else(|| {
                    EvalError::Policy("the observation has no camera image".into())
                })?);
            }
            images.push(per);
        }
        let states: Vec<&[f32]> = obs.iter().map(|o| &o.robot_obs[..]).collect();
        let scenes: Vec<&[f32]> = obs.iter().map(|o| &o.scene_obs[..]).collect();
        let actions = self.step(slots, &images, &states, &scenes)?;
        actions
            .into_iter()
            .map(|a| {
                <[f32; ACTION_DIM]>::try_from(a.as_slice()).map_err(|_| {
                    EvalError::Policy(format!(
                        "the policy gives {} action values; the simulator takes {ACTION_DIM}",
                        a.len()
                    ))
                })
            })
            .collect()
    }

    fn predicted_rtg(&self) -> &[f32] {
        NetworkPolicy::predicted_rtg(self)
    }
    fn last_plan(&self, slot: usize) -> Option<&Plan> {
        NetworkPolicy::last_plan(self, slot)
    }
}

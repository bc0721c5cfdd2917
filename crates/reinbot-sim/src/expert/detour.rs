//! Demonstrations with detours ([`Detours`]): the expert's own plan, where before some moves
//! the arm first heads the opposite way for a while and then comes back. Good and bad actions
//! are then taken from the same states within one episode (and the episode still succeeds),
//! which imitation averages and an advantage can tell apart.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{ACTION_DIM, Env, Expert, ExpertEpisode, ExpertStyle, Mark, drive, v3};
use crate::SimError;
use crate::layout::{WORKSPACE_MAX, WORKSPACE_MIN};
use crate::tasks::Task;

/// How often and how far a demonstration backs away from the move it is about to make.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Detours {
    /// Probability that a move (a waypoint at least 2 cm from the previous one, the gripper
    /// unchanged) is preceded by a detour.
    pub probability: f32,
    /// How far the detour backs away, against the direction of the move (m).
    pub length: f32,
}

/// Moves shorter than this (m) take no detour: they are fine adjustments.
const MIN_MOVE: f32 = 0.02;

impl Detours {
    /// Refuses a probability outside [0, 1] or a negative or non-finite length, naming the field
    /// under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.probability) {
            return Err(format!(
                "`{prefix}.probability`: {} must lie in [0, 1]",
                self.probability
            ));
        }
        if !(self.length.is_finite() && self.length >= 0.0) {
            return Err(format!(
                "`{prefix}.length`: {} must be a finite distance ≥ 0 (m)",
                self.length
            ));
        }
        Ok(())
    }
}

impl Expert {
    /// Plans `task` as the expert would, then inserts detours: before a chosen move the arm
    /// goes `length` back from where the move starts and returns there. Detours add no
    /// sub-goals.
    pub fn plan_detours(
        task: Task,
        env: &Env,
        style: ExpertStyle,
        seed: u64,
        detours: Detours,
    ) -> Result<Expert, SimError> {
        let mut expert = Expert::plan(task, env, style, seed)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xDE70_0125);
        let (lo, hi) = (v3(WORKSPACE_MIN), v3(WORKSPACE_MAX));
        let mut plan = Vec::with_capacity(expert.plan.len() * 2);
        for (i, &wp) in expert.plan.iter().enumerate() {
            if let Some(&from) = i.checked_sub(1).and_then(|j| expert.plan.get(j)) {
                let moved = wp.pos - from.pos;
                if moved.length() >= MIN_MOVE
                    && wp.open == from.open
                    && rng.random_bool(detours.probability as f64)
                {
                    let away = (from.pos - moved.normalize() * detours.length).clamp(lo, hi);
                    let leg = |pos| super::Waypoint {
                        pos,
                        hold: 0,
                        mark: Mark::None,
                        tol: 0.01,
                        ..from
                    };
                    plan.push(leg(away));
                    plan.push(leg(from.pos));
                }
            }
            plan.push(wp);
        }
        expert.plan = plan;
        Ok(expert)
    }
}

/// Runs `task` with detours from the environment's current state, recording as
/// [`super::run_expert`] does (the whole script; success is the oracle at the last step).
pub fn run_detours(
    env: &mut Env,
    task: Task,
    detours: Detours,
    style: ExpertStyle,
    seed: u64,
    max_steps: u32,
    on_step: impl FnMut(&mut Env, &[f32; ACTION_DIM]),
) -> Result<ExpertEpisode, SimError> {
    let expert = Expert::plan_detours(task, env, style, seed, detours)?;
    drive(env, expert, max_steps, false, on_step)
}

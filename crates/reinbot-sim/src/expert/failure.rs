//! Scripted, systematic failures ([`FailureMode`]): the expert's own plan, cut short, shifted
//! or swapped for the sibling task's. Unlike zero-mean action noise, which imitation averages
//! away, these fail the same way from the same start, so data that holds them punishes a
//! policy that imitates everything and rewards one that can tell them apart by their return.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reinbot_core::FailureMode;

use super::{ACTION_DIM, Env, Expert, ExpertEpisode, ExpertStyle, Mark, Phase, Vec3, drive, v3};
use crate::SimError;
use crate::layout::{WORKSPACE_MAX, WORKSPACE_MIN};
use crate::tasks::Task;

/// Steps a stalled script holds still before it gives up.
const STALL_STEPS: u32 = 40;
/// How far a missing script passes over its target: up, so the fingers clear the handle,
/// knob, button, door and drawer front, and sideways by [`MISS_SIDEWAYS`] in a seeded
/// direction.
const MISS_UP: f32 = 0.10;
const MISS_SIDEWAYS: f32 = 0.05;

/// The first waypoint where the hand acts on the object: the pre-grasp descent, or for tasks
/// that start with a block in hand, the transport.
fn first_contact(expert: &Expert) -> usize {
    let at = |phase: Phase| expert.plan.iter().position(|w| w.phase == phase);
    at(Phase::PreGrasp)
        .or_else(|| at(Phase::Transport))
        .unwrap_or(expert.plan.len())
}

/// Tasks that start with a block in hand (placing, stacking) have no pre-grasp.
fn holds_block_at_start(expert: &Expert) -> bool {
    !expert.plan.iter().any(|w| w.phase == Phase::PreGrasp)
}

impl Expert {
    /// Plans a run of `task` that fails in the way `mode` names. Its sub-goals are those of the
    /// executed motion, as the expert's are.
    pub fn plan_failure(
        task: Task,
        env: &Env,
        style: ExpertStyle,
        seed: u64,
        mode: FailureMode,
    ) -> Result<Expert, SimError> {
        let mut expert = Expert::plan(task, env, style, seed)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xFA11);
        let contact = first_contact(&expert);
        match (mode, task.sibling()) {
            (FailureMode::Sibling, Some(other)) => {
                expert = Expert::plan_unchecked(other, env, style, seed)?;
                expert.task = task;
            }
            (FailureMode::Stall, _) => {
                expert.plan.truncate(contact);
                let last = expert.plan.last().copied();
                if let Some(mut hold) = last {
                    hold.hold = STALL_STEPS;
                    hold.mark = Mark::None;
                    expert.plan.push(hold);
                }
            }
            (FailureMode::Miss | FailureMode::Sibling, _) if holds_block_at_start(&expert) => {
                // Let go before reaching the target: release where the block was lifted.
                expert.plan.retain(|w| w.phase != Phase::Transport);
            }
            (FailureMode::Miss | FailureMode::Sibling, _) => {
                let angle = rng.random_range(0.0..std::f32::consts::TAU);
                let offset = Vec3::new(
                    angle.cos() * MISS_SIDEWAYS,
                    angle.sin() * MISS_SIDEWAYS,
                    MISS_UP,
                );
                let (lo, hi) = (v3(WORKSPACE_MIN), v3(WORKSPACE_MAX));
                for w in &mut expert.plan[contact..] {
                    w.pos = (w.pos + offset).clamp(lo, hi);
                }
            }
        }
        Ok(expert)
    }
}

/// Runs a failing script for `task` from the environment's current state, recording as
/// [`super::run_expert`] does; success is the oracle at the last step (a script can still
/// succeed by chance, and the flag says so).
pub fn run_failure(
    env: &mut Env,
    task: Task,
    mode: FailureMode,
    style: ExpertStyle,
    seed: u64,
    max_steps: u32,
    on_step: impl FnMut(&mut Env, &[f32; ACTION_DIM]),
) -> Result<ExpertEpisode, SimError> {
    let expert = Expert::plan_failure(task, env, style, seed, mode)?;
    drive(env, expert, max_steps, false, on_step)
}

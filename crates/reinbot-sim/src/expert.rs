//! Scripted experts: a phase planner per task (approach, pre-grasp pause, grasp, lift,
//! transport, release, retreat) and a proportional controller that follows it. A seeded
//! [`ExpertStyle`] varies speed, path directness, pauses and jerkiness, so that successful
//! demos differ in quality; Gaussian action noise makes some of them fail.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::env::{ACTION_DIM, Env};
use crate::layout::*;
use crate::scene::{BlockId, Solid, Vec3, v3};
use crate::state::{BlockPose, SceneState, free_spot};
use crate::tasks::{Task, drawer_place_point, stack_target, unstack_top};
use std::f32::consts::FRAC_PI_2;

mod detour;
mod failure;
pub use detour::{Detours, run_detours};
pub use failure::run_failure;

/// The phase a waypoint belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Approach,
    PreGrasp,
    Grasp,
    Lift,
    Transport,
    Manipulate,
    Release,
    Retreat,
    End,
}

/// A recorded sub-goal: the control step at which a phase ended: the first step the arm rests
/// at the phase's goal, or the step the gripper command changes. Ground truth for the
/// sub-goal detector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PhaseBoundary {
    pub step: u32,
    pub phase: Phase,
}

/// How a demo is executed. Sample one per demo with [`ExpertStyle::sample`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ExpertStyle {
    /// Largest action magnitude used (≤ 1).
    pub speed: f32,
    /// Proportional gain: fraction of the remaining error corrected per step.
    pub gain: f32,
    /// Steps the arm rests at a sub-goal before going on.
    pub pause: u32,
    /// Probability of an extra hesitation in the middle of a move.
    pub hesitation: f32,
    /// Size of the sideways detour on approach and transport moves (m).
    pub detour: f32,
    /// Standard deviation of the smooth (AR(1)) jitter added while moving.
    pub jerk: f32,
    /// Standard deviation of the white Gaussian noise added to every arm action.
    pub noise: f32,
}

impl ExpertStyle {
    /// A clean, direct, fast demo with no noise.
    pub fn clean() -> Self {
        Self {
            speed: 1.0,
            gain: 0.8,
            pause: 4,
            hesitation: 0.0,
            detour: 0.0,
            jerk: 0.0,
            noise: 0.0,
        }
    }

    /// Draws a style: `sloppiness` in [0, 1] widens the spread of slow, indirect, hesitant and
    /// jerky demos; `noise` is the action-noise standard deviation (paper: 0.05–0.15).
    pub fn sample(rng: &mut impl Rng, sloppiness: f32, noise: f32) -> Self {
        let s = sloppiness.clamp(0.0, 1.0);
        Self {
            speed: rng.random_range((0.7 - 0.35 * s)..=1.0),
            gain: rng.random_range((0.65 - 0.2 * s)..=0.9),
            pause: rng.random_range(4..=6 + (6.0 * s) as u32),
            hesitation: 0.3 * s,
            detour: rng.random_range(0.0..=(0.01 + 0.07 * s)),
            jerk: rng.random_range(0.0..=(0.02 + 0.25 * s)),
            noise: noise.max(0.0),
        }
    }
}

/// When a waypoint is recorded as a sub-goal.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mark {
    None,
    /// The step the waypoint starts (a gripper change).
    AtStart,
    /// The step the waypoint ends (after its rest).
    AtEnd,
}

#[derive(Debug, Clone, Copy)]
struct Waypoint {
    pos: Vec3,
    yaw: f32,
    open: bool,
    /// Steps to rest once reached.
    hold: u32,
    /// Distance under which the waypoint counts as reached.
    tol: f32,
    phase: Phase,
    mark: Mark,
}

/// Steps after which a waypoint that cannot be reached is given up.
const WAYPOINT_TIMEOUT: u32 = 60;
const SAFE_Z: f32 = 0.2;
/// Height the hand rises to before moving elsewhere.
const CLEAR_Z: f32 = 0.12;
const GRIP_STEPS: u32 = 4;

/// A scripted expert for one task, planned from the scene at the start of the task.
pub struct Expert {
    task: Task,
    plan: Vec<Waypoint>,
    index: usize,
    steps_here: u32,
    resting: Option<u32>,
    hesitating: u32,
    step: u32,
    boundaries: Vec<PhaseBoundary>,
    jitter: [f32; 4],
    style: ExpertStyle,
    rng: ChaCha8Rng,
    max_pos_step: f32,
    max_yaw_step: f32,
}

struct Planner {
    plan: Vec<Waypoint>,
    pos: Vec3,
    yaw: f32,
    open: bool,
    style: ExpertStyle,
}

impl Planner {
    fn go(&mut self, pos: Vec3, phase: Phase) -> &mut Self {
        self.push(pos, self.yaw, phase, 0, Mark::None)
    }
    fn go_yaw(&mut self, pos: Vec3, yaw: f32, phase: Phase) -> &mut Self {
        self.push(pos, yaw, phase, 0, Mark::None)
    }
    /// Move and rest there: a sub-goal the arm stops at.
    fn stop_at(&mut self, pos: Vec3, phase: Phase) -> &mut Self {
        let hold = self.style.pause;
        self.push(pos, self.yaw, phase, hold, Mark::AtEnd)
    }
    fn gripper(&mut self, open: bool, phase: Phase) -> &mut Self {
        if self.open == open {
            return self;
        }
        self.open = open;
        self.push(self.pos, self.yaw, phase, GRIP_STEPS, Mark::AtStart)
    }
    /// A long move that may take a detour through a via point.
    fn travel(&mut self, pos: Vec3, phase: Phase, rng: &mut impl Rng) -> &mut Self {
        if self.style.detour > 0.0 {
            let d = pos - self.pos;
            let side = Vec3::new(-d.y, d.x, 0.0).normalize_or_zero();
            let via = self.pos.lerp(pos, 0.5)
                + side * rng.random_range(-1.0..=1.0) * self.style.detour
                + Vec3::Z * rng.random_range(0.0..=self.style.detour);
            let via = via.clamp(v3(WORKSPACE_MIN), v3(WORKSPACE_MAX));
            self.push(via, self.yaw, phase, 0, Mark::None);
            self.plan.last_mut().expect("just pushed").tol = 0.02;
        }
        self.go(pos, phase)
    }
    fn push(&mut self, pos: Vec3, yaw: f32, phase: Phase, hold: u32, mark: Mark) -> &mut Self {
        self.pos = pos;
        self.yaw = yaw;
        self.plan.push(Waypoint {
            pos,
            yaw,
            open: self.open,
            hold,
            tol: 0.004,
            phase,
            mark,
        });
        self
    }
}

/// Wrist yaws that close the fingers across a face of the block, nearest the current yaw,
/// leaving room to turn by `then_turn` within the joint limit.
fn grasp_yaw(block: &BlockPose, solid: &Solid, current: f32, then_turn: f32) -> Option<f32> {
    let base = block.yaw();
    let mut best: Option<f32> = None;
    for k in -5..=5 {
        let yaw = base + k as f32 * FRAC_PI_2;
        let end = yaw + then_turn;
        if yaw.abs() > YAW_LIMIT - 0.05 || end.abs() > YAW_LIMIT - 0.05 {
            continue;
        }
        let closing = Vec3::new(yaw.cos(), yaw.sin(), 0.0);
        let extent = solid.half_extent_along(block.rot.inverse() * closing);
        if 2.0 * extent > GRIPPER_MAX_WIDTH - 0.012 {
            continue;
        }
        if best.is_none_or(|b| (yaw - current).abs() < (b - current).abs()) {
            best = Some(yaw);
        }
    }
    best
}

/// TCP height for grasping a block resting at `pos`: fingertips a little above its bottom.
fn grasp_height(pos: Vec3, solid: &Solid) -> f32 {
    let hz = solid.half_height();
    (pos.z - 0.5 * hz).max(WORKSPACE_MIN[2] + 0.002)
}

/// The drawer: hook behind the handle and pull, or push it shut.
fn plan_drawer(p: &mut Planner, state: &SceneState, task: Task) -> Result<(), SimError> {
    use Task::*;
    let d = state.drawer;
    let x = state.layout.drawer_origin[0];
    let front = state.layout.drawer_origin[1] - d + DRAWER_Y[0];
    let bar_y = state.layout.drawer_origin[1] - d + HANDLE_BAR_CENTER[1];
    let bar_inner = bar_y + HANDLE_BAR_HALF[1];
    let bar_outer = bar_y - HANDLE_BAR_HALF[1];
    let z = 0.03;
    p.gripper(false, Phase::Grasp);
    if task == OpenDrawer {
        let gap = (bar_inner + front) / 2.0;
        p.go_yaw(Vec3::new(x, gap, 0.15), 0.0, Phase::Approach);
        p.stop_at(Vec3::new(x, gap, z), Phase::PreGrasp);
        let contact = gap - FINGER_HALF[1] - bar_inner;
        let pull = contact + (DRAWER_TRAVEL - d - 0.004);
        p.stop_at(Vec3::new(x, gap - pull, z), Phase::Manipulate);
        p.go(Vec3::new(x, gap - pull, 0.15), Phase::Retreat);
    } else {
        let start = bar_outer - FINGER_HALF[1] - 0.02;
        let closed_outer =
            state.layout.drawer_origin[1] + HANDLE_BAR_CENTER[1] - HANDLE_BAR_HALF[1];
        let end = closed_outer - FINGER_HALF[1] - 0.002;
        p.go_yaw(Vec3::new(x, start, 0.15), 0.0, Phase::Approach);
        p.stop_at(Vec3::new(x, start, z + 0.005), Phase::PreGrasp);
        p.stop_at(Vec3::new(x, end, z + 0.005), Phase::Manipulate);
        p.go(Vec3::new(x, end - 0.03, z + 0.005), Phase::Retreat);
        p.go(Vec3::new(x, end - 0.03, 0.15), Phase::Retreat);
    }
    Ok(())
}

/// The sliding door: push its knob sideways.
fn plan_slider(p: &mut Planner, state: &SceneState, task: Task) -> Result<(), SimError> {
    use Task::*;
    let knob_x = state.layout.slider_origin[0] + state.slider + SLIDER_KNOB_OFFSET[0];
    let knob_y = state.layout.slider_origin[1] + SLIDER_KNOB_OFFSET[1] - 0.003;
    let contact = SLIDER_KNOB_HALF[0] + 2.0 * FINGER_HALF[0];
    let dir = if task == MoveSliderLeft { -1.0 } else { 1.0 };
    let start = knob_x - dir * (contact + 0.02);
    let goal_pos = if dir < 0.0 {
        0.003
    } else {
        SLIDER_TRAVEL - 0.003
    };
    let end = state.layout.slider_origin[0] + goal_pos - dir * contact;
    let z = 0.035;
    p.gripper(false, Phase::Grasp);
    p.go_yaw(Vec3::new(start, knob_y, 0.16), 0.0, Phase::Approach);
    p.stop_at(Vec3::new(start, knob_y, z), Phase::PreGrasp);
    p.stop_at(Vec3::new(end, knob_y, z), Phase::Manipulate);
    p.go(Vec3::new(end, knob_y, 0.16), Phase::Retreat);
    Ok(())
}

/// The button: press it down.
fn plan_button(p: &mut Planner, state: &SceneState) -> Result<(), SimError> {
    let (x, y) = (
        state.layout.button_base_center[0],
        state.layout.button_base_center[1],
    );
    let top = BUTTON_CAP_REST_Z + BUTTON_CAP_HALF[2];
    p.gripper(false, Phase::Grasp);
    p.go_yaw(Vec3::new(x, y, 0.12), 0.0, Phase::Approach);
    p.go(Vec3::new(x, y, top + 0.02), Phase::PreGrasp);
    p.stop_at(Vec3::new(x, y, top - 0.013), Phase::Manipulate);
    p.go(Vec3::new(x, y, 0.12), Phase::Retreat);
    Ok(())
}

/// The switch: push its knob along its slot.
fn plan_switch(p: &mut Planner, state: &SceneState, task: Task) -> Result<(), SimError> {
    use Task::*;
    let knob_x = state.layout.switch_origin[0] + state.switch;
    let y = state.layout.switch_origin[1];
    // Turned a quarter, the closed fingers are thin along x: FINGER_HALF[1] wide.
    let contact = SWITCH_KNOB_HALF[0] + FINGER_HALF[1];
    let dir = if task == TurnOnLightbulb { 1.0 } else { -1.0 };
    let start = knob_x - dir * (contact + 0.008);
    let goal_pos = if dir > 0.0 {
        SWITCH_TRAVEL - 0.002
    } else {
        0.002
    };
    let end = state.layout.switch_origin[0] + goal_pos - dir * contact;
    let z = 0.02;
    p.gripper(false, Phase::Grasp);
    p.go_yaw(Vec3::new(start, y, 0.16), FRAC_PI_2, Phase::Approach);
    p.stop_at(Vec3::new(start, y, z), Phase::PreGrasp);
    p.stop_at(Vec3::new(end, y, z), Phase::Manipulate);
    p.go(Vec3::new(end, y, 0.16), Phase::Retreat);
    Ok(())
}

/// Lift a block from where it rests (table, cabinet top or drawer).
fn plan_lift(
    p: &mut Planner,
    state: &SceneState,
    rng: &mut ChaCha8Rng,
    b: BlockId,
) -> Result<(), SimError> {
    let pose = *state.block(b);
    let solid = state.solids[b.index()];
    pick(p, &pose, &solid, 0.0, rng, b)?;
    p.go(Vec3::new(p.pos.x, p.pos.y, p.pos.z + 0.1), Phase::Lift);
    Ok(())
}

/// Grasp a block, turn it a quarter and put it down.
fn plan_rotate(
    p: &mut Planner,
    state: &SceneState,
    task: Task,
    rng: &mut ChaCha8Rng,
    b: BlockId,
) -> Result<(), SimError> {
    use Task::*;
    let pose = *state.block(b);
    let solid = state.solids[b.index()];
    let turn = if matches!(task, RotateBlockLeft(_)) {
        1.0
    } else {
        -1.0
    } * (FRAC_PI_2 + 0.1);
    let yaw = pick(p, &pose, &solid, turn, rng, b)?;
    let at = p.pos;
    p.go(at + Vec3::Z * 0.012, Phase::Lift);
    p.go_yaw(at + Vec3::Z * 0.012, yaw + turn, Phase::Manipulate);
    p.stop_at(at + Vec3::Z * 0.004, Phase::Manipulate);
    p.gripper(true, Phase::Release);
    p.go(at + Vec3::Z * 0.08, Phase::Retreat);
    Ok(())
}

/// Push a block sideways with the closed fingers.
fn plan_push(
    p: &mut Planner,
    state: &SceneState,
    task: Task,
    rng: &mut ChaCha8Rng,
    b: BlockId,
) -> Result<(), SimError> {
    use Task::*;
    let pose = *state.block(b);
    let solid = state.solids[b.index()];
    let dir = if matches!(task, PushBlockLeft(_)) {
        -1.0
    } else {
        1.0
    };
    let ex = solid.half_extent_along(pose.rot.inverse() * Vec3::X);
    let start = pose.pos.x - dir * (ex + 2.0 * FINGER_HALF[0] + 0.025);
    let z = solid.half_height().min(0.012);
    p.gripper(false, Phase::Grasp);
    p.travel(
        Vec3::new(start, pose.pos.y, pose.pos.z + solid.half_height() + 0.06),
        Phase::Approach,
        rng,
    );
    p.go_yaw(p.pos, 0.0, Phase::Approach);
    p.stop_at(Vec3::new(start, pose.pos.y, z), Phase::PreGrasp);
    p.stop_at(
        Vec3::new(start + dir * 0.17, pose.pos.y, z),
        Phase::Manipulate,
    );
    p.go(
        Vec3::new(start + dir * 0.17, pose.pos.y, 0.1),
        Phase::Retreat,
    );
    Ok(())
}

/// Put the held block in the drawer, on the shelf or on another block.
fn plan_place(
    p: &mut Planner,
    env: &Env,
    state: &SceneState,
    task: Task,
    rng: &mut ChaCha8Rng,
) -> Result<(), SimError> {
    use Task::*;
    // Where the held block's centre sits below the TCP and how far its bottom reaches.
    let held_drop = |state: &SceneState| -> Option<f32> {
        let b = state.grasped?;
        let offset = env.held_offset()?;
        let solid = state.solids[b.index()];
        let ez = solid.half_extent_along(state.block(b).rot.inverse() * Vec3::Z);
        Some(offset.z - ez)
    };
    let symbolic = state.symbolic();
    let drop = held_drop(state).ok_or_else(|| SimError::NotApplicable {
        task: task.name(),
        why: "nothing is held".into(),
    })?;
    let (target, surface) = match task {
        PlaceInDrawer => {
            let [x, y] = drawer_place_point(state.layout, state.drawer);
            (
                Vec3::new(x + rng.random_range(-0.03..=0.03), y, 0.0),
                state.layout.drawer_origin[2] + DRAWER_BOTTOM[1],
            )
        }
        PlaceInSlider => {
            let taken: Vec<[f32; 2]> = BlockId::ALL
                .iter()
                .filter(|b| state.on_shelf(**b))
                .map(|b| [state.block(*b).pos.x, state.block(*b).pos.y])
                .collect();
            let mut best = (state.layout.shelf_place_x[0], -1.0f32);
            for _ in 0..20 {
                let x =
                    rng.random_range(state.layout.shelf_place_x[0]..=state.layout.shelf_place_x[1]);
                let d = taken
                    .iter()
                    .map(|q| (q[0] - x).abs())
                    .fold(f32::INFINITY, f32::min);
                if d > best.1 {
                    best = (x, d);
                }
            }
            let y = (state.layout.shelf_place_y[0] + state.layout.shelf_place_y[1]) / 2.0;
            (Vec3::new(best.0, y, 0.0), SHELF_TOP)
        }
        _ => {
            let under = stack_target(&symbolic).ok_or_else(|| SimError::NotApplicable {
                task: task.name(),
                why: "no free block to stack on".into(),
            })?;
            let u = state.block(under);
            (
                Vec3::new(u.pos.x, u.pos.y, 0.0),
                u.pos.z + state.solids[under.index()].half_height(),
            )
        }
    };
    let safe = SAFE_Z.max(surface + 0.1);
    let place_z = surface + 0.006 - drop;
    p.go(Vec3::new(p.pos.x, p.pos.y, safe), Phase::Lift);
    p.travel(Vec3::new(target.x, target.y, safe), Phase::Transport, rng);
    p.go(
        Vec3::new(target.x, target.y, place_z + 0.03),
        Phase::Transport,
    );
    p.go(Vec3::new(target.x, target.y, place_z), Phase::Transport);
    p.gripper(true, Phase::Release);
    p.go(Vec3::new(target.x, target.y, safe), Phase::Retreat);
    Ok(())
}

/// Take the top block off a stack and put it on the table.
fn plan_unstack(
    p: &mut Planner,
    state: &SceneState,
    task: Task,
    rng: &mut ChaCha8Rng,
) -> Result<(), SimError> {
    let symbolic = state.symbolic();
    let top = unstack_top(&symbolic).ok_or_else(|| SimError::NotApplicable {
        task: task.name(),
        why: "no stack".into(),
    })?;
    let pose = *state.block(top);
    let solid = state.solids[top.index()];
    let grasp_z = grasp_height(pose.pos, &solid);
    pick(p, &pose, &solid, 0.0, rng, top)?;
    let above = Vec3::new(p.pos.x, p.pos.y, pose.pos.z + 0.08);
    p.go(above, Phase::Lift);
    let taken: Vec<[f32; 2]> = BlockId::ALL
        .iter()
        .filter(|b| **b != top)
        .map(|b| [state.block(*b).pos.x, state.block(*b).pos.y])
        .collect();
    let spot = free_spot(rng, state.layout, &taken, BLOCK_MIN_SPACING);
    let put_z = solid.half_height() + 0.004 - (pose.pos.z - grasp_z);
    p.travel(Vec3::new(spot[0], spot[1], above.z), Phase::Transport, rng);
    p.go(Vec3::new(spot[0], spot[1], put_z + 0.02), Phase::Transport);
    p.go(Vec3::new(spot[0], spot[1], put_z), Phase::Transport);
    p.gripper(true, Phase::Release);
    p.go(Vec3::new(spot[0], spot[1], put_z + 0.08), Phase::Retreat);
    Ok(())
}

impl Expert {
    /// Plans `task` from the environment's current scene.
    pub fn plan(task: Task, env: &Env, style: ExpertStyle, seed: u64) -> Result<Expert, SimError> {
        if let Some(why) = task.precondition_failure(&env.state().symbolic()) {
            return Err(SimError::NotApplicable {
                task: task.name(),
                why: why.into(),
            });
        }
        Expert::plan_unchecked(task, env, style, seed)
    }

    /// Plans `task`'s motion whether or not its precondition holds (a failure script runs a
    /// sibling's motion where it can achieve nothing).
    fn plan_unchecked(
        task: Task,
        env: &Env,
        style: ExpertStyle,
        seed: u64,
    ) -> Result<Expert, SimError> {
        let state = env.state();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut p = Planner {
            plan: Vec::new(),
            pos: state.tcp,
            yaw: state.yaw,
            open: env.gripper_width() > 0.001 && state.grasped.is_none(),
            style,
        };
        // A task that ended on success may leave the hand low among things, or open around a
        // block it just let go of: rise clear first, before the gripper changes.
        let near_block = state
            .blocks
            .iter()
            .any(|b| (b.pos - state.tcp).length() < 0.08);
        if state.grasped.is_none() && (state.tcp.z < CLEAR_Z || near_block) {
            let z = CLEAR_Z.max(state.tcp.z + 0.06).min(WORKSPACE_MAX[2]);
            p.go(Vec3::new(state.tcp.x, state.tcp.y, z), Phase::Retreat);
        }
        use Task::*;
        match task {
            OpenDrawer | CloseDrawer => plan_drawer(&mut p, &state, task)?,
            MoveSliderLeft | MoveSliderRight => plan_slider(&mut p, &state, task)?,
            TurnOnLed | TurnOffLed => plan_button(&mut p, &state)?,
            TurnOnLightbulb | TurnOffLightbulb => plan_switch(&mut p, &state, task)?,
            LiftBlockTable(b) | LiftBlockSlider(b) | LiftBlockDrawer(b) => {
                plan_lift(&mut p, &state, &mut rng, b)?
            }
            RotateBlockLeft(b) | RotateBlockRight(b) => {
                plan_rotate(&mut p, &state, task, &mut rng, b)?
            }
            PushBlockLeft(b) | PushBlockRight(b) => plan_push(&mut p, &state, task, &mut rng, b)?,
            PlaceInDrawer | PlaceInSlider | StackBlock => {
                plan_place(&mut p, env, &state, task, &mut rng)?
            }
            UnstackBlock => plan_unstack(&mut p, &state, task, &mut rng)?,
        }
        let cfg = env.config();
        Ok(Expert {
            task,
            plan: p.plan,
            index: 0,
            steps_here: 0,
            resting: None,
            hesitating: 0,
            step: 0,
            boundaries: Vec::new(),
            jitter: [0.0; 4],
            style,
            rng,
            max_pos_step: cfg.max_pos_step,
            max_yaw_step: cfg.max_yaw_step,
        })
    }

    pub fn task(&self) -> Task {
        self.task
    }

    /// True once every waypoint has been executed.
    pub fn done(&self) -> bool {
        self.index >= self.plan.len()
    }

    /// Sub-goals recorded so far (the final step is added by [`Expert::finish`]).
    pub fn boundaries(&self) -> &[PhaseBoundary] {
        &self.boundaries
    }

    /// Records the episode's last step as a sub-goal and returns all of them.
    pub fn finish(mut self, last_step: u32) -> Vec<PhaseBoundary> {
        self.boundaries.retain(|b| b.step < last_step);
        self.boundaries.push(PhaseBoundary {
            step: last_step,
            phase: Phase::End,
        });
        self.boundaries
    }

    /// The next action for the environment's current state.
    pub fn act(&mut self, env: &Env) -> [f32; ACTION_DIM] {
        let step = self.step;
        self.step += 1;
        let Some(wp) = self.plan.get(self.index).copied() else {
            let open = self.plan.last().is_none_or(|w| w.open);
            return self.noisy([0.0; 4], if open { 1.0 } else { -1.0 }, false);
        };
        // A gripper change ends a phase; at the very first step there is none to end.
        if self.steps_here == 0 && wp.mark == Mark::AtStart && step > 0 {
            self.boundaries.push(PhaseBoundary {
                step,
                phase: wp.phase,
            });
        }
        self.steps_here += 1;
        let state = env.state();
        let grip = if wp.open { 1.0 } else { -1.0 };
        if let Some(left) = self.resting {
            if left <= 1 {
                self.resting = None;
                self.advance();
            } else {
                self.resting = Some(left - 1);
            }
            return self.noisy([0.0; 4], grip, false);
        }
        let err = wp.pos - state.tcp;
        let yaw_err = wp.yaw - state.yaw;
        let reached = err.length() < wp.tol && yaw_err.abs() < 0.03;
        if reached || self.steps_here > WAYPOINT_TIMEOUT {
            if wp.hold > 0 {
                // The arm has come to rest here: this step is the sub-goal.
                if wp.mark == Mark::AtEnd {
                    self.boundaries.push(PhaseBoundary {
                        step,
                        phase: wp.phase,
                    });
                }
                self.resting = Some(wp.hold);
                return self.noisy([0.0; 4], grip, false);
            }
            self.advance();
            return self.act_again(env, step);
        }
        if self.hesitating > 0 {
            self.hesitating -= 1;
            return self.noisy([0.0; 4], grip, false);
        }
        // A hesitation: rest a few steps mid-move, then carry on towards the same waypoint.
        if self.style.hesitation > 0.0
            && self.steps_here == 3
            && self.rng.random_bool(self.style.hesitation as f64)
        {
            self.hesitating = self.rng.random_range(2..=5);
        }
        let g = self.style.gain;
        let mut v = err * (g / self.max_pos_step);
        let m = v.abs().max_element();
        if m > self.style.speed {
            v *= self.style.speed / m;
        }
        let w = (yaw_err * g / self.max_yaw_step).clamp(-self.style.speed, self.style.speed);
        self.noisy([v.x, v.y, v.z, w], grip, true)
    }

    /// Re-enters `act` once after a zero-length waypoint so no step is spent idle.
    fn act_again(&mut self, env: &Env, step: u32) -> [f32; ACTION_DIM] {
        self.step = step;
        self.act(env)
    }

    fn advance(&mut self) {
        self.index += 1;
        self.steps_here = 0;
    }

    fn noisy(&mut self, arm: [f32; 4], grip: f32, moving: bool) -> [f32; ACTION_DIM] {
        let mut a = [arm[0], arm[1], arm[2], arm[3], grip];
        if moving && self.style.jerk > 0.0 {
            let n = Normal::new(0.0, self.style.jerk)
                .expect("jerk is a finite, non-negative deviation");
            for (j, v) in self.jitter.iter_mut().enumerate() {
                *v = 0.6 * *v + n.sample(&mut self.rng);
                a[j] += *v;
            }
        }
        if self.style.noise > 0.0 {
            let n = Normal::new(0.0, self.style.noise)
                .expect("noise is a finite, non-negative deviation");
            for v in a.iter_mut().take(4) {
                *v += n.sample(&mut self.rng);
            }
        }
        a.map(|v| v.clamp(-1.0, 1.0))
    }
}

/// Appends approach, pre-grasp pause and grasp of a block; returns the grasp yaw.
fn pick(
    p: &mut Planner,
    pose: &BlockPose,
    solid: &Solid,
    then_turn: f32,
    rng: &mut impl Rng,
    b: BlockId,
) -> Result<f32, SimError> {
    let yaw = grasp_yaw(pose, solid, p.yaw, then_turn).ok_or_else(|| SimError::NotApplicable {
        task: format!("grasp {} block", b.name()),
        why: "no wrist yaw fits the block between the fingers".into(),
    })?;
    let above = Vec3::new(
        pose.pos.x,
        pose.pos.y,
        pose.pos.z + solid.half_height() + 0.07,
    );
    p.gripper(true, Phase::Approach);
    p.travel(above, Phase::Approach, rng);
    p.go_yaw(above, yaw, Phase::Approach);
    p.stop_at(
        Vec3::new(pose.pos.x, pose.pos.y, grasp_height(pose.pos, solid)),
        Phase::PreGrasp,
    );
    p.gripper(false, Phase::Grasp);
    Ok(yaw)
}

/// The outcome of one expert episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExpertEpisode {
    pub task: String,
    pub success: bool,
    pub steps: u32,
    pub boundaries: Vec<PhaseBoundary>,
}

/// Runs the expert for `task` from the environment's current state. With `stop_on_success`
/// the episode ends as soon as the oracle says so (the evaluation protocol); otherwise it
/// runs the whole script and success is the oracle at the last step (what a dataset
/// records). `on_step` sees each action before it is applied.
pub fn run_expert(
    env: &mut Env,
    task: Task,
    style: ExpertStyle,
    seed: u64,
    max_steps: u32,
    stop_on_success: bool,
    on_step: impl FnMut(&mut Env, &[f32; ACTION_DIM]),
) -> Result<ExpertEpisode, SimError> {
    let expert = Expert::plan(task, env, style, seed)?;
    drive(env, expert, max_steps, stop_on_success, on_step)
}

/// Runs a planned expert from the environment's current state (see [`run_expert`]).
fn drive(
    env: &mut Env,
    mut expert: Expert,
    max_steps: u32,
    stop_on_success: bool,
    mut on_step: impl FnMut(&mut Env, &[f32; ACTION_DIM]),
) -> Result<ExpertEpisode, SimError> {
    let task = expert.task;
    let start = env.state();
    let mut steps = 0;
    let mut success = false;
    while steps < max_steps && !expert.done() {
        let action = expert.act(env);
        on_step(env, &action);
        env.step(&action)?;
        steps += 1;
        success = task.success(&start, &env.state());
        if success && stop_on_success {
            break;
        }
    }
    Ok(ExpertEpisode {
        task: task.name(),
        success,
        steps,
        boundaries: expert.finish(steps.saturating_sub(1)),
    })
}

/// Puts the environment in a seeded start state from which `task` can begin. Tasks that start
/// with a block in hand (placing, stacking) begin after a clean expert lift; lifting a block
/// from the cabinet or the drawer begins after clean experts have put it there.
pub fn prepare(env: &mut Env, task: Task, seed: u64) -> Result<(), SimError> {
    use rand::seq::IteratorRandom;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let distractors = env.config().variation.distractors as usize;
    'draw: for _ in 0..200 {
        let initial =
            crate::state::InitialState::sample(&mut rng, env.config().layout(), distractors);
        env.reset_to(&initial);
        let symbolic = env.state().symbolic();
        if task.precondition_failure(&symbolic).is_none() {
            return Ok(());
        }
        let setup: Vec<Task> = match task {
            Task::PlaceInDrawer | Task::PlaceInSlider | Task::StackBlock => {
                match symbolic.free_on_table().choose(&mut rng) {
                    Some(block) => vec![Task::LiftBlockTable(block)],
                    None => continue,
                }
            }
            Task::LiftBlockSlider(b) => vec![Task::LiftBlockTable(b), Task::PlaceInSlider],
            Task::LiftBlockDrawer(b) => vec![Task::LiftBlockTable(b), Task::PlaceInDrawer],
            _ => continue,
        };
        let mut planned = symbolic;
        for &step in &setup {
            if step.precondition_failure(&planned).is_some() {
                continue 'draw;
            }
            planned = step.effect(&planned);
        }
        if task.precondition_failure(&planned).is_some() {
            continue;
        }
        for step in setup {
            let done = run_expert(
                env,
                step,
                ExpertStyle::clean(),
                rng.random(),
                env.config().ep_len,
                false,
                |_, _| {},
            )?;
            if !done.success {
                continue 'draw;
            }
        }
        if task.precondition_failure(&env.state().symbolic()).is_none() {
            return Ok(());
        }
    }
    Err(SimError::NotApplicable {
        task: task.name(),
        why: "no start state found for it in 200 draws".into(),
    })
}

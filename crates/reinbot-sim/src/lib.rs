//! # reinbot-sim
//!
//! The built-in CALVIN-style tabletop simulator reinbot trains and evaluates on.
//!
//! - **Physics**: [rapier3d](https://rapier.rs). A table with a sliding door on a cabinet, a
//!   drawer, a push button that toggles an LED, a switch that turns a light bulb on and off,
//!   and three blocks (red cube, larger flat blue block, long pink block). Door, drawer,
//!   button and switch are dynamic bodies on prismatic joints with limits, moved by contact
//!   with the gripper (the drawer is pulled by hooking the fingers behind its handle).
//! - **Robot**: a gantry arm with four actuated joints (x, y, z, wrist yaw) and a parallel
//!   gripper, driven by relative end-effector actions `[Δx, Δy, Δz, Δyaw, gripper]` in
//!   [-1, 1] at `control_hz`. The hand and fingers are kinematic bodies; a motion that would
//!   run the hand (or what it holds) into fixed geometry is cut short by a shape cast.
//!   **Grasps are stabilised**: when the closing fingers meet a block, the fingers stop at
//!   the block's width and a fixed joint holds the block to the hand until the gripper opens
//!   (contacts between the held block and the fingers are switched off meanwhile). Blocks
//!   otherwise collide, slide, topple and fall under rapier's contact solver.
//! - **Cameras**: a static camera (default 96×96) and a gripper camera (64×64), drawn by
//!   the software rasterizer in [`render`] (z-buffer, near-plane clipping, flat shading).
//! - **Tasks**: 33 of CALVIN's 34 task types ([`Task`]), each with an oracle comparing the
//!   scene at the subtask's start with now, symbolic preconditions and effects, four training
//!   and two held-out instructions. `push_into_drawer` is missing: the drawer here stands on
//!   the table, so nothing pushed along the table top can fall into it.
//! - **Experts**: a scripted phase planner per task ([`expert`]) whose demos vary with a seed
//!   in speed, path directness, pauses and jerkiness, plus Gaussian action noise.
//! - **Scenes**: four table layouts as CALVIN's environments A–D ([`layout::Layout`], chosen by
//!   `SimConfig::scene`): the fixtures stand elsewhere and the table looks different.
//! - **Chains**: the CALVIN protocol's 5-task chains ([`chain`]), and [`VecEnv`] for stepping
//!   many environments on worker threads.

pub mod bench;
pub mod chain;
pub mod config;
pub mod env;
pub mod expert;
pub mod layout;
pub mod render;
pub mod report;
pub mod scene;
pub mod state;
pub mod tasks;
pub mod vec_env;

pub use chain::{ChainSampler, sample_chain};
pub use config::{SimConfig, Variation};
pub use env::{ACTION_DIM, Env, Observation, ROBOT_OBS_DIM, SCENE_OBS_DIM};
pub use expert::{
    Detours, Expert, ExpertEpisode, ExpertStyle, Phase, PhaseBoundary, prepare, run_detours,
    run_expert, run_failure,
};
pub use layout::TableTexture;
pub use reinbot_core::Image;
pub use reinbot_core::Suite;
pub use scene::BlockId;
pub use state::{InitialState, Place, SceneState, Symbolic};
pub use tasks::Task;
pub use vec_env::VecEnv;

/// Errors from the simulator. Every one names what was wrong and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("action has {got} values, expected {expected} ([dx, dy, dz, dyaw, gripper])")]
    ActionLength { expected: usize, got: usize },
    #[error("action value {index} is {value}, expected a finite number")]
    ActionNotFinite { index: usize, value: f32 },
    #[error("sim config field `{field}`: expected {expected}")]
    Config {
        field: &'static str,
        expected: &'static str,
    },
    #[error("unknown task `{0}`; expected one of: {names}", names = crate::Task::names())]
    UnknownTask(String),
    #[error("task `{task}` cannot start here: {why}")]
    NotApplicable { task: String, why: String },
    #[error("{envs} environments but {actions} actions")]
    BatchSize { envs: usize, actions: usize },
    #[error("could not start {threads} worker threads: {message}")]
    ThreadPool { threads: usize, message: String },
}

//! Dataset column names (LeRobot's where LeRobot has one), defined once for every crate that
//! reads or writes them.

/// Robot proprioception per step (`robot_obs`).
pub const STATE: &str = "observation.state";
/// Scene state per step (`scene_obs`).
pub const ENV_STATE: &str = "observation.environment_state";
pub const ACTION: &str = "action";
/// The dense reward total per step (the reward pass writes it).
pub const REWARD: &str = "next.reward";
pub const DONE: &str = "next.done";
pub const SUCCESS: &str = "next.success";
/// Camera features are `observation.images.<name>`.
pub const IMAGE_PREFIX: &str = "observation.images.";
/// The built-in simulator's cameras.
pub const STATIC_CAMERA: &str = "observation.images.static";
pub const GRIPPER_CAMERA: &str = "observation.images.gripper";

/// Columns the reward pass adds: the raw components r1..r4 per step.
pub const COMPONENTS: &str = "reward.components";
pub const SUBGOAL_INDEX: &str = "reward.subgoal_index";
pub const IS_SUBGOAL: &str = "reward.is_subgoal";
pub const SPARSE: &str = "reward.sparse";
pub const SUBGOAL_SPARSE: &str = "reward.subgoal_sparse";
/// Dense return-to-go vector [g, g1, …, gK] under the recorded config.
pub const RTG: &str = "rtg.dense_full";
pub const RTG_SPARSE: &str = "rtg.sparse";
pub const RTG_SUBGOAL_SPARSE: &str = "rtg.subgoal_sparse";

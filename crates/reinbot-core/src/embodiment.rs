//! A robot's conventions, in its data's own units: how long its state and action rows are,
//! which values are the arm and the gripper, what the gripper's values mean, which state
//! values are joints (for sub-goals) and which cameras the policy sees. It is written once
//! (`reinbot dataset inspect --write`, or by reinbot's own collectors as
//! `meta/embodiment.toml`), stored in every checkpoint, and read by reward, training,
//! evaluation and the policy server, so nothing is converted on the way to or from a robot.

use serde::{Deserialize, Serialize};

use crate::vocab::{CameraFit, GripperKind};

/// The file beside a dataset's `info.json` that states its embodiment.
pub const EMBODIMENT_FILE: &str = "meta/embodiment.toml";

/// An embodiment that does not fit itself or its data; `field` is the TOML path to set.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("embodiment.{field}: {message}")]
pub struct EmbodimentError {
    pub field: String,
    pub message: String,
}

impl EmbodimentError {
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
        }
    }
}

/// One side of the gripper (its sensed state or its command).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperChannel {
    /// Index in the row (`observation.state` or `action`).
    pub index: usize,
    /// The value when fully closed.
    pub closed: f32,
    /// The value when fully open (below `closed` where, e.g., +1 means close).
    pub open: f32,
    pub kind: GripperKind,
}

impl GripperChannel {
    /// How open a value is: 0 at `closed`, 1 at `open`.
    pub fn openness(&self, v: f32) -> f32 {
        (v - self.closed) / (self.open - self.closed)
    }

    /// Whether a value is nearer open than closed.
    pub fn is_open(&self, v: f32) -> bool {
        self.openness(v) > 0.5
    }

    /// The value of a binary channel for open or closed.
    pub fn value(&self, open: bool) -> f32 {
        if open { self.open } else { self.closed }
    }

    /// A value kept within [closed, open] (either order).
    pub fn clamp(&self, v: f32) -> f32 {
        v.clamp(self.closed.min(self.open), self.closed.max(self.open))
    }

    /// A predicted value in the channel's units: a binary one snapped to open or closed.
    pub fn snap(&self, v: f32) -> f32 {
        match self.kind {
            GripperKind::Binary => self.value(self.is_open(v)),
            GripperKind::Continuous => self.clamp(v),
        }
    }
}

/// The gripper's state and command channels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gripper {
    pub state: GripperChannel,
    pub action: GripperChannel,
}

/// One camera the policy sees.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraInput {
    /// Dataset key (`observation.images.<name>`).
    pub key: String,
    /// How a frame whose aspect differs from the network's input keeps its aspect.
    #[serde(default)]
    pub fit: CameraFit,
}

/// A robot's state, action, gripper and camera conventions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Embodiment {
    /// Values per `observation.state` row.
    pub state_dim: usize,
    /// Values per `action` row.
    pub action_dim: usize,
    /// State indices the network reads as the arm (a continuous gripper state joins them).
    pub state_arm: Vec<usize>,
    pub gripper: Gripper,
    /// State indices `[start, end)` whose motion marks sub-goals (joints, or the arm pose).
    pub subgoal_joints: [usize; 2],
    /// The cameras the policy sees, in token order (empty: proprioception and language).
    #[serde(default)]
    pub cameras: Vec<CameraInput>,
}

impl Embodiment {
    /// reinbot's built-in simulator: state = tcp xyz, euler xyz, finger width, gantry joints
    /// x y z yaw, last gripper command (±1); action = Δx Δy Δz Δyaw, gripper (+1 open).
    pub fn reinbot_sim(cameras: &[&str]) -> Self {
        Self {
            state_dim: 12,
            action_dim: 5,
            state_arm: (0..6).collect(),
            gripper: Gripper {
                state: GripperChannel {
                    index: 11,
                    closed: -1.0,
                    open: 1.0,
                    kind: GripperKind::Binary,
                },
                action: GripperChannel {
                    index: 4,
                    closed: -1.0,
                    open: 1.0,
                    kind: GripperKind::Binary,
                },
            },
            subgoal_joints: [7, 11],
            cameras: cameras
                .iter()
                .map(|k| CameraInput {
                    key: (*k).into(),
                    fit: CameraFit::Crop,
                })
                .collect(),
        }
    }

    /// The state values the network's proprio token reads as numbers: the arm's, then a
    /// continuous gripper's (a binary one enters as open / closed only).
    pub fn state_inputs(&self) -> Vec<usize> {
        let mut v = self.state_arm.clone();
        let g = self.gripper.state;
        if g.kind == GripperKind::Continuous && !v.contains(&g.index) {
            v.push(g.index);
        }
        v
    }

    /// The action values the network regresses: all but a binary gripper's.
    pub fn action_outputs(&self) -> Vec<usize> {
        let g = self.gripper.action;
        (0..self.action_dim)
            .filter(|&i| g.kind == GripperKind::Continuous || i != g.index)
            .collect()
    }

    /// Every index within its row, the gripper's ends apart, the joints a range.
    pub fn validate(&self) -> Result<(), EmbodimentError> {
        if self.state_dim == 0 || self.action_dim == 0 {
            return Err(EmbodimentError::new(
                "state_dim",
                "state and action need at least one value each",
            ));
        }
        if let Some(i) = self.state_arm.iter().find(|&&i| i >= self.state_dim) {
            return Err(EmbodimentError::new(
                "state_arm",
                format!("index {i}, but the state has {} values", self.state_dim),
            ));
        }
        for (side, ch, dim) in [
            ("state", self.gripper.state, self.state_dim),
            ("action", self.gripper.action, self.action_dim),
        ] {
            if ch.index >= dim {
                return Err(EmbodimentError::new(
                    format!("gripper.{side}.index"),
                    format!("{} but the {side} has {dim} values", ch.index),
                ));
            }
            if !(ch.open - ch.closed).is_normal() {
                return Err(EmbodimentError::new(
                    format!("gripper.{side}.open"),
                    format!("open ({}) must differ from closed ({})", ch.open, ch.closed),
                ));
            }
        }
        if self.state_arm.contains(&self.gripper.state.index) {
            return Err(EmbodimentError::new(
                "state_arm",
                format!(
                    "contains the gripper's index {}; list the arm's values only",
                    self.gripper.state.index
                ),
            ));
        }
        let [a, b] = self.subgoal_joints;
        if a >= b || b > self.state_dim {
            return Err(EmbodimentError::new(
                "subgoal_joints",
                format!(
                    "[{a}, {b}] is not a range [start, end) within the state's {} values",
                    self.state_dim
                ),
            ));
        }
        Ok(())
    }

    pub fn from_toml_str(text: &str) -> Result<Self, String> {
        let e: Self = toml::from_str(text).map_err(|e| e.to_string())?;
        e.validate().map_err(|e| e.to_string())?;
        Ok(e)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("an embodiment serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metaworld() -> Embodiment {
        let mut e = Embodiment::reinbot_sim(&["observation.images.corner"]);
        e.state_dim = 39;
        e.action_dim = 4;
        e.state_arm = vec![0, 1, 2];
        e.gripper.state = GripperChannel {
            index: 3,
            closed: 0.0,
            open: 1.0,
            kind: GripperKind::Continuous,
        };
        e.gripper.action = GripperChannel {
            index: 3,
            closed: 1.0,
            open: -1.0,
            kind: GripperKind::Continuous,
        };
        e.subgoal_joints = [0, 3];
        e
    }

    #[test]
    fn a_reversed_gripper_reads_and_writes_its_own_sign() {
        let e = metaworld();
        assert!(e.gripper.action.is_open(-0.8));
        assert!(!e.gripper.action.is_open(0.9));
        assert_eq!(e.gripper.action.snap(3.0), 1.0);
        assert!(e.gripper.state.is_open(0.7));
        // A continuous gripper is regressed and read as a number; a binary one is not.
        assert_eq!(e.action_outputs(), vec![0, 1, 2, 3]);
        assert_eq!(e.state_inputs(), vec![0, 1, 2, 3]);
        let sim = Embodiment::reinbot_sim(&[]);
        assert_eq!(sim.action_outputs(), vec![0, 1, 2, 3]);
        assert_eq!(sim.state_inputs(), (0..6).collect::<Vec<_>>());
        assert_eq!(sim.gripper.action.snap(0.2), 1.0);
    }

    #[test]
    fn toml_round_trips_and_bad_fields_are_named() {
        let e = metaworld();
        assert_eq!(Embodiment::from_toml_str(&e.to_toml()).unwrap(), e);
        let mut bad = e.clone();
        bad.gripper.action.index = 4;
        assert_eq!(bad.validate().unwrap_err().field, "gripper.action.index");
        let mut bad = e.clone();
        bad.state_arm.push(3);
        assert_eq!(bad.validate().unwrap_err().field, "state_arm");
        let mut bad = e;
        bad.subgoal_joints = [3, 40];
        assert_eq!(bad.validate().unwrap_err().field, "subgoal_joints");
    }
}

//! Simulator configuration: a serde struct so it can live in a TOML file next to a dataset.

use reinbot_core::{SceneName, Suite};

use crate::layout::Layout;
use crate::layout::TableTexture;
use serde::{Deserialize, Serialize};

/// Everything that shapes how the simulator behaves. `SimConfig::default()` is the setting
/// datasets and evaluations use unless told otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Control steps per second (one action per control step).
    pub control_hz: f32,
    /// Physics sub-steps per control step.
    pub substeps: u32,
    /// Largest TCP translation per control step (m) for an action component of 1.
    pub max_pos_step: f32,
    /// Largest wrist-yaw change per control step (rad) for an action component of 1.
    pub max_yaw_step: f32,
    /// Finger travel per control step (m).
    pub finger_speed: f32,
    /// Static camera image size (width, height).
    pub static_camera: [u32; 2],
    /// Gripper camera image size (width, height).
    pub gripper_camera: [u32; 2],
    /// Steps each subtask gets in a chain evaluation (CALVIN: 360 at 30 Hz = 12 s).
    pub ep_len: u32,
    /// Which table layout (CALVIN's environments A–D).
    pub scene: SceneName,
    /// Look of the scene (out-of-distribution variations).
    pub variation: Variation,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            control_hz: 20.0,
            substeps: 4,
            max_pos_step: 0.015,
            max_yaw_step: 0.12,
            finger_speed: 0.02,
            static_camera: [96, 96],
            gripper_camera: [64, 64],
            ep_len: 240,
            scene: SceneName::A,
            variation: Variation::default(),
        }
    }
}

/// Scene variations for the out-of-distribution evaluation suites.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[derive(Default)]
pub struct Variation {
    /// Table colour, RGB in [0, 1], instead of the scene's own.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub table_color: Option<[f32; 3]>,
    /// Table texture instead of the scene's own.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub table_texture: Option<TableTexture>,
    /// Number of distractor objects placed on the table (0 = none).
    pub distractors: u32,
    /// Unseen block colours and shapes (cylinders instead of boxes).
    pub unseen_objects: bool,
}

impl Variation {
    /// The scene of an evaluation suite (`unseen_instructions` changes language, not the
    /// scene).
    pub fn for_suite(suite: Suite) -> Self {
        let base = Self::default();
        match suite {
            Suite::Standard | Suite::UnseenInstructions => base,
            Suite::Background => Self {
                table_color: Some([0.35, 0.45, 0.55]),
                table_texture: Some(TableTexture::Checker),
                ..base
            },
            Suite::Distractors => Self {
                distractors: 3,
                ..base
            },
            Suite::UnseenObjects => Self {
                unseen_objects: true,
                ..base
            },
        }
    }
}

impl SimConfig {
    /// Where the fixtures of the configured scene stand.
    pub fn layout(&self) -> &'static Layout {
        Layout::of(self.scene)
    }

    pub fn physics_dt(&self) -> f32 {
        1.0 / (self.control_hz * self.substeps as f32)
    }

    /// Checks the values a user can get wrong in a TOML file.
    pub fn validate(&self) -> Result<(), crate::SimError> {
        let bad = |field: &'static str, expected: &'static str| {
            Err(crate::SimError::Config { field, expected })
        };
        if !(self.control_hz.is_finite() && self.control_hz > 0.0) {
            return bad("control_hz", "a positive number");
        }
        if self.substeps == 0 || self.substeps > 64 {
            return bad("substeps", "an integer in 1..=64");
        }
        if !(self.max_pos_step > 0.0 && self.max_pos_step <= 0.1) {
            return bad("max_pos_step", "a number in (0, 0.1] metres");
        }
        if !(self.max_yaw_step > 0.0 && self.max_yaw_step <= 1.0) {
            return bad("max_yaw_step", "a number in (0, 1] radians");
        }
        if !(self.finger_speed > 0.0 && self.finger_speed <= 0.08) {
            return bad("finger_speed", "a number in (0, 0.08] metres");
        }
        for (field, size) in [
            ("static_camera", self.static_camera),
            ("gripper_camera", self.gripper_camera),
        ] {
            if size[0] < 8 || size[1] < 8 || size[0] > 1024 || size[1] > 1024 {
                return bad(field, "[width, height] with each side in 8..=1024");
            }
        }
        if self.ep_len == 0 {
            return bad("ep_len", "a positive number of steps");
        }
        if self.variation.distractors > 6 {
            return bad("variation.distractors", "an integer in 0..=6");
        }
        Ok(())
    }
}

//! Where everything on the table is. Metres; z up, table top at z = 0, the robot stands at
//! negative y looking towards +y, so "left" is -x and "right" is +x.
//!
//! ```text
//!  y ^   back
//!    |  [ cabinet + shelf (slider on its front) ]  [switch]  [ drawer housing ]
//!    |                                                        [ drawer pulls to -y ]
//!    |           blocks start in the middle
//!    |                                                              [button][LED]
//!    +----------------------------------------------------------------> x
//!                               robot
//! ```

/// Half extents of the table top.
pub const TABLE_HALF: [f32; 2] = [0.5, 0.35];
pub const TABLE_THICKNESS: f32 = 0.04;

/// Cabinet whose top is the "slider" shelf: x ∈ [-0.48, -0.03], y ∈ [0.21, 0.33], z ∈ [0, 0.12].
pub const CABINET_CENTER: [f32; 3] = [-0.255, 0.27, 0.06];
pub const CABINET_HALF: [f32; 3] = [0.225, 0.06, 0.06];
pub const SHELF_TOP: f32 = 0.12;

/// Sliding door on the cabinet's front; joint position 0 = far left, SLIDER_TRAVEL = far right.
pub const SLIDER_HALF: [f32; 3] = [0.105, 0.006, 0.045];
pub const SLIDER_ORIGIN: [f32; 3] = [-0.365, 0.202, 0.057];
pub const SLIDER_TRAVEL: f32 = 0.22;
/// Knob on the door front (door-local centre and half extents).
pub const SLIDER_KNOB_OFFSET: [f32; 3] = [0.0, -0.021, 0.0];
pub const SLIDER_KNOB_HALF: [f32; 3] = [0.015, 0.015, 0.015];

/// Drawer housing: x ∈ [0.17, 0.45], y ∈ [0.03, 0.33], z ∈ [0, 0.11], open towards -y.
pub const HOUSING_X: [f32; 2] = [0.17, 0.45];
pub const HOUSING_Y: [f32; 2] = [0.03, 0.33];
pub const HOUSING_TOP: [f32; 2] = [0.10, 0.11];
pub const WALL: f32 = 0.005;

/// Drawer body origin when closed; it slides along -y up to DRAWER_TRAVEL.
pub const DRAWER_ORIGIN: [f32; 3] = [0.31, 0.17, 0.0];
pub const DRAWER_TRAVEL: f32 = 0.18;
/// Drawer box in its own frame: x ∈ ±0.125, y ∈ [-0.145, 0.14], bottom z ∈ [0.004, 0.014],
/// walls up to z = 0.085.
pub const DRAWER_HALF_X: f32 = 0.125;
pub const DRAWER_Y: [f32; 2] = [-0.145, 0.14];
pub const DRAWER_BOTTOM: [f32; 2] = [0.004, 0.014];
pub const DRAWER_WALL_TOP: f32 = 0.085;
/// Handle bar (drawer frame): a bar in front of the front wall, with a 5 cm gap behind it for the fingers.
pub const HANDLE_BAR_CENTER: [f32; 3] = [0.0, -0.201, 0.05];
pub const HANDLE_BAR_HALF: [f32; 3] = [0.05, 0.006, 0.01];
pub const HANDLE_POST_X: f32 = 0.044;

/// Push button on a base at the front right; pressing it toggles the LED.
pub const BUTTON_BASE_CENTER: [f32; 3] = [0.38, -0.28, 0.01];
pub const BUTTON_BASE_HALF: [f32; 3] = [0.035, 0.035, 0.01];
pub const BUTTON_CAP_HALF: [f32; 3] = [0.022, 0.022, 0.01];
pub const BUTTON_CAP_REST_Z: f32 = 0.032;
pub const BUTTON_TRAVEL: f32 = 0.015;
/// Press depth at which the button triggers and the depth it must come back above.
pub const BUTTON_TRIGGER: f32 = 0.008;
pub const BUTTON_RELEASE: f32 = 0.004;
pub const LED_CENTER: [f32; 3] = [0.44, -0.28, 0.012];
pub const LED_HALF: [f32; 3] = [0.012, 0.012, 0.012];

/// Switch: a knob that slides along x on a track; right half turns the light bulb on.
pub const SWITCH_BASE_CENTER: [f32; 3] = [0.08, 0.27, 0.008];
pub const SWITCH_BASE_HALF: [f32; 3] = [0.055, 0.03, 0.008];
pub const SWITCH_KNOB_HALF: [f32; 3] = [0.012, 0.015, 0.02];
pub const SWITCH_ORIGIN: [f32; 3] = [0.045, 0.27, 0.038];
pub const SWITCH_TRAVEL: f32 = 0.07;
pub const SWITCH_ON_ABOVE: f32 = 0.035;
pub const BULB_CENTER: [f32; 3] = [0.08, 0.31, 0.06];
pub const BULB_RADIUS: f32 = 0.018;

/// Where blocks start and where freed blocks are put down (x range, y range).
pub const BLOCK_REGION_X: [f32; 2] = [-0.25, 0.0];
pub const BLOCK_REGION_Y: [f32; 2] = [-0.22, 0.08];
pub const BLOCK_MIN_SPACING: f32 = 0.1;

/// The shelf area on top of the cabinet where "place in slider" puts a block.
pub const SHELF_PLACE_X: [f32; 2] = [-0.42, -0.1];
pub const SHELF_PLACE_Y: [f32; 2] = [0.245, 0.295];

/// Gripper geometry: fingertips are the tool centre point (TCP); fingers reach up FINGER_LEN.
pub const FINGER_HALF: [f32; 3] = [0.006, 0.014, 0.025];
pub const FINGER_LEN: f32 = 0.05;
pub const PALM_HALF: [f32; 3] = [0.05, 0.012, 0.006];
pub const GRIPPER_MAX_WIDTH: f32 = 0.08;

/// Reachable TCP box (x, y, z) and wrist yaw range.
pub const WORKSPACE_MIN: [f32; 3] = [-0.48, -0.34, 0.003];
pub const WORKSPACE_MAX: [f32; 3] = [0.48, 0.34, 0.40];
pub const YAW_LIMIT: f32 = 2.6;
/// Where the robot starts each episode (TCP, yaw).
pub const HOME_TCP: [f32; 3] = [0.0, -0.12, 0.22];

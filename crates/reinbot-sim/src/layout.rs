//! Where everything on the table is. Metres; z up, table top at z = 0, the robot stands at
//! negative y looking towards +y, so "left" is -x and "right" is +x.
//!
//! Sizes, travels and the robot's reach are constants; where the fixtures stand is a
//! [`Layout`], one per scene ([`SceneName`], CALVIN's environments A–D). Scene A:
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

pub use reinbot_core::SceneName;

use serde::{Deserialize, Serialize};

/// The pattern on the table top: a scene's own, or a variation's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TableTexture {
    Plain,
    Checker,
    Stripes,
}

/// Half extents of the table top.
pub const TABLE_HALF: [f32; 2] = [0.5, 0.35];
pub const TABLE_THICKNESS: f32 = 0.04;

/// Cabinet whose top is the "slider" shelf: 0.45 × 0.12 m, z ∈ [0, 0.12].
pub const CABINET_HALF: [f32; 3] = [0.225, 0.06, 0.06];
pub const SHELF_TOP: f32 = 0.12;

/// Sliding door on the cabinet's front; joint position 0 = far left, SLIDER_TRAVEL = far right.
pub const SLIDER_HALF: [f32; 3] = [0.105, 0.006, 0.045];
pub const SLIDER_TRAVEL: f32 = 0.22;
/// Knob on the door front (door-local centre and half extents).
pub const SLIDER_KNOB_OFFSET: [f32; 3] = [0.0, -0.021, 0.0];
pub const SLIDER_KNOB_HALF: [f32; 3] = [0.015, 0.015, 0.015];

/// Drawer housing: 0.28 × 0.30 m around the closed drawer, z ∈ [0, 0.11], open towards -y.
pub const HOUSING_TOP: [f32; 2] = [0.10, 0.11];
pub const WALL: f32 = 0.005;

/// The drawer slides along -y from its closed origin up to DRAWER_TRAVEL.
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

/// Push button on a base; pressing it toggles the LED beside it.
pub const BUTTON_BASE_HALF: [f32; 3] = [0.035, 0.035, 0.01];
pub const BUTTON_CAP_HALF: [f32; 3] = [0.022, 0.022, 0.01];
pub const BUTTON_CAP_REST_Z: f32 = 0.032;
pub const BUTTON_TRAVEL: f32 = 0.015;
/// Press depth at which the button triggers and the depth it must come back above.
pub const BUTTON_TRIGGER: f32 = 0.008;
pub const BUTTON_RELEASE: f32 = 0.004;
pub const LED_HALF: [f32; 3] = [0.012, 0.012, 0.012];

/// Switch: a knob that slides along x on a track; right half turns the light bulb on.
pub const SWITCH_BASE_HALF: [f32; 3] = [0.055, 0.03, 0.008];
pub const SWITCH_KNOB_HALF: [f32; 3] = [0.012, 0.015, 0.02];
pub const SWITCH_TRAVEL: f32 = 0.07;
pub const SWITCH_ON_ABOVE: f32 = 0.035;
pub const BULB_RADIUS: f32 = 0.018;

/// Least distance between block start positions.
pub const BLOCK_MIN_SPACING: f32 = 0.1;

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

/// Where one scene's fixtures stand, and how its table looks. Scene A's numbers in comments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub name: SceneName,
    /// Cabinet centre (A: x ∈ [-0.48, -0.03], y ∈ [0.21, 0.33]).
    pub cabinet_center: [f32; 3],
    /// Sliding door on the cabinet's front; joint position 0 = far left, SLIDER_TRAVEL = far right.
    pub slider_origin: [f32; 3],
    /// The shelf area on top of the cabinet where "place in slider" puts a block (x, y ranges).
    pub shelf_place_x: [f32; 2],
    pub shelf_place_y: [f32; 2],
    /// Drawer housing (A: x ∈ [0.17, 0.45], y ∈ [0.03, 0.33]).
    pub housing_x: [f32; 2],
    pub housing_y: [f32; 2],
    /// Drawer body origin when closed.
    pub drawer_origin: [f32; 3],
    pub button_base_center: [f32; 3],
    pub led_center: [f32; 3],
    pub switch_base_center: [f32; 3],
    /// Switch knob origin: 0 = off; it slides along +x.
    pub switch_origin: [f32; 3],
    pub bulb_center: [f32; 3],
    /// Where blocks start and where freed blocks are put down (x range, y range).
    pub block_region_x: [f32; 2],
    pub block_region_y: [f32; 2],
    pub table_color: [f32; 3],
    pub table_texture: TableTexture,
}

impl Layout {
    /// The layout of a scene.
    pub const fn of(scene: SceneName) -> &'static Layout {
        match scene {
            SceneName::A => &SCENE_A,
            SceneName::B => &SCENE_B,
            SceneName::C => &SCENE_C,
            SceneName::D => &SCENE_D,
        }
    }
}

/// How far each group of fixtures stands from its place in scene A (x, y), and the table.
struct Placement {
    name: SceneName,
    /// Cabinet with its door and shelf.
    cabinet: [f32; 2],
    /// Switch with its bulb.
    switch: [f32; 2],
    /// Drawer with its housing.
    drawer: [f32; 2],
    /// Button with its LED.
    button: [f32; 2],
    /// The LED stands on the button's right (or left).
    led_on_the_right: bool,
    blocks: [f32; 2],
    table_color: [f32; 3],
    table_texture: TableTexture,
}

const fn at(p: [f32; 3], d: [f32; 2]) -> [f32; 3] {
    [p[0] + d[0], p[1] + d[1], p[2]]
}
const fn span(r: [f32; 2], d: f32) -> [f32; 2] {
    [r[0] + d, r[1] + d]
}

impl Placement {
    const fn layout(self) -> Layout {
        let Placement {
            cabinet,
            switch,
            drawer,
            button,
            blocks,
            ..
        } = self;
        Layout {
            name: self.name,
            cabinet_center: at([-0.255, 0.27, 0.06], cabinet),
            slider_origin: at([-0.365, 0.202, 0.057], cabinet),
            shelf_place_x: span([-0.42, -0.1], cabinet[0]),
            shelf_place_y: span([0.245, 0.295], cabinet[1]),
            housing_x: span([0.17, 0.45], drawer[0]),
            housing_y: span([0.03, 0.33], drawer[1]),
            drawer_origin: at([0.31, 0.17, 0.0], drawer),
            button_base_center: at([0.38, -0.28, 0.01], button),
            led_center: at(
                [
                    if self.led_on_the_right { 0.44 } else { 0.32 },
                    -0.28,
                    0.012,
                ],
                button,
            ),
            switch_base_center: at([0.08, 0.27, 0.008], switch),
            switch_origin: at([0.045, 0.27, 0.038], switch),
            bulb_center: at([0.08, 0.31, 0.06], switch),
            block_region_x: span([-0.25, 0.0], blocks[0]),
            block_region_y: span([-0.22, 0.08], blocks[1]),
            table_color: self.table_color,
            table_texture: self.table_texture,
        }
    }
}

const SCENE_A: Layout = Placement {
    name: SceneName::A,
    cabinet: [0.0, 0.0],
    switch: [0.0, 0.0],
    drawer: [0.0, 0.0],
    button: [0.0, 0.0],
    led_on_the_right: true,
    blocks: [0.0, 0.0],
    table_color: [0.72, 0.58, 0.42],
    table_texture: TableTexture::Plain,
}
.layout();

/// A mirrored left to right (the joints still open the same way).
const SCENE_B: Layout = Placement {
    name: SceneName::B,
    cabinet: [0.51, 0.0],
    switch: [-0.16, 0.0],
    drawer: [-0.62, 0.0],
    button: [-0.76, 0.0],
    led_on_the_right: false,
    blocks: [0.25, 0.0],
    table_color: [0.62, 0.62, 0.6],
    table_texture: TableTexture::Stripes,
}
.layout();

const SCENE_C: Layout = Placement {
    name: SceneName::C,
    cabinet: [0.0, 0.0],
    switch: [0.0, 0.0],
    drawer: [0.0, -0.05],
    button: [-0.76, 0.0],
    led_on_the_right: false,
    blocks: [0.05, 0.0],
    table_color: [0.55, 0.62, 0.7],
    table_texture: TableTexture::Plain,
}
.layout();

const SCENE_D: Layout = Placement {
    name: SceneName::D,
    cabinet: [0.51, 0.0],
    switch: [-0.16, 0.0],
    drawer: [-0.62, -0.05],
    button: [0.0, 0.0],
    led_on_the_right: true,
    blocks: [0.2, 0.02],
    table_color: [0.36, 0.33, 0.31],
    table_texture: TableTexture::Checker,
}
.layout();

#[cfg(test)]
mod tests {
    use super::*;

    /// An axis-aligned footprint on the table: x range, y range.
    type Rect = ([f32; 2], [f32; 2]);

    fn around(center: [f32; 3], half: [f32; 3]) -> Rect {
        (
            [center[0] - half[0], center[0] + half[0]],
            [center[1] - half[1], center[1] + half[1]],
        )
    }

    fn apart(a: &Rect, b: &Rect, margin: f32) -> bool {
        a.0[1] + margin <= b.0[0]
            || b.0[1] + margin <= a.0[0]
            || a.1[1] + margin <= b.1[0]
            || b.1[1] + margin <= a.1[0]
    }

    /// Every fixture's footprint, the open drawer's sweep and the block region grown by a
    /// block's half size.
    fn footprints(l: &Layout) -> Vec<(&'static str, Rect)> {
        let open_front =
            l.drawer_origin[1] - DRAWER_TRAVEL + HANDLE_BAR_CENTER[1] - HANDLE_BAR_HALF[1];
        let x = l.drawer_origin[0];
        vec![
            ("cabinet", around(l.cabinet_center, CABINET_HALF)),
            ("switch", around(l.switch_base_center, SWITCH_BASE_HALF)),
            ("housing", (l.housing_x, l.housing_y)),
            (
                "open drawer",
                (
                    [x - DRAWER_HALF_X, x + DRAWER_HALF_X],
                    [open_front, l.housing_y[0]],
                ),
            ),
            ("button", around(l.button_base_center, BUTTON_BASE_HALF)),
            ("led", around(l.led_center, LED_HALF)),
            (
                "blocks",
                (
                    [l.block_region_x[0] - 0.03, l.block_region_x[1] + 0.03],
                    [l.block_region_y[0] - 0.03, l.block_region_y[1] + 0.03],
                ),
            ),
        ]
    }

    #[test]
    fn in_every_scene_the_fixtures_stand_apart_on_the_table_and_in_reach() {
        for &scene in SceneName::ALL {
            let l = Layout::of(scene);
            assert_eq!(l.name, scene);
            let parts = footprints(l);
            for (i, (name, r)) in parts.iter().enumerate() {
                let on_table = r.0[0] >= -TABLE_HALF[0]
                    && r.0[1] <= TABLE_HALF[0]
                    && r.1[0] >= -TABLE_HALF[1]
                    && r.1[1] <= TABLE_HALF[1];
                assert!(on_table, "scene {scene}: {name} {r:?} leaves the table");
                for (other, q) in &parts[i + 1..] {
                    let touching = (*name, *other) == ("housing", "open drawer");
                    assert!(
                        touching || apart(r, q, 0.01),
                        "scene {scene}: {name} {r:?} and {other} {q:?} overlap"
                    );
                }
            }
            let reach = |p: [f32; 3]| {
                (0..2).all(|k| p[k] > WORKSPACE_MIN[k] + 0.03 && p[k] < WORKSPACE_MAX[k] - 0.03)
            };
            for (name, p) in [
                ("slider", l.slider_origin),
                ("drawer", l.drawer_origin),
                ("button", l.button_base_center),
                ("switch", l.switch_origin),
            ] {
                assert!(
                    reach(p),
                    "scene {scene}: the {name} at {p:?} is out of reach"
                );
            }
        }
    }

    #[test]
    fn the_scenes_differ_from_one_another() {
        for (i, a) in SceneName::ALL.iter().enumerate() {
            for b in &SceneName::ALL[i + 1..] {
                let (la, lb) = (Layout::of(*a), Layout::of(*b));
                assert_ne!(
                    (la.drawer_origin, la.button_base_center, la.table_color),
                    (lb.drawer_origin, lb.button_base_center, lb.table_color),
                    "scenes {a} and {b}"
                );
            }
        }
    }
}

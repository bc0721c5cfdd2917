//! The task set: CALVIN's task types that this scene supports, with their oracles,
//! preconditions, effects and instructions.

use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::layout::*;
use crate::scene::BlockId;
use crate::state::{Place, SceneState, Symbolic};

/// A task type. Names follow CALVIN's (`open_drawer`, `lift_red_block_table`, ...); configs and
/// flags spell a task by that name (`FromStr`, serde), and an unknown name is an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Task {
    OpenDrawer,
    CloseDrawer,
    MoveSliderLeft,
    MoveSliderRight,
    TurnOnLed,
    TurnOffLed,
    TurnOnLightbulb,
    TurnOffLightbulb,
    LiftBlockTable(BlockId),
    /// Lift a block from the cabinet top, where `PlaceInSlider` puts it (CALVIN's
    /// `lift_*_block_slider`).
    LiftBlockSlider(BlockId),
    /// Lift a block out of the open drawer (CALVIN's `lift_*_block_drawer`).
    LiftBlockDrawer(BlockId),
    PlaceInDrawer,
    PlaceInSlider,
    PushBlockLeft(BlockId),
    PushBlockRight(BlockId),
    RotateBlockLeft(BlockId),
    RotateBlockRight(BlockId),
    StackBlock,
    UnstackBlock,
}

/// Oracle thresholds, in the spirit of CALVIN's.
pub const DRAWER_DELTA: f32 = 0.12;
pub const SLIDER_DELTA: f32 = 0.12;
pub const PUSH_DELTA: f32 = 0.1;
pub const ROTATE_DELTA: f32 = 60.0 * std::f32::consts::PI / 180.0;
pub const LIFT_DELTA: f32 = 0.05;

/// The eight tasks on articulated objects (drawer, sliding door, LED, light bulb): eight task
/// categories, so CALVIN chains of five can be drawn from them alone.
pub const ARTICULATED: [Task; 8] = [
    Task::OpenDrawer,
    Task::CloseDrawer,
    Task::MoveSliderLeft,
    Task::MoveSliderRight,
    Task::TurnOnLed,
    Task::TurnOffLed,
    Task::TurnOnLightbulb,
    Task::TurnOffLightbulb,
];

impl Task {
    /// Every task, in a fixed order.
    pub fn all() -> Vec<Task> {
        use Task::*;
        let mut v = vec![
            OpenDrawer,
            CloseDrawer,
            MoveSliderLeft,
            MoveSliderRight,
            TurnOnLed,
            TurnOffLed,
            TurnOnLightbulb,
            TurnOffLightbulb,
        ];
        v.extend(BlockId::ALL.map(LiftBlockTable));
        v.extend([PlaceInDrawer, PlaceInSlider]);
        for b in BlockId::ALL {
            v.extend([PushBlockLeft(b), PushBlockRight(b)]);
        }
        for b in BlockId::ALL {
            v.extend([RotateBlockLeft(b), RotateBlockRight(b)]);
        }
        v.extend([StackBlock, UnstackBlock]);
        // Added after the others, so that the earlier tasks keep their index (and with it
        // their seeds in `report::expert_rates`).
        v.extend(BlockId::ALL.map(LiftBlockSlider));
        v.extend(BlockId::ALL.map(LiftBlockDrawer));
        v
    }

    pub fn name(&self) -> String {
        use Task::*;
        match self {
            OpenDrawer => "open_drawer".into(),
            CloseDrawer => "close_drawer".into(),
            MoveSliderLeft => "move_slider_left".into(),
            MoveSliderRight => "move_slider_right".into(),
            TurnOnLed => "turn_on_led".into(),
            TurnOffLed => "turn_off_led".into(),
            TurnOnLightbulb => "turn_on_lightbulb".into(),
            TurnOffLightbulb => "turn_off_lightbulb".into(),
            LiftBlockTable(b) => format!("lift_{}_block_table", b.name()),
            LiftBlockSlider(b) => format!("lift_{}_block_slider", b.name()),
            LiftBlockDrawer(b) => format!("lift_{}_block_drawer", b.name()),
            PlaceInDrawer => "place_in_drawer".into(),
            PlaceInSlider => "place_in_slider".into(),
            PushBlockLeft(b) => format!("push_{}_block_left", b.name()),
            PushBlockRight(b) => format!("push_{}_block_right", b.name()),
            RotateBlockLeft(b) => format!("rotate_{}_block_left", b.name()),
            RotateBlockRight(b) => format!("rotate_{}_block_right", b.name()),
            StackBlock => "stack_block".into(),
            UnstackBlock => "unstack_block".into(),
        }
    }

    pub fn from_name(name: &str) -> Option<Task> {
        Task::all().into_iter().find(|t| t.name() == name)
    }

    /// Every task's name, comma-separated, for error messages.
    pub fn names() -> String {
        let names: Vec<String> = Task::all().iter().map(Task::name).collect();
        names.join(", ")
    }

    /// Tasks that differ only in the block's colour share a category; a chain never repeats
    /// a category.
    pub fn category(&self) -> String {
        self.name()
            .replace("_red", "")
            .replace("_blue", "")
            .replace("_pink", "")
    }

    /// The block the task acts on, when it names one.
    pub fn block(&self) -> Option<BlockId> {
        use Task::*;
        match *self {
            LiftBlockTable(b) | LiftBlockSlider(b) | LiftBlockDrawer(b) | PushBlockLeft(b)
            | PushBlockRight(b) | RotateBlockLeft(b) | RotateBlockRight(b) => Some(b),
            _ => None,
        }
    }

    /// The task whose motion goes the other way from the same start (open ↔ close, left ↔
    /// right, on ↔ off by the switch). The LED's button toggles either way and the pick-and-place
    /// tasks have no opposite, so they have none.
    pub fn sibling(&self) -> Option<Task> {
        use Task::*;
        Some(match *self {
            OpenDrawer => CloseDrawer,
            CloseDrawer => OpenDrawer,
            MoveSliderLeft => MoveSliderRight,
            MoveSliderRight => MoveSliderLeft,
            TurnOnLightbulb => TurnOffLightbulb,
            TurnOffLightbulb => TurnOnLightbulb,
            PushBlockLeft(b) => PushBlockRight(b),
            PushBlockRight(b) => PushBlockLeft(b),
            RotateBlockLeft(b) => RotateBlockRight(b),
            RotateBlockRight(b) => RotateBlockLeft(b),
            _ => return None,
        })
    }

    /// Four training instructions followed by two held out for the unseen-instruction suite.
    pub fn instructions(&self) -> [String; 6] {
        use Task::*;
        let s = |a: [&str; 6]| a.map(String::from);
        match *self {
            OpenDrawer => s([
                "open the drawer",
                "pull the handle to open the drawer",
                "grasp the drawer handle and open it",
                "pull the drawer out",
                "slide the drawer open",
                "draw the drawer out towards you",
            ]),
            CloseDrawer => s([
                "close the drawer",
                "push the drawer shut",
                "push the handle to close the drawer",
                "slide the drawer closed",
                "shut the drawer",
                "push the drawer back in",
            ]),
            MoveSliderLeft => s([
                "move the sliding door to the left",
                "slide the door to the left",
                "push the sliding door left",
                "move the slider to the left side",
                "shift the sliding panel leftwards",
                "nudge the door over to the left",
            ]),
            MoveSliderRight => s([
                "move the sliding door to the right",
                "slide the door to the right",
                "push the sliding door right",
                "move the slider to the right side",
                "shift the sliding panel rightwards",
                "nudge the door over to the right",
            ]),
            TurnOnLed => s([
                "turn on the led",
                "press the button to turn on the led",
                "switch on the green light",
                "push the button so the led lights up",
                "make the led glow",
                "activate the little green lamp",
            ]),
            TurnOffLed => s([
                "turn off the led",
                "press the button to turn off the led",
                "switch off the green light",
                "push the button so the led goes dark",
                "make the led stop glowing",
                "deactivate the little green lamp",
            ]),
            TurnOnLightbulb => s([
                "turn on the light bulb",
                "move the switch to turn on the light bulb",
                "slide the switch right to turn the lamp on",
                "switch on the yellow light",
                "light up the bulb",
                "flip the switch so the bulb shines",
            ]),
            TurnOffLightbulb => s([
                "turn off the light bulb",
                "move the switch to turn off the light bulb",
                "slide the switch left to turn the lamp off",
                "switch off the yellow light",
                "make the bulb go dark",
                "flip the switch so the bulb stops shining",
            ]),
            LiftBlockTable(b) => {
                let c = b.name();
                [
                    format!("lift the {c} block from the table"),
                    format!("pick up the {c} block"),
                    format!("grasp the {c} block and lift it"),
                    format!("take the {c} block off the table"),
                    format!("raise the {c} block up"),
                    format!("get hold of the {c} block and hold it up"),
                ]
            }
            LiftBlockSlider(b) => {
                let c = b.name();
                [
                    format!("lift the {c} block from the sliding cabinet"),
                    format!("pick up the {c} block from the shelf"),
                    format!("take the {c} block off the cabinet"),
                    format!("grasp the {c} block on the shelf and lift it"),
                    format!("raise the {c} block up from the cupboard top"),
                    format!("get hold of the {c} block on the cabinet and hold it up"),
                ]
            }
            LiftBlockDrawer(b) => {
                let c = b.name();
                [
                    format!("lift the {c} block from the drawer"),
                    format!("pick up the {c} block in the drawer"),
                    format!("take the {c} block out of the drawer"),
                    format!("grasp the {c} block in the drawer and lift it"),
                    format!("raise the {c} block up out of the drawer"),
                    format!("get hold of the {c} block inside the drawer and hold it up"),
                ]
            }
            PlaceInDrawer => s([
                "place the block in the drawer",
                "put the grasped block into the drawer",
                "drop the block inside the drawer",
                "store the block in the drawer",
                "set the object down in the open drawer",
                "leave what you hold in the drawer",
            ]),
            PlaceInSlider => s([
                "place the block on the shelf",
                "put the grasped block on top of the cabinet",
                "set the block down on the slider shelf",
                "store the block on the cabinet",
                "leave the object up on the cupboard",
                "rest what you hold on the shelf",
            ]),
            PushBlockLeft(b) => {
                let c = b.name();
                [
                    format!("push the {c} block to the left"),
                    format!("slide the {c} block left"),
                    format!("push the {c} block towards the left"),
                    format!("move the {c} block to the left by pushing it"),
                    format!("shove the {c} block leftwards"),
                    format!("nudge the {c} block over to the left"),
                ]
            }
            PushBlockRight(b) => {
                let c = b.name();
                [
                    format!("push the {c} block to the right"),
                    format!("slide the {c} block right"),
                    format!("push the {c} block towards the right"),
                    format!("move the {c} block to the right by pushing it"),
                    format!("shove the {c} block rightwards"),
                    format!("nudge the {c} block over to the right"),
                ]
            }
            RotateBlockLeft(b) => {
                let c = b.name();
                [
                    format!("rotate the {c} block to the left"),
                    format!("turn the {c} block left"),
                    format!("grasp the {c} block and rotate it left"),
                    format!("rotate the {c} block counterclockwise"),
                    format!("twist the {c} block anticlockwise"),
                    format!("give the {c} block a quarter turn to the left"),
                ]
            }
            RotateBlockRight(b) => {
                let c = b.name();
                [
                    format!("rotate the {c} block to the right"),
                    format!("turn the {c} block right"),
                    format!("grasp the {c} block and rotate it right"),
                    format!("rotate the {c} block clockwise"),
                    format!("twist the {c} block clockwise"),
                    format!("give the {c} block a quarter turn to the right"),
                ]
            }
            StackBlock => s([
                "stack the blocks",
                "put the grasped block on top of another block",
                "place the block on the other block",
                "stack the block on top",
                "build a small tower with the block",
                "set the held block onto another one",
            ]),
            UnstackBlock => s([
                "unstack the blocks",
                "take the top block off the stack",
                "remove the block from the stack",
                "take off the stacked block",
                "break up the tower of blocks",
                "lift the upper block off and put it on the table",
            ]),
        }
    }

    pub fn training_instructions(&self) -> Vec<String> {
        self.instructions()[..4].to_vec()
    }
    pub fn heldout_instructions(&self) -> Vec<String> {
        self.instructions()[4..].to_vec()
    }

    /// Why the task cannot start in `s`, or `None` when it can (CALVIN's conditions).
    pub fn precondition_failure(&self, s: &Symbolic) -> Option<&'static str> {
        use Task::*;
        let hand_free = s.grasped().is_none();
        let check = |ok: bool, why: &'static str| if ok { None } else { Some(why) };
        match *self {
            OpenDrawer => check(
                hand_free && !s.drawer_open,
                "needs a closed drawer and an empty hand",
            ),
            CloseDrawer => check(
                hand_free && s.drawer_open,
                "needs an open drawer and an empty hand",
            ),
            MoveSliderLeft => check(
                hand_free && s.slider_right,
                "needs the slider on the right and an empty hand",
            ),
            MoveSliderRight => check(
                hand_free && !s.slider_right,
                "needs the slider on the left and an empty hand",
            ),
            TurnOnLed => check(hand_free && !s.led, "needs the LED off and an empty hand"),
            TurnOffLed => check(hand_free && s.led, "needs the LED on and an empty hand"),
            TurnOnLightbulb => check(hand_free && !s.bulb, "needs the bulb off and an empty hand"),
            TurnOffLightbulb => check(hand_free && s.bulb, "needs the bulb on and an empty hand"),
            LiftBlockTable(b) | PushBlockLeft(b) | PushBlockRight(b) | RotateBlockLeft(b)
            | RotateBlockRight(b) => check(
                hand_free && s.blocks[b.index()] == Place::Table && s.is_clear(b),
                "needs the block on the table with nothing on it and an empty hand",
            ),
            LiftBlockSlider(b) => check(
                hand_free && s.blocks[b.index()] == Place::Shelf && s.is_clear(b),
                "needs the block on the cabinet with nothing on it and an empty hand",
            ),
            LiftBlockDrawer(b) => check(
                hand_free && s.blocks[b.index()] == Place::Drawer && s.drawer_open,
                "needs the block in an open drawer and an empty hand",
            ),
            PlaceInDrawer => check(
                s.grasped().is_some() && s.drawer_open,
                "needs a held block and an open drawer",
            ),
            PlaceInSlider => check(s.grasped().is_some(), "needs a held block"),
            StackBlock => check(
                s.grasped().is_some() && s.free_on_table().next().is_some(),
                "needs a held block and another block free on the table",
            ),
            UnstackBlock => check(
                hand_free && s.blocks.iter().any(|p| matches!(p, Place::On(_))),
                "needs two stacked blocks and an empty hand",
            ),
        }
    }

    /// The symbolic state after the task succeeds in `s` (assumes the precondition holds).
    pub fn effect(&self, s: &Symbolic) -> Symbolic {
        use Task::*;
        let mut n = *s;
        match *self {
            OpenDrawer => n.drawer_open = true,
            CloseDrawer => n.drawer_open = false,
            MoveSliderLeft => n.slider_right = false,
            MoveSliderRight => n.slider_right = true,
            TurnOnLed => n.led = true,
            TurnOffLed => n.led = false,
            TurnOnLightbulb => n.bulb = true,
            TurnOffLightbulb => n.bulb = false,
            LiftBlockTable(b) | LiftBlockSlider(b) | LiftBlockDrawer(b) => {
                n.blocks[b.index()] = Place::Grasped
            }
            PlaceInDrawer | PlaceInSlider | StackBlock => {
                if let Some(held) = s.grasped() {
                    n.blocks[held.index()] = match *self {
                        PlaceInDrawer => Place::Drawer,
                        PlaceInSlider => Place::Shelf,
                        _ => stack_target(s).map_or(Place::Elsewhere, Place::On),
                    };
                }
            }
            PushBlockLeft(_) | PushBlockRight(_) | RotateBlockLeft(_) | RotateBlockRight(_) => {}
            UnstackBlock => {
                if let Some(top) = unstack_top(s) {
                    n.blocks[top.index()] = Place::Table;
                }
            }
        }
        n
    }

    /// The oracle: has the task been done between `start` and `now`?
    pub fn success(&self, start: &SceneState, now: &SceneState) -> bool {
        use Task::*;
        match *self {
            OpenDrawer => now.drawer - start.drawer >= DRAWER_DELTA,
            CloseDrawer => start.drawer - now.drawer >= DRAWER_DELTA,
            MoveSliderLeft => start.slider - now.slider >= SLIDER_DELTA,
            MoveSliderRight => now.slider - start.slider >= SLIDER_DELTA,
            TurnOnLed => !start.led && now.led,
            TurnOffLed => start.led && !now.led,
            TurnOnLightbulb => !start.bulb && now.bulb,
            TurnOffLightbulb => start.bulb && !now.bulb,
            LiftBlockTable(b) => lifted_from(start, now, b, SceneState::on_table),
            LiftBlockSlider(b) => lifted_from(start, now, b, SceneState::on_shelf),
            LiftBlockDrawer(b) => lifted_from(start, now, b, SceneState::in_drawer),
            PlaceInDrawer => released_where(start, now, |s, b| s.in_drawer(b)),
            PlaceInSlider => released_where(start, now, |s, b| s.on_shelf(b)),
            PushBlockLeft(b) | PushBlockRight(b) => {
                let dx = now.block(b).pos.x - start.block(b).pos.x;
                let dir = if matches!(self, PushBlockLeft(_)) {
                    -1.0
                } else {
                    1.0
                };
                now.grasped != Some(b) && now.on_table(b) && dir * dx >= PUSH_DELTA
            }
            RotateBlockLeft(b) | RotateBlockRight(b) => {
                let d = wrap_angle(now.block(b).yaw() - start.block(b).yaw());
                let dir = if matches!(self, RotateBlockLeft(_)) {
                    1.0
                } else {
                    -1.0
                };
                let near_table = (now.block(b).pos.z - start.block(b).pos.z).abs() < 0.02;
                now.grasped != Some(b)
                    && near_table
                    && now.block(b).uprightness() > 0.9
                    && dir * d >= ROTATE_DELTA
            }
            StackBlock => match start.grasped {
                Some(held) => {
                    now.grasped.is_none()
                        && BlockId::ALL.into_iter().any(|u| now.stacked_on(held, u))
                }
                None => false,
            },
            UnstackBlock => BlockId::ALL.into_iter().any(|top| {
                BlockId::ALL
                    .into_iter()
                    .any(|bottom| start.stacked_on(top, bottom))
                    && !BlockId::ALL
                        .into_iter()
                        .any(|bottom| now.stacked_on(top, bottom))
                    && now.on_table(top)
                    && now.grasped != Some(top)
            }),
        }
    }
}

/// `b` started at the place `was_at` tests and is now held at least `LIFT_DELTA` higher.
fn lifted_from(
    start: &SceneState,
    now: &SceneState,
    b: BlockId,
    was_at: impl Fn(&SceneState, BlockId) -> bool,
) -> bool {
    was_at(start, b)
        && now.grasped == Some(b)
        && now.block(b).pos.z - start.block(b).pos.z >= LIFT_DELTA
}

fn released_where(
    start: &SceneState,
    now: &SceneState,
    inside: impl Fn(&SceneState, BlockId) -> bool,
) -> bool {
    match start.grasped {
        Some(b) => now.grasped.is_none() && inside(now, b),
        None => false,
    }
}

/// The block a held block is stacked onto: the first free one on the table, in `BlockId`
/// order (the expert and the chain sampler agree on it).
pub fn stack_target(s: &Symbolic) -> Option<BlockId> {
    s.free_on_table().next()
}

/// The top block of the (first) stack.
pub fn unstack_top(s: &Symbolic) -> Option<BlockId> {
    BlockId::ALL
        .into_iter()
        .find(|b| matches!(s.blocks[b.index()], Place::On(_)))
}

pub fn wrap_angle(a: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    let mut a = a % tau;
    if a > std::f32::consts::PI {
        a -= tau;
    } else if a < -std::f32::consts::PI {
        a += tau;
    }
    a
}

/// A point in the scene a task's expert works at; also used to keep layouts sane in tests.
pub fn drawer_place_point(layout: &Layout, drawer: f32) -> [f32; 2] {
    let origin = layout.drawer_origin;
    let front_inner = origin[1] - drawer + DRAWER_Y[0] + 2.0 * WALL;
    [origin[0], (front_inner + layout.housing_y[0]) / 2.0]
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(&self.name())
    }
}

impl std::str::FromStr for Task {
    type Err = SimError;

    fn from_str(name: &str) -> Result<Task, SimError> {
        Task::from_name(name).ok_or_else(|| SimError::UnknownTask(name.to_string()))
    }
}

impl TryFrom<String> for Task {
    type Error = SimError;

    fn try_from(name: String) -> Result<Task, SimError> {
        name.parse()
    }
}

impl From<Task> for String {
    fn from(task: Task) -> String {
        task.name()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_task_reads_from_its_name_and_an_unknown_name_lists_the_known_ones() {
        #[derive(Deserialize)]
        struct Tasks {
            tasks: Vec<Task>,
        }
        let ok: Tasks =
            toml::from_str(r#"tasks = ["open_drawer", "lift_red_block_table"]"#).unwrap();
        assert_eq!(
            ok.tasks,
            [Task::OpenDrawer, Task::LiftBlockTable(BlockId::Red)]
        );
        let err = toml::from_str::<Tasks>(r#"tasks = ["open_fridge"]"#)
            .err()
            .unwrap()
            .to_string();
        assert!(
            err.contains("open_fridge") && err.contains("close_drawer"),
            "{err}"
        );
        assert_eq!(format!("{:>13}", Task::TurnOnLed), "  turn_on_led");
    }

    #[test]
    fn names_round_trip_and_are_unique() {
        let all = Task::all();
        assert!(all.len() >= 16);
        let mut names: Vec<String> = all.iter().map(|t| t.name()).collect();
        for t in &all {
            assert_eq!(Task::from_name(&t.name()), Some(*t));
        }
        names.sort();
        names.dedup();
        assert_eq!(names.len(), all.len());
    }

    #[test]
    fn every_task_has_four_training_and_two_heldout_distinct_instructions() {
        for t in Task::all() {
            let mut ins = t.instructions().to_vec();
            ins.sort();
            ins.dedup();
            assert_eq!(ins.len(), 6, "{}", t.name());
            for h in t.heldout_instructions() {
                assert!(!t.training_instructions().contains(&h));
            }
        }
    }

    #[test]
    fn wrap_angle_stays_in_minus_pi_pi() {
        for a in [-10.0f32, -3.5, 0.0, 3.5, 10.0] {
            let w = wrap_angle(a);
            assert!((-std::f32::consts::PI..=std::f32::consts::PI).contains(&w));
            assert!(
                ((a - w) / std::f32::consts::TAU).fract().abs() < 1e-4
                    || ((a - w) / std::f32::consts::TAU).fract().abs() > 0.9999
            );
        }
    }
}

//! The physical scene: rapier3d bodies, colliders and joints for the table, the articulated
//! furniture, the blocks and the gripper, plus the shapes the rasterizer draws for them.

use rapier3d::prelude::*;

use crate::config::Variation;
use crate::layout::TableTexture;
use crate::layout::*;

pub type Vec3 = rapier3d::math::Vector;
pub type Quat = rapier3d::math::Rotation;

pub(crate) const GROUP_STATIC: Group = Group::GROUP_1;
pub(crate) const GROUP_HAND: Group = Group::GROUP_2;
pub(crate) const GROUP_OBJECT: Group = Group::GROUP_3;
pub(crate) const GROUP_FURNITURE: Group = Group::GROUP_4;

const BLOCK_DENSITY: f32 = 600.0;
const FURNITURE_DENSITY: f32 = 400.0;

/// The three task blocks, in CALVIN's `scene_obs` order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum BlockId {
    Red,
    Blue,
    Pink,
}

impl BlockId {
    pub const ALL: [BlockId; 3] = [BlockId::Red, BlockId::Blue, BlockId::Pink];
    pub fn index(self) -> usize {
        self as usize
    }
    pub fn name(self) -> &'static str {
        match self {
            BlockId::Red => "red",
            BlockId::Blue => "blue",
            BlockId::Pink => "pink",
        }
    }
}

/// A block's collision and drawing shape (z is up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    Box { half: [f32; 3] },
    Cylinder { radius: f32, half_height: f32 },
}

impl Solid {
    pub fn half_height(&self) -> f32 {
        match *self {
            Solid::Box { half } => half[2],
            Solid::Cylinder { half_height, .. } => half_height,
        }
    }

    /// Half extent along a horizontal unit direction `dir` in the block's own frame.
    pub fn half_extent_along(&self, dir_local: Vec3) -> f32 {
        match *self {
            Solid::Box { half } => {
                dir_local.x.abs() * half[0]
                    + dir_local.y.abs() * half[1]
                    + dir_local.z.abs() * half[2]
            }
            Solid::Cylinder { radius, .. } => radius,
        }
    }

    /// The largest horizontal half extent (a radius that bounds the footprint).
    pub fn footprint_radius(&self) -> f32 {
        match *self {
            Solid::Box { half } => (half[0] * half[0] + half[1] * half[1]).sqrt(),
            Solid::Cylinder { radius, .. } => radius,
        }
    }

    fn collider(&self) -> ColliderBuilder {
        match *self {
            Solid::Box { half } => ColliderBuilder::cuboid(half[0], half[1], half[2]),
            // rapier's cylinders stand along y; turn them to stand along z.
            Solid::Cylinder {
                radius,
                half_height,
            } => ColliderBuilder::cylinder(half_height, radius).rotation(Vec3::new(
                std::f32::consts::FRAC_PI_2,
                0.0,
                0.0,
            )),
        }
    }
}

/// What a drawn part looks like.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Paint {
    Flat([f32; 3]),
    /// The table top, with its texture.
    Table([f32; 3], TableTexture),
    /// Lit colour when the LED or bulb is on, dark one when off.
    Led,
    Bulb,
}

/// One drawn part: a solid attached to a body (or to the world) at a local pose.
#[derive(Debug, Clone)]
pub struct Part {
    pub body: Option<RigidBodyHandle>,
    pub local: Pose,
    pub solid: Solid,
    pub paint: Paint,
}

/// Bodies and joints of the articulated furniture.
#[derive(Debug, Clone, Copy)]
pub struct Furniture {
    pub slider: RigidBodyHandle,
    pub drawer: RigidBodyHandle,
    pub button: RigidBodyHandle,
    pub switch: RigidBodyHandle,
}

pub struct Scene {
    pub world: PhysicsWorld,
    pub fixed: RigidBodyHandle,
    pub hand: RigidBodyHandle,
    pub fingers: [RigidBodyHandle; 2],
    pub furniture: Furniture,
    pub blocks: [RigidBodyHandle; 3],
    pub block_solids: [Solid; 3],
    pub distractors: Vec<(RigidBodyHandle, Solid)>,
    pub parts: Vec<Part>,
}

pub fn v3(a: [f32; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

fn cuboid(half: [f32; 3]) -> Solid {
    Solid::Box { half }
}

/// Standard and unseen block shapes and colours.
pub fn block_look(id: BlockId, unseen: bool) -> (Solid, [f32; 3]) {
    match (id, unseen) {
        (BlockId::Red, false) => (cuboid([0.025, 0.025, 0.025]), [0.85, 0.12, 0.1]),
        (BlockId::Blue, false) => (cuboid([0.03, 0.03, 0.022]), [0.12, 0.25, 0.85]),
        (BlockId::Pink, false) => (cuboid([0.035, 0.02, 0.02]), [0.95, 0.45, 0.7]),
        (BlockId::Red, true) => (
            Solid::Cylinder {
                radius: 0.025,
                half_height: 0.025,
            },
            [0.6, 0.05, 0.15],
        ),
        (BlockId::Blue, true) => (
            Solid::Cylinder {
                radius: 0.03,
                half_height: 0.022,
            },
            [0.1, 0.6, 0.85],
        ),
        (BlockId::Pink, true) => (cuboid([0.02, 0.02, 0.035]), [0.8, 0.25, 0.9]),
    }
}

/// A movable object (a block or a distractor) on the table at `at`, drawn in `paint`.
fn add_object(
    world: &mut PhysicsWorld,
    parts: &mut Vec<Part>,
    solid: Solid,
    at: Vec3,
    paint: Paint,
    ccd: bool,
) -> RigidBodyHandle {
    let object_groups = InteractionGroups::new(GROUP_OBJECT, Group::ALL, InteractionTestMode::And);
    let body = world.insert_body(
        RigidBodyBuilder::dynamic()
            .can_sleep(false)
            .translation(at)
            .ccd_enabled(ccd),
    );
    world.insert_collider(
        solid
            .collider()
            .density(BLOCK_DENSITY)
            .friction(0.7)
            .collision_groups(object_groups),
        Some(body),
    );
    parts.push(Part {
        body: Some(body),
        local: Pose::IDENTITY,
        solid,
        paint,
    });
    body
}

/// Fixed geometry (table, cabinet, drawer housing, button base, switch track, LED) and what
/// is drawn only (bulb, its post, a back wall); returns the fixed body.
fn build_fixed(
    world: &mut PhysicsWorld,
    parts: &mut Vec<Part>,
    layout: &Layout,
    variation: &Variation,
) -> RigidBodyHandle {
    let static_groups = InteractionGroups::new(GROUP_STATIC, Group::ALL, InteractionTestMode::And);

    // Fixed geometry: table, cabinet, drawer housing, button base, switch track.
    let fixed = world.insert_body(RigidBodyBuilder::fixed());
    let add_fixed = |world: &mut PhysicsWorld,
                     parts: &mut Vec<Part>,
                     center: [f32; 3],
                     half: [f32; 3],
                     paint: Paint| {
        let collider = ColliderBuilder::cuboid(half[0], half[1], half[2])
            .translation(v3(center))
            .friction(0.6)
            .collision_groups(static_groups);
        world.insert_collider(collider, Some(fixed));
        parts.push(Part {
            body: None,
            local: Pose::from_translation(v3(center)),
            solid: cuboid(half),
            paint,
        });
    };
    let wood = Paint::Flat([0.55, 0.4, 0.28]);
    let grey = Paint::Flat([0.45, 0.45, 0.48]);
    add_fixed(
        world,
        parts,
        [0.0, 0.0, -TABLE_THICKNESS / 2.0],
        [TABLE_HALF[0], TABLE_HALF[1], TABLE_THICKNESS / 2.0],
        Paint::Table(
            variation.table_color.unwrap_or(layout.table_color),
            variation.table_texture.unwrap_or(layout.table_texture),
        ),
    );
    add_fixed(world, parts, layout.cabinet_center, CABINET_HALF, wood);
    let hx = (layout.housing_x[0] + layout.housing_x[1]) / 2.0;
    let hy = (layout.housing_y[0] + layout.housing_y[1]) / 2.0;
    let half_x = (layout.housing_x[1] - layout.housing_x[0]) / 2.0;
    let half_y = (layout.housing_y[1] - layout.housing_y[0]) / 2.0;
    let top_half = (HOUSING_TOP[1] - HOUSING_TOP[0]) / 2.0;
    add_fixed(
        world,
        parts,
        [hx, hy, (HOUSING_TOP[0] + HOUSING_TOP[1]) / 2.0],
        [half_x, half_y, top_half],
        wood,
    );
    for x in [layout.housing_x[0] + WALL, layout.housing_x[1] - WALL] {
        add_fixed(
            world,
            parts,
            [x, hy, HOUSING_TOP[0] / 2.0],
            [WALL, half_y, HOUSING_TOP[0] / 2.0],
            wood,
        );
    }
    add_fixed(
        world,
        parts,
        [hx, layout.housing_y[1] - WALL, HOUSING_TOP[0] / 2.0],
        [half_x, WALL, HOUSING_TOP[0] / 2.0],
        wood,
    );
    add_fixed(
        world,
        parts,
        layout.button_base_center,
        BUTTON_BASE_HALF,
        grey,
    );
    add_fixed(
        world,
        parts,
        layout.switch_base_center,
        SWITCH_BASE_HALF,
        grey,
    );
    add_fixed(world, parts, layout.led_center, LED_HALF, Paint::Led);
    // The bulb is drawn only (no collider): it sits on a post out of the arm's way.
    parts.push(Part {
        body: None,
        local: Pose::from_translation(v3(layout.bulb_center)),
        solid: Solid::Cylinder {
            radius: BULB_RADIUS,
            half_height: BULB_RADIUS,
        },
        paint: Paint::Bulb,
    });
    parts.push(Part {
        body: None,
        local: Pose::from_translation(Vec3::new(
            layout.bulb_center[0],
            layout.bulb_center[1],
            layout.bulb_center[2] / 2.0 - BULB_RADIUS / 2.0,
        )),
        solid: cuboid([
            0.004,
            0.004,
            layout.bulb_center[2] / 2.0 - BULB_RADIUS / 2.0,
        ]),
        paint: grey,
    });
    // A back wall, drawn only, so the static camera sees a background.
    parts.push(Part {
        body: None,
        local: Pose::from_translation(Vec3::new(0.0, 0.6, 0.2)),
        solid: cuboid([1.5, 0.01, 0.6]),
        paint: Paint::Flat([0.8, 0.82, 0.85]),
    });

    fixed
}

/// The three blocks at neutral places, and their shapes.
fn build_blocks(
    world: &mut PhysicsWorld,
    parts: &mut Vec<Part>,
    unseen_objects: bool,
) -> ([RigidBodyHandle; 3], [Solid; 3]) {
    let mut blocks = Vec::new();
    let mut block_solids = Vec::new();
    for (i, id) in BlockId::ALL.into_iter().enumerate() {
        let (solid, color) = block_look(id, unseen_objects);
        let at = Vec3::new(-0.3 + 0.15 * i as f32, -0.1, solid.half_height());
        blocks.push(add_object(
            world,
            parts,
            solid,
            at,
            Paint::Flat(color),
            true,
        ));
        block_solids.push(solid);
    }
    (
        [blocks[0], blocks[1], blocks[2]],
        [block_solids[0], block_solids[1], block_solids[2]],
    )
}

/// `n` distractor objects (alternating cylinders and boxes) for the distractors suite.
fn build_distractors(
    world: &mut PhysicsWorld,
    parts: &mut Vec<Part>,
    n: usize,
) -> Vec<(RigidBodyHandle, Solid)> {
    let colors = [
        [0.2, 0.7, 0.25],
        [0.95, 0.85, 0.2],
        [0.3, 0.3, 0.3],
        [0.6, 0.4, 0.9],
        [0.1, 0.8, 0.8],
        [0.9, 0.5, 0.1],
    ];
    (0..n)
        .map(|i| {
            let solid = if i % 2 == 0 {
                Solid::Cylinder {
                    radius: 0.018,
                    half_height: 0.03,
                }
            } else {
                cuboid([0.015, 0.03, 0.015])
            };
            let at = Vec3::new(0.0, -0.3 + 0.05 * i as f32, solid.half_height());
            let paint = Paint::Flat(colors[i % colors.len()]);
            (add_object(world, parts, solid, at, paint, false), solid)
        })
        .collect()
}

/// The gripper: a kinematic palm (with a drawn forearm) and two kinematic fingers.
fn build_gripper(
    world: &mut PhysicsWorld,
    parts: &mut Vec<Part>,
) -> (RigidBodyHandle, [RigidBodyHandle; 2]) {
    let hand_groups = InteractionGroups::new(GROUP_HAND, Group::ALL, InteractionTestMode::And);
    let hand =
        world.insert_body(RigidBodyBuilder::kinematic_position_based().translation(v3(HOME_TCP)));
    world.insert_collider(
        ColliderBuilder::cuboid(PALM_HALF[0], PALM_HALF[1], PALM_HALF[2])
            .translation(Vec3::new(0.0, 0.0, FINGER_LEN + PALM_HALF[2]))
            .friction(1.0)
            .collision_groups(hand_groups),
        Some(hand),
    );
    let metal = Paint::Flat([0.25, 0.25, 0.28]);
    parts.push(Part {
        body: Some(hand),
        local: Pose::from_translation(Vec3::new(0.0, 0.0, FINGER_LEN + PALM_HALF[2])),
        solid: cuboid(PALM_HALF),
        paint: metal,
    });
    // The arm's forearm, drawn only: a column above the palm.
    parts.push(Part {
        body: Some(hand),
        local: Pose::from_translation(Vec3::new(0.0, 0.0, FINGER_LEN + 2.0 * PALM_HALF[2] + 0.12)),
        solid: cuboid([0.018, 0.018, 0.12]),
        paint: Paint::Flat([0.85, 0.85, 0.88]),
    });
    let mut fingers = Vec::new();
    for _ in 0..2 {
        let finger = world
            .insert_body(RigidBodyBuilder::kinematic_position_based().translation(v3(HOME_TCP)));
        world.insert_collider(
            ColliderBuilder::cuboid(FINGER_HALF[0], FINGER_HALF[1], FINGER_HALF[2])
                .friction(1.0)
                .collision_groups(hand_groups),
            Some(finger),
        );
        parts.push(Part {
            body: Some(finger),
            local: Pose::IDENTITY,
            solid: cuboid(FINGER_HALF),
            paint: metal,
        });
        fingers.push(finger);
    }

    (hand, [fingers[0], fingers[1]])
}

impl Scene {
    /// Builds the scene with everything at a neutral place; `Env::reset` positions it.
    pub fn build(layout: &Layout, variation: &Variation, physics_dt: f32) -> Scene {
        let mut world = PhysicsWorld::new();
        world.gravity = Vec3::new(0.0, 0.0, -9.81);
        world.integration_parameters.dt = physics_dt;
        let mut parts = Vec::new();
        let fixed = build_fixed(&mut world, &mut parts, layout, variation);
        let furniture = build_furniture(&mut world, &mut parts, layout, fixed);
        let (blocks, block_solids) = build_blocks(&mut world, &mut parts, variation.unseen_objects);
        let distractors = build_distractors(&mut world, &mut parts, variation.distractors as usize);
        let (hand, fingers) = build_gripper(&mut world, &mut parts);
        Scene {
            world,
            fixed,
            hand,
            fingers,
            furniture,
            blocks,
            block_solids,
            distractors,
            parts,
        }
    }
}

/// Slider door, drawer, button and switch: dynamic bodies on prismatic joints with limits.
/// A velocity motor with target 0 acts as joint friction so they stay where they are left.
fn build_furniture(
    world: &mut PhysicsWorld,
    parts: &mut Vec<Part>,
    layout: &Layout,
    fixed: RigidBodyHandle,
) -> Furniture {
    // Furniture slides through its housing's geometry only along its joint, so it need not
    // touch the fixed parts (the button cap sinks into its base when pressed).
    let groups = InteractionGroups::new(
        GROUP_FURNITURE,
        Group::ALL.difference(GROUP_STATIC),
        InteractionTestMode::And,
    );
    let add_part = |world: &mut PhysicsWorld,
                    parts: &mut Vec<Part>,
                    body: RigidBodyHandle,
                    center: [f32; 3],
                    half: [f32; 3],
                    color: [f32; 3]| {
        world.insert_collider(
            ColliderBuilder::cuboid(half[0], half[1], half[2])
                .translation(v3(center))
                .density(FURNITURE_DENSITY)
                .friction(0.8)
                .collision_groups(groups),
            Some(body),
        );
        parts.push(Part {
            body: Some(body),
            local: Pose::from_translation(v3(center)),
            solid: cuboid(half),
            paint: Paint::Flat(color),
        });
    };
    let door_color = [0.35, 0.6, 0.45];
    let handle_color = [0.2, 0.2, 0.22];

    let slider = world.insert_body(
        RigidBodyBuilder::dynamic()
            .can_sleep(false)
            .translation(v3(layout.slider_origin)),
    );
    add_part(world, parts, slider, [0.0; 3], SLIDER_HALF, door_color);
    add_part(
        world,
        parts,
        slider,
        SLIDER_KNOB_OFFSET,
        SLIDER_KNOB_HALF,
        handle_color,
    );
    let joint = PrismaticJointBuilder::new(Vec3::X)
        .local_anchor1(v3(layout.slider_origin))
        .local_anchor2(Vec3::ZERO)
        .limits([0.0, SLIDER_TRAVEL])
        .motor_velocity(0.0, 8.0);
    world.insert_impulse_joint(fixed, slider, joint);

    let drawer = world.insert_body(
        RigidBodyBuilder::dynamic()
            .can_sleep(false)
            .translation(v3(layout.drawer_origin)),
    );
    let dx = DRAWER_HALF_X;
    let (y0, y1) = (DRAWER_Y[0], DRAWER_Y[1]);
    let yc = (y0 + y1) / 2.0;
    let yh = (y1 - y0) / 2.0;
    let bottom_c = (DRAWER_BOTTOM[0] + DRAWER_BOTTOM[1]) / 2.0;
    let bottom_h = (DRAWER_BOTTOM[1] - DRAWER_BOTTOM[0]) / 2.0;
    let wall_c = (DRAWER_BOTTOM[0] + DRAWER_WALL_TOP) / 2.0;
    let wall_h = (DRAWER_WALL_TOP - DRAWER_BOTTOM[0]) / 2.0;
    let drawer_color = [0.62, 0.48, 0.33];
    add_part(
        world,
        parts,
        drawer,
        [0.0, yc, bottom_c],
        [dx, yh, bottom_h],
        drawer_color,
    );
    add_part(
        world,
        parts,
        drawer,
        [0.0, y0 + WALL, wall_c],
        [dx, WALL, wall_h],
        drawer_color,
    );
    add_part(
        world,
        parts,
        drawer,
        [0.0, y1 - WALL, wall_c],
        [dx, WALL, wall_h],
        drawer_color,
    );
    add_part(
        world,
        parts,
        drawer,
        [-dx + WALL, yc, wall_c],
        [WALL, yh, wall_h],
        drawer_color,
    );
    add_part(
        world,
        parts,
        drawer,
        [dx - WALL, yc, wall_c],
        [WALL, yh, wall_h],
        drawer_color,
    );
    add_part(
        world,
        parts,
        drawer,
        HANDLE_BAR_CENTER,
        HANDLE_BAR_HALF,
        handle_color,
    );
    let post_y = (HANDLE_BAR_CENTER[1] + HANDLE_BAR_HALF[1] + y0) / 2.0;
    let post_h = (y0 - (HANDLE_BAR_CENTER[1] + HANDLE_BAR_HALF[1])) / 2.0;
    for x in [-HANDLE_POST_X, HANDLE_POST_X] {
        add_part(
            world,
            parts,
            drawer,
            [x, post_y, HANDLE_BAR_CENTER[2]],
            [0.006, post_h, HANDLE_BAR_HALF[2]],
            handle_color,
        );
    }
    let joint = PrismaticJointBuilder::new(-Vec3::Y)
        .local_anchor1(v3(layout.drawer_origin))
        .local_anchor2(Vec3::ZERO)
        .limits([0.0, DRAWER_TRAVEL])
        .motor_velocity(0.0, 8.0);
    world.insert_impulse_joint(fixed, drawer, joint);

    let cap_origin = [
        layout.button_base_center[0],
        layout.button_base_center[1],
        BUTTON_CAP_REST_Z,
    ];
    let button = world.insert_body(
        RigidBodyBuilder::dynamic()
            .can_sleep(false)
            .translation(v3(cap_origin))
            .gravity_scale(0.0),
    );
    add_part(
        world,
        parts,
        button,
        [0.0; 3],
        BUTTON_CAP_HALF,
        [0.85, 0.85, 0.8],
    );
    let joint = PrismaticJointBuilder::new(Vec3::Z)
        .local_anchor1(v3(cap_origin))
        .local_anchor2(Vec3::ZERO)
        .limits([-BUTTON_TRAVEL, 0.0])
        .motor_position(0.0, 400.0, 40.0);
    world.insert_impulse_joint(fixed, button, joint);

    let switch = world.insert_body(
        RigidBodyBuilder::dynamic()
            .can_sleep(false)
            .translation(v3(layout.switch_origin)),
    );
    add_part(
        world,
        parts,
        switch,
        [0.0; 3],
        SWITCH_KNOB_HALF,
        [0.9, 0.9, 0.9],
    );
    let joint = PrismaticJointBuilder::new(Vec3::X)
        .local_anchor1(v3(layout.switch_origin))
        .local_anchor2(Vec3::ZERO)
        .limits([0.0, SWITCH_TRAVEL])
        .motor_velocity(0.0, 8.0);
    world.insert_impulse_joint(fixed, switch, joint);

    Furniture {
        slider,
        drawer,
        button,
        switch,
    }
}

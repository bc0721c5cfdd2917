//! Snapshots of the scene: the continuous state oracles compare, the symbolic state the chain
//! sampler plans over, and the initial state an episode starts from.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::layout::*;
use crate::scene::{BlockId, Quat, Solid, Vec3};

/// Pose of one block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockPose {
    pub pos: Vec3,
    pub rot: Quat,
}

impl BlockPose {
    /// Rotation about the world z axis (rad), from the block's x axis.
    pub fn yaw(&self) -> f32 {
        let x = self.rot * Vec3::X;
        x.y.atan2(x.x)
    }
    /// How upright the block is: 1 when its z axis points up.
    pub fn uprightness(&self) -> f32 {
        (self.rot * Vec3::Z).z
    }
}

/// Everything a task oracle looks at.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneState {
    /// Where the fixtures stand.
    pub layout: &'static Layout,
    pub slider: f32,
    pub drawer: f32,
    pub button: f32,
    pub switch: f32,
    pub led: bool,
    pub bulb: bool,
    pub blocks: [BlockPose; 3],
    pub solids: [Solid; 3],
    pub grasped: Option<BlockId>,
    pub tcp: Vec3,
    pub yaw: f32,
}

/// Where a block is, symbolically.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Place {
    Table,
    Grasped,
    Drawer,
    Shelf,
    On(BlockId),
    /// Knocked over or somewhere no task expects (e.g. on the floor).
    Elsewhere,
}

/// The symbolic state the chain sampler reasons over (CALVIN's task conditions).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Symbolic {
    pub drawer_open: bool,
    pub slider_right: bool,
    pub led: bool,
    pub bulb: bool,
    pub blocks: [Place; 3],
}

impl Symbolic {
    pub fn grasped(&self) -> Option<BlockId> {
        BlockId::ALL
            .into_iter()
            .find(|b| self.blocks[b.index()] == Place::Grasped)
    }
    /// True when nothing stands on `b`.
    pub fn is_clear(&self, b: BlockId) -> bool {
        self.blocks.iter().all(|p| *p != Place::On(b))
    }
    /// Blocks on the table with nothing on them, in `BlockId` order.
    pub fn free_on_table(&self) -> impl Iterator<Item = BlockId> + '_ {
        BlockId::ALL
            .into_iter()
            .filter(|b| self.blocks[b.index()] == Place::Table && self.is_clear(*b))
    }
}

/// Tolerance on a resting block's height (m).
const REST_TOL: f32 = 0.012;

impl SceneState {
    pub fn block(&self, b: BlockId) -> &BlockPose {
        &self.blocks[b.index()]
    }

    pub fn drawer_open(&self) -> bool {
        self.drawer > DRAWER_TRAVEL / 2.0
    }
    pub fn slider_right(&self) -> bool {
        self.slider > SLIDER_TRAVEL / 2.0
    }

    /// Resting upright on the table top, inside the table and not in a container.
    pub fn on_table(&self, b: BlockId) -> bool {
        let p = self.block(b);
        let solid = &self.solids[b.index()];
        p.uprightness() > 0.95
            && (p.pos.z - solid.half_height()).abs() < REST_TOL
            && p.pos.x.abs() < TABLE_HALF[0]
            && p.pos.y.abs() < TABLE_HALF[1]
            && !self.in_drawer(b)
    }

    /// Inside the drawer box (anywhere in it; the drawer may be open or closed).
    pub fn in_drawer(&self, b: BlockId) -> bool {
        let p = self.block(b).pos;
        let origin = Vec3::new(
            self.layout.drawer_origin[0],
            self.layout.drawer_origin[1] - self.drawer,
            self.layout.drawer_origin[2],
        );
        let local = p - origin;
        local.x.abs() < DRAWER_HALF_X - WALL
            && local.y > DRAWER_Y[0] + WALL
            && local.y < DRAWER_Y[1] - WALL
            && local.z > DRAWER_BOTTOM[1] - 0.005
            && local.z < DRAWER_WALL_TOP
    }

    /// Resting on the cabinet top.
    pub fn on_shelf(&self, b: BlockId) -> bool {
        let p = self.block(b).pos;
        let solid = &self.solids[b.index()];
        let (cx, cy) = (self.layout.cabinet_center[0], self.layout.cabinet_center[1]);
        (p.x - cx).abs() < CABINET_HALF[0]
            && (p.y - cy).abs() < CABINET_HALF[1]
            && (p.z - SHELF_TOP - solid.half_height()).abs() < REST_TOL
    }

    /// `top` rests on `bottom`.
    pub fn stacked_on(&self, top: BlockId, bottom: BlockId) -> bool {
        if top == bottom {
            return false;
        }
        let (t, b) = (self.block(top), self.block(bottom));
        let expected =
            self.solids[top.index()].half_height() + self.solids[bottom.index()].half_height();
        let dz = t.pos.z - b.pos.z;
        let dxy = ((t.pos.x - b.pos.x).powi(2) + (t.pos.y - b.pos.y).powi(2)).sqrt();
        (dz - expected).abs() < REST_TOL && dxy < self.solids[bottom.index()].footprint_radius()
    }

    /// What the chain sampler would call this state.
    pub fn symbolic(&self) -> Symbolic {
        let mut blocks = [Place::Elsewhere; 3];
        for b in BlockId::ALL {
            blocks[b.index()] = if self.grasped == Some(b) {
                Place::Grasped
            } else if self.in_drawer(b) {
                Place::Drawer
            } else if self.on_shelf(b) {
                Place::Shelf
            } else if self.on_table(b) {
                Place::Table
            } else if let Some(under) = BlockId::ALL.into_iter().find(|u| self.stacked_on(b, *u)) {
                Place::On(under)
            } else {
                Place::Elsewhere
            };
        }
        Symbolic {
            drawer_open: self.drawer_open(),
            slider_right: self.slider_right(),
            led: self.led,
            bulb: self.bulb,
            blocks,
        }
    }
}

/// How an episode starts. `InitialState::sample` draws one like CALVIN's varied start scenes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InitialState {
    pub drawer_open: bool,
    pub slider_right: bool,
    pub led: bool,
    pub bulb: bool,
    /// Block x, y and yaw on the table, in red, blue, pink order.
    pub blocks: [[f32; 3]; 3],
    /// `Some((top, bottom))`: block `top` starts stacked on block `bottom` (indices).
    pub stack: Option<(usize, usize)>,
    /// x, y of each distractor.
    pub distractors: Vec<[f32; 2]>,
}

impl InitialState {
    /// A random start: furniture states and lights uniform, blocks spread over the table
    /// region, sometimes two of them stacked.
    pub fn sample(rng: &mut impl Rng, layout: &Layout, distractors: usize) -> Self {
        let mut points: Vec<[f32; 2]> = Vec::new();
        let blocks = [(); 3].map(|_| {
            let p = free_spot(rng, layout, &points, BLOCK_MIN_SPACING);
            points.push(p);
            [
                p[0],
                p[1],
                rng.random_range(-std::f32::consts::PI..std::f32::consts::PI),
            ]
        });
        let stack = if rng.random_bool(0.25) {
            let top = rng.random_range(0..3);
            let bottom = (top + rng.random_range(1..3)) % 3;
            Some((top, bottom))
        } else {
            None
        };
        let distractors = (0..distractors)
            .map(|_| {
                let p = free_spot(rng, layout, &points, 0.08);
                points.push(p);
                p
            })
            .collect();
        Self {
            drawer_open: rng.random_bool(0.5),
            slider_right: rng.random_bool(0.5),
            led: rng.random_bool(0.5),
            bulb: rng.random_bool(0.5),
            blocks,
            stack,
            distractors,
        }
    }
}

/// A point in the block region at least `spacing` from every point in `taken` (best effort:
/// after many tries it returns the farthest candidate seen).
pub fn free_spot(
    rng: &mut impl Rng,
    layout: &Layout,
    taken: &[[f32; 2]],
    spacing: f32,
) -> [f32; 2] {
    let mut best = ([0.0, 0.0], -1.0f32);
    for _ in 0..200 {
        let p = [
            rng.random_range(layout.block_region_x[0]..layout.block_region_x[1]),
            rng.random_range(layout.block_region_y[0]..layout.block_region_y[1]),
        ];
        let d = taken
            .iter()
            .map(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
            .fold(f32::INFINITY, f32::min);
        if d >= spacing {
            return p;
        }
        if d > best.1 {
            best = (p, d);
        }
    }
    best.0
}

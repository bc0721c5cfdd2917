//! One simulated environment: reset, step with a relative end-effector action, observe.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;

use crate::SimError;
use crate::config::SimConfig;
use crate::layout::*;
use crate::render::{Camera, Image, Lights, Renderer};
use crate::scene::{BlockId, GROUP_HAND, GROUP_OBJECT, Quat, Scene, Solid, Vec3, v3};
use crate::state::{BlockPose, InitialState, SceneState};

/// Action layout: Δx, Δy, Δz, Δyaw (each in [-1, 1], scaled by the config), gripper
/// (> 0 opens, ≤ 0 closes; CALVIN's +1 / -1).
pub const ACTION_DIM: usize = 5;
/// `robot_obs` layout (CALVIN's where it applies): tcp xyz (3), tcp euler xyz (3), gripper
/// width (1), joint positions x, y, z, yaw of the gantry arm (4), last gripper action (1).
pub const ROBOT_OBS_DIM: usize = 12;
/// `scene_obs` layout (CALVIN's): slider, drawer, button, switch, bulb, LED, then for the red,
/// blue and pink block: position (3) and euler xyz (3).
pub const SCENE_OBS_DIM: usize = 24;

/// What the policy sees after a step.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    pub robot_obs: [f32; ROBOT_OBS_DIM],
    pub scene_obs: [f32; SCENE_OBS_DIM],
    /// Static camera, when rendering was asked for.
    pub rgb_static: Option<Image>,
    /// Gripper camera, when rendering was asked for.
    pub rgb_gripper: Option<Image>,
}

#[derive(Debug, Clone, Copy)]
struct Grasp {
    body: RigidBodyHandle,
    joint: ImpulseJointHandle,
    block: Option<BlockId>,
}

/// A single tabletop environment.
///
/// ```
/// use reinbot_sim::{Env, SimConfig};
/// let mut env = Env::new(SimConfig::default()).unwrap();
/// env.reset(7);
/// env.step(&[0.5, 0.0, -0.2, 0.0, 1.0]).unwrap();
/// let obs = env.observe(true);
/// assert_eq!(obs.rgb_static.unwrap().width, 96);
/// ```
pub struct Env {
    cfg: SimConfig,
    scene: Scene,
    tcp: Vec3,
    yaw: f32,
    width: f32,
    last_gripper: f32,
    grasp: Option<Grasp>,
    led: bool,
    button_latched: bool,
    steps: u64,
    renderer: Renderer,
    initial: InitialState,
}

/// Physics steps run after a reset so that everything comes to rest before the first frame.
const SETTLE_STEPS: usize = 10;

impl Env {
    pub fn new(cfg: SimConfig) -> Result<Self, SimError> {
        cfg.validate()?;
        let initial = InitialState::sample(
            &mut ChaCha8Rng::seed_from_u64(0),
            cfg.layout(),
            cfg.variation.distractors as usize,
        );
        let scene = Scene::build(cfg.layout(), &cfg.variation, cfg.physics_dt());
        let mut env = Self {
            cfg,
            scene,
            tcp: v3(HOME_TCP),
            yaw: 0.0,
            width: GRIPPER_MAX_WIDTH,
            last_gripper: 1.0,
            grasp: None,
            led: false,
            button_latched: false,
            steps: 0,
            renderer: Renderer::default(),
            initial: initial.clone(),
        };
        env.reset_to(&initial);
        Ok(env)
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Starts a new episode from a start state drawn with `seed`.
    pub fn reset(&mut self, seed: u64) -> Observation {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let initial = InitialState::sample(
            &mut rng,
            self.cfg.layout(),
            self.cfg.variation.distractors as usize,
        );
        self.reset_to(&initial);
        self.observe(false)
    }

    /// Starts a new episode from a given start state. The physics world is rebuilt, so an
    /// episode depends only on its start state and its actions.
    pub fn reset_to(&mut self, initial: &InitialState) {
        self.scene = Scene::build(
            self.cfg.layout(),
            &self.cfg.variation,
            self.cfg.physics_dt(),
        );
        self.tcp = v3(HOME_TCP);
        self.yaw = 0.0;
        self.width = GRIPPER_MAX_WIDTH;
        self.last_gripper = 1.0;
        self.grasp = None;
        self.led = initial.led;
        self.button_latched = false;
        self.steps = 0;
        self.initial = initial.clone();
        let layout = self.cfg.layout();
        let scene = &mut self.scene;
        let f = scene.furniture;
        let set_translation = |scene: &mut Scene, body: RigidBodyHandle, t: Vec3| {
            scene.world.bodies[body].set_translation(t, true);
        };
        let slider = if initial.slider_right {
            SLIDER_TRAVEL
        } else {
            0.0
        };
        set_translation(scene, f.slider, v3(layout.slider_origin) + Vec3::X * slider);
        let drawer = if initial.drawer_open {
            DRAWER_TRAVEL
        } else {
            0.0
        };
        set_translation(scene, f.drawer, v3(layout.drawer_origin) - Vec3::Y * drawer);
        let switch = if initial.bulb { SWITCH_TRAVEL } else { 0.0 };
        set_translation(scene, f.switch, v3(layout.switch_origin) + Vec3::X * switch);
        for (i, b) in initial.blocks.iter().enumerate() {
            let solid = scene.block_solids[i];
            let mut pos = Vec3::new(b[0], b[1], solid.half_height() + 0.001);
            if let Some((top, bottom)) = initial.stack
                && top == i
            {
                let under = initial.blocks[bottom];
                pos = Vec3::new(
                    under[0],
                    under[1],
                    2.0 * scene.block_solids[bottom].half_height() + solid.half_height() + 0.001,
                );
            }
            let body = &mut scene.world.bodies[scene.blocks[i]];
            body.set_position(Pose::from_parts(pos, Quat::from_rotation_z(b[2])), true);
        }
        for (i, (body, solid)) in scene.distractors.clone().iter().enumerate() {
            let p = initial.distractors.get(i).copied().unwrap_or([0.0, -0.3]);
            scene.world.bodies[*body]
                .set_translation(Vec3::new(p[0], p[1], solid.half_height() + 0.001), true);
        }
        self.place_gripper(self.tcp, self.yaw, self.width);
        for _ in 0..SETTLE_STEPS {
            self.scene.world.step();
        }
    }

    /// The start state of the current episode.
    pub fn initial_state(&self) -> &InitialState {
        &self.initial
    }

    /// Control steps since the last reset.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Applies one action. A wrong length or a non-finite value is an error and the
    /// environment is left exactly as it was.
    pub fn step(&mut self, action: &[f32]) -> Result<(), SimError> {
        if action.len() != ACTION_DIM {
            return Err(SimError::ActionLength {
                expected: ACTION_DIM,
                got: action.len(),
            });
        }
        if let Some(index) = action.iter().position(|a| !a.is_finite()) {
            return Err(SimError::ActionNotFinite {
                index,
                value: action[index],
            });
        }
        let a: Vec<f32> = action.iter().map(|v| v.clamp(-1.0, 1.0)).collect();
        let wanted = self.tcp + Vec3::new(a[0], a[1], a[2]) * self.cfg.max_pos_step;
        let wanted = wanted.clamp(v3(WORKSPACE_MIN), v3(WORKSPACE_MAX));
        let target_yaw = (self.yaw + a[3] * self.cfg.max_yaw_step).clamp(-YAW_LIMIT, YAW_LIMIT);
        let target_tcp = self.tcp + self.free_motion(wanted - self.tcp, target_yaw);
        let open = a[4] > 0.0;
        if open && let Some(grasp) = self.grasp.take() {
            self.release(grasp);
        }
        let (start_tcp, start_yaw) = (self.tcp, self.yaw);
        let n = self.cfg.substeps;
        let finger_step = self.cfg.finger_speed / n as f32;
        for k in 1..=n {
            let f = k as f32 / n as f32;
            let tcp = start_tcp.lerp(target_tcp, f);
            let yaw = start_yaw + (target_yaw - start_yaw) * f;
            let mut width = if open {
                (self.width + finger_step).min(GRIPPER_MAX_WIDTH)
            } else if self.grasp.is_some() {
                self.width
            } else {
                (self.width - finger_step).max(0.0)
            };
            if !open
                && self.grasp.is_none()
                && let Some((body, block, grip_width)) = self.grasp_candidate(tcp, yaw, width)
            {
                width = grip_width;
                self.attach(body, block, tcp, yaw);
            }
            self.tcp = tcp;
            self.yaw = yaw;
            self.width = width;
            self.place_gripper(tcp, yaw, width);
            self.scene.world.step();
            self.update_button();
        }
        self.last_gripper = if open { 1.0 } else { -1.0 };
        self.steps += 1;
        Ok(())
    }

    /// The part of `delta` the gripper (and a held block) can travel before touching fixed
    /// geometry; blocked axes are dropped so the hand slides along walls.
    fn free_motion(&self, delta: Vec3, yaw: f32) -> Vec3 {
        let full = self.sweep_fraction(delta, yaw);
        if full >= 1.0 {
            return delta;
        }
        let mut moved = Vec3::ZERO;
        for axis in [Vec3::Z, Vec3::X, Vec3::Y] {
            let part = delta * axis;
            if part.length_squared() == 0.0 {
                continue;
            }
            let t = self.sweep_fraction_from(self.tcp + moved, part, yaw);
            moved += part * t;
        }
        moved
    }

    fn sweep_fraction(&self, delta: Vec3, yaw: f32) -> f32 {
        self.sweep_fraction_from(self.tcp, delta, yaw)
    }

    fn sweep_fraction_from(&self, from: Vec3, delta: Vec3, yaw: f32) -> f32 {
        let world = &self.scene.world;
        let options = rapier3d::parry::query::ShapeCastOptions {
            max_time_of_impact: 1.0,
            stop_at_penetration: false,
            ..Default::default()
        };
        let filter = QueryFilter::only_fixed();
        let hand_half = Vec3::new(
            (self.width / 2.0 + 2.0 * FINGER_HALF[0]).max(PALM_HALF[0]),
            FINGER_HALF[1].max(PALM_HALF[1]),
            FINGER_LEN / 2.0 + PALM_HALF[2],
        );
        let hand_shape = Cuboid::new(hand_half);
        let rot = Quat::from_rotation_z(yaw);
        let hand_pose = Pose::from_parts(from + Vec3::Z * hand_half.z, rot);
        let mut fraction = 1.0f32;
        if let Some((_, hit)) = world.cast_shape(&hand_pose, delta, &hand_shape, options, filter) {
            fraction = fraction.min(hit.time_of_impact);
        }
        if let Some(grasp) = self.grasp {
            let body = &world.bodies[grasp.body];
            let offset = from - self.tcp;
            for collider in body.colliders() {
                let c = &world.colliders[*collider];
                let mut pose = *c.position();
                pose.translation += offset;
                if let Some((_, hit)) = world.cast_shape(&pose, delta, c.shape(), options, filter) {
                    fraction = fraction.min(hit.time_of_impact);
                }
            }
        }
        // Stay a hair away from the surface that was hit.
        if fraction < 1.0 {
            (fraction - 0.02).max(0.0)
        } else {
            1.0
        }
    }

    fn hand_pose(tcp: Vec3, yaw: f32) -> Pose {
        Pose::from_parts(tcp, Quat::from_rotation_z(yaw))
    }

    fn place_gripper(&mut self, tcp: Vec3, yaw: f32, width: f32) {
        let hand = Self::hand_pose(tcp, yaw);
        let bodies = &mut self.scene.world.bodies;
        bodies[self.scene.hand].set_next_kinematic_position(hand);
        for (i, finger) in self.scene.fingers.iter().enumerate() {
            let side = if i == 0 { -1.0 } else { 1.0 };
            let local = Vec3::new(side * (width / 2.0 + FINGER_HALF[0]), 0.0, FINGER_HALF[2]);
            bodies[*finger].set_next_kinematic_position(hand * Pose::from_translation(local));
        }
    }

    /// The object the closing fingers would meet at `width`, with the width at which they
    /// stop on it.
    fn grasp_candidate(
        &self,
        tcp: Vec3,
        yaw: f32,
        width: f32,
    ) -> Option<(RigidBodyHandle, Option<BlockId>, f32)> {
        let hand = Self::hand_pose(tcp, yaw);
        let closing = hand.rotation * Vec3::X;
        let across = hand.rotation * Vec3::Y;
        let objects = BlockId::ALL
            .iter()
            .map(|b| {
                (
                    self.scene.blocks[b.index()],
                    Some(*b),
                    self.scene.block_solids[b.index()],
                )
            })
            .chain(self.scene.distractors.iter().map(|(h, s)| (*h, None, *s)));
        let mut best: Option<(RigidBodyHandle, Option<BlockId>, f32)> = None;
        for (body, block, solid) in objects {
            let pose = self.scene.world.bodies[body].position();
            let local = hand.inverse_transform_point(pose.translation);
            let inv = pose.rotation.inverse();
            let ex = solid.half_extent_along(inv * closing);
            let ey = solid.half_extent_along(inv * across);
            let ez = solid.half_extent_along(inv * Vec3::Z);
            let reach = local.x.abs() + ex;
            let between = reach <= self.width / 2.0 + 0.004;
            let overlaps_across = local.y.abs() < ey + FINGER_HALF[1] - 0.004;
            let overlaps_height = local.z - ez < FINGER_LEN - 0.01 && local.z + ez > 0.008;
            if between && overlaps_across && overlaps_height && width / 2.0 <= reach {
                let grip = 2.0 * reach;
                if best.is_none_or(|b| grip > b.2) {
                    best = Some((body, block, grip));
                }
            }
        }
        best
    }

    /// Holds a closed-on object with a fixed joint (see the crate docs: a stabilised grasp)
    /// and stops it colliding with the fingers that hold it.
    fn attach(&mut self, body: RigidBodyHandle, block: Option<BlockId>, tcp: Vec3, yaw: f32) {
        let world = &mut self.scene.world;
        let hand = Self::hand_pose(tcp, yaw);
        let relative = hand.inverse() * *world.bodies[body].position();
        let joint = FixedJointBuilder::new()
            .local_frame1(relative)
            .local_frame2(Pose::IDENTITY);
        let joint = world.insert_impulse_joint(self.scene.hand, body, joint);
        let colliders: Vec<ColliderHandle> = world.bodies[body].colliders().to_vec();
        for c in colliders {
            world.colliders[c].set_collision_groups(InteractionGroups::new(
                GROUP_OBJECT,
                Group::ALL.difference(GROUP_HAND),
                InteractionTestMode::And,
            ));
        }
        world.bodies[body].wake_up(true);
        self.grasp = Some(Grasp { body, joint, block });
    }

    fn release(&mut self, grasp: Grasp) {
        let world = &mut self.scene.world;
        world.remove_impulse_joint(grasp.joint);
        let colliders: Vec<ColliderHandle> = world.bodies[grasp.body].colliders().to_vec();
        for c in colliders {
            world.colliders[c].set_collision_groups(InteractionGroups::new(
                GROUP_OBJECT,
                Group::ALL,
                InteractionTestMode::And,
            ));
        }
        world.bodies[grasp.body].wake_up(true);
    }

    /// The LED toggles when the button goes down past its trigger depth, once per press.
    fn update_button(&mut self) {
        let depth = -self.button_position();
        if !self.button_latched && depth > BUTTON_TRIGGER {
            self.led = !self.led;
            self.button_latched = true;
        } else if self.button_latched && depth < BUTTON_RELEASE {
            self.button_latched = false;
        }
    }

    fn body_translation(&self, body: RigidBodyHandle) -> Vec3 {
        self.scene.world.bodies[body].translation()
    }
    fn slider_position(&self) -> f32 {
        let layout = self.cfg.layout();
        self.body_translation(self.scene.furniture.slider).x - layout.slider_origin[0]
    }
    fn drawer_position(&self) -> f32 {
        let layout = self.cfg.layout();
        layout.drawer_origin[1] - self.body_translation(self.scene.furniture.drawer).y
    }
    fn button_position(&self) -> f32 {
        self.body_translation(self.scene.furniture.button).z - BUTTON_CAP_REST_Z
    }
    fn switch_position(&self) -> f32 {
        let layout = self.cfg.layout();
        self.body_translation(self.scene.furniture.switch).x - layout.switch_origin[0]
    }
    fn bulb_on(&self) -> bool {
        self.switch_position() > SWITCH_ON_ABOVE
    }

    /// The continuous state task oracles compare.
    pub fn state(&self) -> SceneState {
        let bodies = &self.scene.world.bodies;
        let blocks = self.scene.blocks.map(|h| {
            let p = bodies[h].position();
            BlockPose {
                pos: p.translation,
                rot: p.rotation,
            }
        });
        SceneState {
            layout: self.cfg.layout(),
            slider: self.slider_position(),
            drawer: self.drawer_position(),
            button: self.button_position(),
            switch: self.switch_position(),
            led: self.led,
            bulb: self.bulb_on(),
            blocks,
            solids: self.scene.block_solids,
            grasped: self.grasp.and_then(|g| g.block),
            tcp: self.tcp,
            yaw: self.yaw,
        }
    }

    /// The solid shape of each task block.
    pub fn block_solids(&self) -> [Solid; 3] {
        self.scene.block_solids
    }

    /// Current finger opening (m).
    pub fn gripper_width(&self) -> f32 {
        self.width
    }

    /// The held object's pose relative to the TCP frame, when something is held.
    pub fn held_offset(&self) -> Option<Vec3> {
        let grasp = self.grasp?;
        let pose = self.scene.world.bodies[grasp.body].position();
        Some(Self::hand_pose(self.tcp, self.yaw).inverse_transform_point(pose.translation))
    }

    pub fn observe(&mut self, render: bool) -> Observation {
        let euler = |q: Quat| {
            let (z, y, x) = q.to_euler(rapier3d::glamx::EulerRot::ZYX);
            [x, y, z]
        };
        let tcp_rot = Quat::from_rotation_z(self.yaw) * Quat::from_rotation_x(std::f32::consts::PI);
        let e = euler(tcp_rot);
        let robot_obs = [
            self.tcp.x,
            self.tcp.y,
            self.tcp.z,
            e[0],
            e[1],
            e[2],
            self.width,
            self.tcp.x,
            self.tcp.y,
            self.tcp.z,
            self.yaw,
            self.last_gripper,
        ];
        let state = self.state();
        let mut scene_obs = [0.0f32; SCENE_OBS_DIM];
        scene_obs[..6].copy_from_slice(&[
            state.slider,
            state.drawer,
            state.button,
            state.switch,
            state.bulb as u8 as f32,
            state.led as u8 as f32,
        ]);
        for (i, b) in state.blocks.iter().enumerate() {
            let e = euler(b.rot);
            scene_obs[6 + 6 * i..12 + 6 * i]
                .copy_from_slice(&[b.pos.x, b.pos.y, b.pos.z, e[0], e[1], e[2]]);
        }
        let (rgb_static, rgb_gripper) = if render {
            let [s, g] = self.render();
            (Some(s), Some(g))
        } else {
            (None, None)
        };
        Observation {
            robot_obs,
            scene_obs,
            rgb_static,
            rgb_gripper,
        }
    }

    /// The two camera poses: a fixed one over the robot's shoulder, one on the gripper.
    pub fn cameras(&self) -> [Camera; 2] {
        let stat = Camera::look_at(
            Vec3::new(0.0, -0.98, 0.78),
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::Z,
            46f32.to_radians(),
        );
        let hand = Self::hand_pose(self.tcp, self.yaw);
        let eye = hand.transform_point(Vec3::new(0.0, -0.05, FINGER_LEN + 0.02));
        let target = hand.transform_point(Vec3::new(0.0, 0.03, -0.06));
        let up = hand.rotation * Vec3::Y;
        let grip = Camera::look_at(eye, target, up, 75f32.to_radians());
        [stat, grip]
    }

    /// Renders both cameras: [static, gripper].
    pub fn render(&mut self) -> [Image; 2] {
        let [cs, cg] = self.cameras();
        let lights = Lights {
            led: self.led,
            bulb: self.bulb_on(),
        };
        let bodies = &self.scene.world.bodies;
        let pose_of = |part: &crate::scene::Part| match part.body {
            Some(h) => *bodies[h].position() * part.local,
            None => part.local,
        };
        let mut s = Image::new(self.cfg.static_camera[0], self.cfg.static_camera[1]);
        let mut g = Image::new(self.cfg.gripper_camera[0], self.cfg.gripper_camera[1]);
        self.renderer
            .render(&self.scene.parts, &pose_of, lights, &cs, &mut s);
        self.renderer
            .render(&self.scene.parts, &pose_of, lights, &cg, &mut g);
        [s, g]
    }
}

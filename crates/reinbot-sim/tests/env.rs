//! Environment behaviour: determinism, bad actions, physics and rendering.

use reinbot_sim::{
    ACTION_DIM, BlockId, Env, ExpertStyle, InitialState, SimConfig, SimError, Task, VecEnv,
    prepare, run_expert,
};

fn actions(step: u64) -> [f32; ACTION_DIM] {
    let t = step as f32 * 0.11;
    [
        t.sin(),
        (t * 0.6).cos(),
        (t * 0.4).sin(),
        (t * 0.3).cos() * 0.5,
        if (step / 30).is_multiple_of(2) {
            1.0
        } else {
            -1.0
        },
    ]
}

fn episode(seed: u64) -> Vec<reinbot_sim::Observation> {
    let mut env = Env::new(SimConfig::default()).unwrap();
    env.reset(seed);
    (0..500)
        .map(|i| {
            env.step(&actions(i)).unwrap();
            env.observe(true)
        })
        .collect()
}

#[test]
fn the_same_seed_gives_bit_identical_observations_over_500_steps() {
    let a = episode(42);
    let b = episode(42);
    assert_eq!(a.len(), 500);
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&x.robot_obs),
            bits(&y.robot_obs),
            "robot_obs differs at step {i}"
        );
        assert_eq!(
            bits(&x.scene_obs),
            bits(&y.scene_obs),
            "scene_obs differs at step {i}"
        );
        assert_eq!(
            x.rgb_static, y.rgb_static,
            "static image differs at step {i}"
        );
        assert_eq!(
            x.rgb_gripper, y.rgb_gripper,
            "gripper image differs at step {i}"
        );
    }
    let c = episode(43);
    assert_ne!(
        a[0].scene_obs, c[0].scene_obs,
        "another seed should start elsewhere"
    );
}

#[test]
fn bad_actions_are_errors_and_leave_the_env_unchanged() {
    let mut env = Env::new(SimConfig::default()).unwrap();
    env.reset(5);
    env.step(&[0.3, 0.2, -0.1, 0.1, -1.0]).unwrap();
    let before = env.observe(true);
    let steps = env.steps();
    let bad: Vec<Vec<f32>> = vec![
        vec![f32::NAN, 0.0, 0.0, 0.0, 1.0],
        vec![0.0, f32::INFINITY, 0.0, 0.0, 1.0],
        vec![0.0, 0.0, 0.0, 0.0, f32::NEG_INFINITY],
        vec![0.0; 4],
        vec![0.0; 7],
        vec![],
    ];
    for a in &bad {
        let err = env.step(a).unwrap_err();
        match err {
            SimError::ActionLength { expected: 5, .. } | SimError::ActionNotFinite { .. } => {}
            other => panic!("unexpected error {other}"),
        }
        assert!(!err.to_string().is_empty());
    }
    assert_eq!(env.steps(), steps);
    assert_eq!(env.observe(true), before);
}

#[test]
fn out_of_range_actions_are_clipped_not_rejected() {
    let mut a = Env::new(SimConfig::default()).unwrap();
    let mut b = Env::new(SimConfig::default()).unwrap();
    a.reset(1);
    b.reset(1);
    a.step(&[5.0, -9.0, 3.0, 2.0, 7.0]).unwrap();
    b.step(&[1.0, -1.0, 1.0, 1.0, 1.0]).unwrap();
    assert_eq!(a.observe(false), b.observe(false));
}

#[test]
fn observations_follow_the_documented_layout() {
    let mut env = Env::new(SimConfig::default()).unwrap();
    let initial = InitialState {
        drawer_open: true,
        slider_right: true,
        led: true,
        bulb: true,
        blocks: [[-0.2, -0.1, 0.0], [0.0, -0.1, 0.0], [-0.1, 0.05, 0.0]],
        stack: None,
        distractors: vec![],
    };
    env.reset_to(&initial);
    let obs = env.observe(false);
    let s = obs.scene_obs;
    assert!(
        (s[0] - reinbot_sim::layout::SLIDER_TRAVEL).abs() < 0.01,
        "slider {}",
        s[0]
    );
    assert!(
        (s[1] - reinbot_sim::layout::DRAWER_TRAVEL).abs() < 0.01,
        "drawer {}",
        s[1]
    );
    assert_eq!((s[4], s[5]), (1.0, 1.0), "bulb and LED on");
    assert!(
        (s[6] + 0.2).abs() < 0.005 && (s[7] + 0.1).abs() < 0.005,
        "red block at {:?}",
        &s[6..9]
    );
    let r = obs.robot_obs;
    assert!(
        (r[0] - r[7]).abs() < 1e-6 && (r[2] - r[9]).abs() < 1e-6,
        "gantry joints are the tcp"
    );
    assert!((r[6] - reinbot_sim::layout::GRIPPER_MAX_WIDTH).abs() < 1e-6);
    assert_eq!(r[11], 1.0, "gripper starts open");
}

#[test]
fn a_block_let_go_in_the_air_falls_to_the_table() {
    let mut env = Env::new(SimConfig::default()).unwrap();
    prepare(&mut env, Task::PlaceInSlider, 3).unwrap();
    let held = env.state().grasped.expect("prepare lifts a block");
    // Carry it up and open the hand over the table.
    for _ in 0..6 {
        env.step(&[0.0, 0.0, 1.0, 0.0, -1.0]).unwrap();
    }
    let high = env.state().block(held).pos.z;
    assert!(high > 0.1, "block held up at {high}");
    for _ in 0..40 {
        env.step(&[0.0, 0.0, 0.0, 0.0, 1.0]).unwrap();
    }
    let s = env.state();
    assert_eq!(s.grasped, None);
    assert!(
        s.block(held).pos.z < 0.06,
        "block still at {}",
        s.block(held).pos.z
    );
    assert!(s.symbolic().blocks[held.index()] != reinbot_sim::Place::Grasped);
}

#[test]
fn pressing_the_button_toggles_the_led_each_time() {
    let mut env = Env::new(SimConfig::default()).unwrap();
    prepare(&mut env, Task::TurnOnLed, 0).unwrap();
    assert!(!env.state().led);
    let ep = run_expert(
        &mut env,
        Task::TurnOnLed,
        ExpertStyle::clean(),
        1,
        240,
        false,
        |_, _| {},
    )
    .unwrap();
    assert!(ep.success && env.state().led);
    let ep = run_expert(
        &mut env,
        Task::TurnOffLed,
        ExpertStyle::clean(),
        2,
        240,
        false,
        |_, _| {},
    )
    .unwrap();
    assert!(ep.success && !env.state().led);
}

#[test]
fn doing_nothing_completes_no_task() {
    let mut env = Env::new(SimConfig::default()).unwrap();
    for task in Task::all() {
        prepare(&mut env, task, 9).unwrap();
        let start = env.state();
        let grip = if start.grasped.is_some() { -1.0 } else { 1.0 };
        for _ in 0..60 {
            env.step(&[0.0, 0.0, 0.0, 0.0, grip]).unwrap();
            assert!(
                !task.success(&start, &env.state()),
                "{} succeeded by standing still",
                task.name()
            );
        }
    }
}

#[test]
fn cameras_render_at_their_configured_sizes_and_see_the_scene_change() {
    let cfg = SimConfig {
        static_camera: [80, 60],
        gripper_camera: [40, 30],
        ..SimConfig::default()
    };
    let mut env = Env::new(cfg).unwrap();
    env.reset(2);
    let [s0, g0] = env.render();
    assert_eq!((s0.width, s0.height, s0.data.len()), (80, 60, 80 * 60 * 3));
    assert_eq!((g0.width, g0.height), (40, 30));
    for _ in 0..10 {
        env.step(&[1.0, 0.0, -1.0, 0.0, -1.0]).unwrap();
    }
    let [s1, g1] = env.render();
    assert_ne!(s0, s1, "the static camera sees the arm move");
    assert_ne!(g0, g1, "the gripper camera moves with the hand");
    // Not a blank frame: many distinct colours.
    let mut colours: Vec<[u8; 3]> = s1.data.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    colours.sort();
    colours.dedup();
    assert!(colours.len() > 20, "only {} colours", colours.len());
}

#[test]
fn the_led_is_drawn_lit_when_on() {
    let mut env = Env::new(SimConfig::default()).unwrap();
    let mut initial = InitialState::sample(
        &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1),
        env.config().layout(),
        0,
    );
    initial.led = false;
    env.reset_to(&initial);
    let [off, _] = env.render();
    initial.led = true;
    env.reset_to(&initial);
    let [on, _] = env.render();
    let green = |img: &reinbot_sim::Image| {
        img.data
            .chunks(3)
            .filter(|c| c[1] > 200 && c[0] < 120)
            .count()
    };
    assert!(
        green(&on) > green(&off),
        "lit LED shows more bright green pixels"
    );
}

#[test]
fn a_wrong_config_names_the_field() {
    let cfg = SimConfig {
        substeps: 0,
        ..SimConfig::default()
    };
    let err = Env::new(cfg)
        .err()
        .expect("substeps = 0 is rejected")
        .to_string();
    assert!(err.contains("substeps"), "{err}");
    let err = toml_like_error();
    assert!(err.contains("control_hz"), "{err}");
}

fn toml_like_error() -> String {
    let cfg = SimConfig {
        control_hz: f32::NAN,
        ..SimConfig::default()
    };
    cfg.validate().unwrap_err().to_string()
}

#[test]
fn vectorized_stepping_matches_stepping_one_by_one() {
    let cfg = SimConfig::default();
    let mut venv = VecEnv::new(cfg.clone(), 4, 2).unwrap();
    venv.for_each(|i, e| {
        e.reset(i as u64);
    });
    let mut singles: Vec<Env> = (0..4)
        .map(|i| {
            let mut e = Env::new(cfg.clone()).unwrap();
            e.reset(i);
            e
        })
        .collect();
    for t in 0..30 {
        let acts: Vec<[f32; ACTION_DIM]> = (0..4).map(|i| actions(t + 7 * i)).collect();
        venv.step(&acts).unwrap();
        for (e, a) in singles.iter_mut().zip(&acts) {
            e.step(a).unwrap();
        }
    }
    let batched = venv.observe(true);
    for (b, e) in batched.iter().zip(singles.iter_mut()) {
        assert_eq!(*b, e.observe(true));
    }
    let mut bad = vec![[0.0; ACTION_DIM]; 4];
    bad[2][1] = f32::NAN;
    assert!(venv.step(&bad).is_err());
    assert!(venv.step(&bad[..3]).is_err());
    assert_eq!(
        venv.observe(true),
        batched,
        "rejected batches change nothing"
    );
}

#[test]
fn grasping_holds_the_block_and_opening_releases_it() {
    let mut env = Env::new(SimConfig::default()).unwrap();
    prepare(&mut env, Task::LiftBlockTable(BlockId::Blue), 4).unwrap();
    let ep = run_expert(
        &mut env,
        Task::LiftBlockTable(BlockId::Blue),
        ExpertStyle::clean(),
        0,
        240,
        false,
        |_, _| {},
    )
    .unwrap();
    assert!(ep.success);
    let s = env.state();
    assert_eq!(s.grasped, Some(BlockId::Blue));
    let width = env.gripper_width();
    // The blue block is 6 cm across: the fingers stop on it, not at full opening or closed.
    assert!(
        width > 0.059 && width < reinbot_sim::layout::GRIPPER_MAX_WIDTH - 0.002,
        "fingers stopped at {width}"
    );
    let z = s.block(BlockId::Blue).pos.z;
    env.step(&[0.0, 0.0, 1.0, 0.0, -1.0]).unwrap();
    assert!(
        env.state().block(BlockId::Blue).pos.z > z + 0.01,
        "the held block moves with the hand"
    );
}

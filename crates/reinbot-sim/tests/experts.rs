//! The scripted experts: per-task success, noise, chains and recorded sub-goals.

use reinbot_core::SceneName;
use reinbot_sim::report::{expert_chains, expert_rates};
use reinbot_sim::{Env, ExpertStyle, Phase, SimConfig, Task, prepare, run_expert};

fn in_scene(scene: SceneName) -> SimConfig {
    SimConfig {
        scene,
        ..SimConfig::default()
    }
}

#[test]
fn every_task_expert_succeeds_in_95_percent_of_100_seeded_episodes_in_every_scene() {
    for &scene in SceneName::ALL {
        let report =
            expert_rates(&in_scene(scene), &Task::all(), 100, 0.0, 0.3, 0, &|| {}).unwrap();
        assert_eq!(report.tasks.len(), Task::all().len());
        for (name, rate) in &report.tasks {
            assert_eq!(rate.episodes, 100);
            assert!(
                rate.success_rate >= 0.95,
                "scene {scene}, {name}: {:.2}",
                rate.success_rate
            );
        }
    }
}

#[test]
fn strong_action_noise_makes_experts_fail_often_but_not_always() {
    let report =
        expert_rates(&SimConfig::default(), &Task::all(), 20, 0.5, 0.3, 1, &|| {}).unwrap();
    assert!(
        (0.4..=0.8).contains(&report.mean_success_rate),
        "mean success at noise 0.5: {:.3}",
        report.mean_success_rate
    );
}

#[test]
fn the_expert_completes_at_least_90_percent_of_100_sampled_chains_in_every_scene() {
    for &scene in SceneName::ALL {
        let report = expert_chains(&in_scene(scene), 100, 0, &|| {}).unwrap();
        assert!(
            report.chain_sr[4] >= 0.9,
            "scene {scene}: 5-task chain success {:.2}",
            report.chain_sr[4]
        );
        assert!(
            report.avg_seq_len >= 4.5,
            "scene {scene}: average length {:.2}",
            report.avg_seq_len
        );
        let sr = &report.chain_sr;
        assert!(
            sr.windows(2).all(|w| w[0] >= w[1]),
            "scene {scene}: chain success cannot grow with length: {sr:?}"
        );
    }
}

#[test]
fn demos_differ_in_quality_under_different_seeds() {
    let task = Task::LiftBlockTable(reinbot_sim::BlockId::Red);
    let mut lengths = Vec::new();
    for seed in 0..12u64 {
        let mut env = Env::new(SimConfig::default()).unwrap();
        prepare(&mut env, task, 100).unwrap();
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
        let style = ExpertStyle::sample(&mut rng, 1.0, 0.0);
        let ep = run_expert(&mut env, task, style, seed, 240, false, |_, _| {}).unwrap();
        lengths.push(ep.steps);
    }
    lengths.sort();
    assert!(
        lengths[lengths.len() - 1] >= lengths[0] + 10,
        "same start, sloppy styles, lengths {lengths:?}"
    );
}

#[test]
fn recorded_sub_goals_are_ordered_and_include_grasp_release_and_the_last_step() {
    let mut env = Env::new(SimConfig::default()).unwrap();
    prepare(&mut env, Task::PlaceInDrawer, 2).unwrap();
    let ep = run_expert(
        &mut env,
        Task::PlaceInDrawer,
        ExpertStyle::clean(),
        0,
        240,
        false,
        |_, _| {},
    )
    .unwrap();
    assert!(ep.success);
    let steps: Vec<u32> = ep.boundaries.iter().map(|b| b.step).collect();
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "{steps:?}");
    assert!(ep.boundaries.iter().any(|b| b.phase == Phase::Release));
    assert_eq!(ep.boundaries.last().unwrap().step, ep.steps - 1);

    let phases = |task: Task| {
        let mut env = Env::new(SimConfig::default()).unwrap();
        prepare(&mut env, task, 2).unwrap();
        let ep = run_expert(
            &mut env,
            task,
            ExpertStyle::clean(),
            0,
            240,
            false,
            |_, _| {},
        )
        .unwrap();
        assert!(ep.success, "{}", task.name());
        ep.boundaries
            .iter()
            .map(|b| b.phase)
            .collect::<Vec<Phase>>()
    };
    // A rotation: rest above the grasp, close, turn and lower (rest), open, retreat.
    let rotate = phases(Task::RotateBlockLeft(reinbot_sim::BlockId::Pink));
    assert_eq!(
        rotate,
        vec![
            Phase::PreGrasp,
            Phase::Grasp,
            Phase::Manipulate,
            Phase::Release,
            Phase::End
        ]
    );
    // A push rests before and after pushing: both are sub-goals.
    let push = phases(Task::PushBlockRight(reinbot_sim::BlockId::Red));
    for p in [Phase::PreGrasp, Phase::Manipulate, Phase::End] {
        assert!(push.contains(&p), "{p:?} missing from {push:?}");
    }
}

#[test]
fn an_expert_refuses_a_task_whose_precondition_fails() {
    let mut env = Env::new(SimConfig::default()).unwrap();
    prepare(&mut env, Task::OpenDrawer, 0).unwrap();
    let err = run_expert(
        &mut env,
        Task::CloseDrawer,
        ExpertStyle::clean(),
        0,
        240,
        false,
        |_, _| {},
    )
    .unwrap_err();
    assert!(err.to_string().contains("close_drawer"), "{err}");
}

#[test]
fn every_scripted_failure_mode_fails_almost_every_task() {
    use reinbot_core::FailureMode;
    use reinbot_sim::run_failure;
    let mut env = Env::new(SimConfig::default()).unwrap();
    for &mode in FailureMode::ALL {
        let (mut runs, mut successes) = (0, 0);
        for task in Task::all() {
            let mut task_successes = 0;
            for seed in 0..6u64 {
                prepare(&mut env, task, 1000 + seed).unwrap();
                let ep = run_failure(
                    &mut env,
                    task,
                    mode,
                    ExpertStyle::clean(),
                    seed,
                    240,
                    |_, _| {},
                )
                .unwrap();
                assert!(ep.steps > 10, "{mode} {}: {} steps", task.name(), ep.steps);
                task_successes += ep.success as usize;
                runs += 1;
            }
            eprintln!("{mode:8} {:32} {task_successes}/6 succeed", task.name());
            successes += task_successes;
        }
        // A script may succeed by chance (a miss that still knocks a block over the line),
        // but a mode that fails only sometimes is noise, not a systematic failure.
        let rate = successes as f64 / runs as f64;
        assert!(rate <= 0.05, "{mode}: {successes}/{runs} succeed");
    }
}

#[test]
fn a_failure_script_starts_like_the_expert_and_then_departs() {
    use reinbot_core::FailureMode;
    use reinbot_sim::run_failure;
    let task = Task::OpenDrawer;
    let record = |mode: Option<FailureMode>| {
        let mut env = Env::new(SimConfig::default()).unwrap();
        prepare(&mut env, task, 7).unwrap();
        let mut actions = Vec::new();
        let push = |_: &mut Env, a: &[f32; 5]| actions.push(*a);
        match mode {
            None => run_expert(&mut env, task, ExpertStyle::clean(), 3, 240, false, push),
            Some(m) => run_failure(&mut env, task, m, ExpertStyle::clean(), 3, 240, push),
        }
        .unwrap();
        actions
    };
    let expert = record(None);
    for mode in [FailureMode::Stall, FailureMode::Miss] {
        let failing = record(Some(mode));
        // The same approach from the same start, then a different motion.
        assert_eq!(failing[..5], expert[..5], "{mode}");
        assert_ne!(failing, expert, "{mode}");
    }
    // The sibling (close the drawer) heads elsewhere from the first step of the motion.
    let sibling = record(Some(FailureMode::Sibling));
    assert_ne!(sibling[..20], expert[..20]);
}

#[test]
fn a_block_lifted_from_the_cabinet_or_the_drawer_starts_there_and_is_no_table_lift() {
    use reinbot_sim::{BlockId, ChainSampler, Place};
    for (task, place) in [
        (Task::LiftBlockSlider(BlockId::Blue), Place::Shelf),
        (Task::LiftBlockDrawer(BlockId::Pink), Place::Drawer),
    ] {
        for seed in 0..3 {
            let mut env = Env::new(SimConfig::default()).unwrap();
            prepare(&mut env, task, seed).unwrap();
            let start = env.state();
            let b = task.block().unwrap();
            assert_eq!(start.symbolic().blocks[b.index()], place, "{}", task.name());
            let ep = run_expert(
                &mut env,
                task,
                ExpertStyle::clean(),
                seed,
                240,
                true,
                |_, _| {},
            )
            .unwrap();
            assert!(ep.success, "{} seed {seed}", task.name());
            let now = env.state();
            assert!(!Task::LiftBlockTable(b).success(&start, &now));
            assert_eq!(now.grasped, Some(b));
        }
    }
    // The default chains draw them once a block has been put away earlier in the chain.
    let sampler = ChainSampler::new(0, 0);
    let names: Vec<String> = (0..300)
        .flat_map(|i| sampler.chain(i).tasks)
        .map(|t| t.name())
        .collect();
    for kind in ["_block_slider", "_block_drawer"] {
        assert!(
            names.iter().any(|n| n.ends_with(kind)),
            "no lift{kind} in 300 chains"
        );
    }
}

/// A demo with detours backs away before some moves and returns: from the same start and style
/// it runs longer, still succeeds, and at probability 0 it is the expert's demo, step for step.
#[test]
fn detours_lengthen_a_demo_that_still_succeeds_and_at_probability_zero_are_the_expert() {
    use reinbot_sim::{Detours, run_detours};
    let record = |detours: Option<Detours>, seed: u64| {
        let mut env = Env::new(SimConfig::default()).unwrap();
        prepare(&mut env, Task::OpenDrawer, seed).unwrap();
        let mut actions = Vec::new();
        let style = ExpertStyle::clean();
        let out = match detours {
            Some(d) => run_detours(&mut env, Task::OpenDrawer, d, style, seed, 400, |_, a| {
                actions.push(*a)
            }),
            None => run_expert(
                &mut env,
                Task::OpenDrawer,
                style,
                seed,
                400,
                false,
                |_, a| actions.push(*a),
            ),
        }
        .unwrap();
        (out, actions)
    };
    let never = Detours {
        probability: 0.0,
        length: 0.06,
    };
    let always = Detours {
        probability: 1.0,
        length: 0.06,
    };
    let mut longer = 0;
    for seed in 0..8 {
        let (expert, expert_actions) = record(None, seed);
        assert_eq!(record(Some(never), seed).1, expert_actions, "seed {seed}");
        let (detoured, detour_actions) = record(Some(always), seed);
        assert!(expert.success && detoured.success, "seed {seed}");
        longer += usize::from(detour_actions.len() > expert_actions.len() + 10);
        // Detours add no sub-goals: the same phases are recorded.
        let phases = |o: &reinbot_sim::ExpertEpisode| -> Vec<Phase> {
            o.boundaries.iter().map(|b| b.phase).collect()
        };
        assert_eq!(phases(&detoured), phases(&expert), "seed {seed}");
    }
    assert_eq!(longer, 8);
    let bad = Detours {
        probability: 1.5,
        length: 0.06,
    };
    let e = bad.validate("detours").unwrap_err();
    assert!(
        e.contains("`detours.probability`") && e.contains("[0, 1]"),
        "{e}"
    );
}

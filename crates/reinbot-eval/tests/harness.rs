//! Harness sanity: the scripted expert, run as a policy through the same harness, completes
//! nearly every chain; a randomly initialised network completes almost nothing.

use burn::prelude::*;
use reinbot_eval::{ChunkExecution, EvalConfig, ExpertPolicy, NetworkPolicy, evaluate};
use reinbot_model::ModelConfig;
use reinbot_sim::Task;
use reinbot_sim::config::SimConfig;

#[test]
fn the_expert_through_the_harness_scores_at_least_4_5() {
    let cfg = EvalConfig {
        chains: 12,
        envs: 6,
        seed: 1,
        ..Default::default()
    };
    let mut policy = ExpertPolicy::new(cfg.envs);
    let r = evaluate(&mut policy, "expert", &SimConfig::default(), &cfg).unwrap();
    assert_eq!(r.chains, 12);
    assert!(
        r.avg_seq_len >= 4.5,
        "expert average length {}",
        r.avg_seq_len
    );
    assert!(
        r.chain_sr.windows(2).all(|w| w[0] >= w[1]),
        "{:?}",
        r.chain_sr
    );
    assert!(
        r.avg_seq_len_interval[0] <= r.avg_seq_len && r.avg_seq_len <= r.avg_seq_len_interval[1]
    );
    // Same seed, same chains, same result.
    let mut again = ExpertPolicy::new(cfg.envs);
    let r2 = evaluate(&mut again, "expert", &SimConfig::default(), &cfg).unwrap();
    assert_eq!(r.chain_sr, r2.chain_sr);
}

#[test]
fn chains_run_in_the_scene_asked_for() {
    let cfg = EvalConfig {
        chains: 8,
        envs: 4,
        seed: 2,
        scene: reinbot_core::SceneName::D,
        ..Default::default()
    };
    let mut policy = ExpertPolicy::new(cfg.envs);
    let r = evaluate(&mut policy, "expert", &SimConfig::default(), &cfg).unwrap();
    assert_eq!(r.scene, reinbot_core::SceneName::D);
    assert!(r.avg_seq_len >= 4.5, "expert in scene D: {}", r.avg_seq_len);
    assert!(reinbot_eval::table(&[r]).contains("| expert | D |"));
}

#[test]
fn a_random_network_scores_about_zero() {
    let model = ModelConfig::for_preset(reinbot_model::Preset::Tiny);
    let device = Device::flex();
    device.seed(4);
    let net = model.init(&device).unwrap();
    let processor = model.identity_processor();
    let cfg = EvalConfig {
        chains: 4,
        envs: 4,
        ep_len: 60,
        ..Default::default()
    };
    let mut policy = NetworkPolicy::new(net, processor, cfg.envs, ChunkExecution::First, device);
    let r = evaluate(&mut policy, "random", &SimConfig::default(), &cfg).unwrap();
    assert!(
        r.avg_seq_len <= 0.5,
        "a random network reached {}",
        r.avg_seq_len
    );
    // It did act: one RTG prediction per step of every environment.
    assert_eq!(r.predicted_rtg.len() as u64, r.env_steps);
}

#[test]
fn chains_can_be_drawn_from_a_task_subset_and_shortened() {
    let cfg = EvalConfig {
        chains: 6,
        envs: 6,
        seed: 2,
        tasks: vec![Task::TurnOnLed, Task::TurnOffLed],
        chain_len: 1,
        ..Default::default()
    };
    let r = evaluate(
        &mut ExpertPolicy::new(6),
        "expert",
        &SimConfig::default(),
        &cfg,
    )
    .unwrap();
    assert!(
        r.per_task
            .keys()
            .all(|t| cfg.tasks.contains(&t.parse().unwrap())),
        "{:?}",
        r.per_task
    );
    assert_eq!(r.per_task.values().map(|v| v.0).sum::<usize>(), 6);
    assert_eq!(r.tasks, cfg.tasks);
    // Two task categories cannot make CALVIN's chains of five: a clear error.
    let five = EvalConfig {
        chain_len: 5,
        ..cfg.clone()
    };
    let err = evaluate(
        &mut ExpertPolicy::new(6),
        "expert",
        &SimConfig::default(),
        &five,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("turn_on_led"), "{err}");
}

#[test]
fn pooling_seeds_averages_over_every_chain() {
    use reinbot_eval::{EvalResults, chain_lengths, pool_seeds};
    let result = |seed, chains, chain_sr: Vec<f64>| {
        let lengths_sum: f64 = chain_sr.iter().sum::<f64>();
        EvalResults {
            policy: "p".into(),
            suite: reinbot_eval::Suite::Standard,
            scene: reinbot_core::SceneName::A,
            seed,
            chains,
            tasks: Vec::new(),
            avg_seq_len: lengths_sum,
            chain_sr,
            avg_seq_len_interval: [0.0, 0.0],
            per_task: [("open_drawer".to_string(), (chains, chains / 2, 0.5))].into(),
            env_steps: 10,
            seconds: 1.0,
            env_steps_per_s: 10.0,
            predicted_rtg: Vec::new(),
        }
    };
    // Four chains: two of length 0, one of 1, one of 2.
    let a = result(0, 4, vec![0.5, 0.25, 0.0, 0.0, 0.0]);
    let mut lengths = chain_lengths(&a);
    lengths.sort_by(f64::total_cmp);
    assert_eq!(lengths, [0.0, 0.0, 1.0, 2.0]);
    // Twelve chains, all of length 5.
    let b = result(1, 12, vec![1.0; 5]);
    let pooled = pool_seeds(&[a, b]).unwrap();
    assert_eq!(pooled.chains, 16);
    assert!((pooled.avg_seq_len - (3.0 + 60.0) / 16.0).abs() < 1e-9);
    assert!((pooled.chain_sr[0] - 14.0 / 16.0).abs() < 1e-9);
    assert_eq!(pooled.per_task["open_drawer"].0, 16);
    let [lo, hi] = pooled.avg_seq_len_interval;
    assert!(
        lo < pooled.avg_seq_len && pooled.avg_seq_len < hi,
        "{lo} {hi}"
    );
    assert!(pool_seeds(&[]).is_none());
}

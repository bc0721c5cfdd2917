//! Rollouts of a policy recorded as a dataset: every subtask an episode whose success flag is
//! what the task's oracle says about the recorded actions.

use reinbot_core::{SceneName, Source};
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_eval::rollouts::rollout_chain_seed;
use reinbot_eval::{ExpertPolicy, RolloutConfig, collect_rollouts};
use reinbot_sim::chain::ChainSampler;
use reinbot_sim::config::SimConfig;
use reinbot_sim::env::Env;
use reinbot_sim::tasks::Task;

fn actions(ds: &LeRobotDataset, i: usize) -> Vec<[f32; 5]> {
    let ep = ds.read_episode(i).unwrap();
    let col = &ep.columns["action"];
    (0..ep.len())
        .map(|t| col.row(t).try_into().unwrap())
        .collect()
}

#[test]
fn rollout_episodes_replay_to_the_success_flags_they_carry() {
    let tasks = reinbot_sim::tasks::ARTICULATED.to_vec();
    let cfg = RolloutConfig {
        chains: 4,
        noise_levels: vec![0.6],
        scene: SceneName::D,
        seed: 3,
        tasks: tasks.clone(),
        ep_len: 120,
        // One environment: chains run one after another, so their episodes come in order.
        envs: 1,
        progress: false,
        video: None,
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rollouts");
    let sim = SimConfig::default();
    let mut policy = ExpertPolicy::new(1);
    let summary = collect_rollouts(&mut policy, "expert", &sim, &cfg, &out, false).unwrap();
    let ds = LeRobotDataset::open(&out).unwrap();
    assert_eq!(summary.written.episodes, ds.num_episodes());
    let flags: Vec<bool> = (0..ds.num_episodes())
        .map(|i| ds.episode_meta(i).success)
        .collect();
    assert!(flags.contains(&true) && flags.contains(&false), "{flags:?}");

    // Replay each chain's recorded actions from its start in scene D: the oracle must agree
    // with every stored flag.
    let sampler = ChainSampler::with_tasks(rollout_chain_seed(cfg.seed, 0), 0, &tasks, 5)
        .unwrap()
        .in_scene(SceneName::D);
    let mut env = Env::new(SimConfig {
        scene: SceneName::D,
        ..sim
    })
    .unwrap();
    let mut next = 0;
    for c in 0..cfg.chains as u64 {
        let chain = sampler.chain(c);
        env.reset_to(&chain.initial);
        for task in chain.tasks {
            let meta = ds.episode_meta(next);
            assert_eq!(meta.source, Source::Rollout);
            assert_eq!(meta.scene, SceneName::D);
            assert_eq!(meta.sim_task, task.name(), "chain {c}");
            assert_eq!(
                ds.episodes()[next].tasks.first().map(String::as_str),
                Some("")
            );
            let start = env.state();
            for a in actions(&ds, next) {
                env.step(&a).unwrap();
            }
            let replayed = Task::from_name(&meta.sim_task)
                .unwrap()
                .success(&start, &env.state());
            assert_eq!(replayed, meta.success, "chain {c}, episode {next}");
            next += 1;
            if !meta.success {
                break;
            }
        }
    }
    assert_eq!(next, ds.num_episodes());
}

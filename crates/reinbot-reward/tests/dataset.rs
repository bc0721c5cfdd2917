//! The reward pass over a dataset: columns, idempotence, failures that leave data intact, and
//! returns that tell expert from noisy from failed data.

use std::collections::BTreeMap;

use reinbot_data::collect::{BuiltInRecipe, Recipe, collect};
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_data::{Column, Source};
use reinbot_reward::dataset::{COMPONENTS, RTG, SUBGOAL_INDEX, reward_dataset, summarise};
use reinbot_reward::reward::RewardConfig;
use reinbot_sim::{BlockId, Task};

fn mixed(dir: &std::path::Path) -> std::path::PathBuf {
    let mut r = Recipe::built_in(BuiltInRecipe::Tiny);
    r.sim.static_camera = [48, 48];
    r.sim.gripper_camera = [32, 32];
    r.tasks = vec![
        Task::OpenDrawer,
        Task::LiftBlockTable(BlockId::Red),
        Task::TurnOnLed,
        Task::PushBlockLeft(BlockId::Blue),
    ];
    r.expert_per_task = 3;
    r.noisy_per_task = 3;
    r.noise_levels = vec![0.2, 0.9];
    r.play_chains = 1;
    let out = dir.join("mixed");
    collect(&r, &out, 0, false, &|_, _| {}).unwrap();
    out
}

fn tree_bytes(root: &std::path::Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(root).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

#[test]
fn the_reward_pass_adds_columns_once_and_returns_order_expert_noisy_failed() {
    let tmp = tempfile::tempdir().unwrap();
    let root = mixed(tmp.path());
    let cfg = RewardConfig::default();
    let s = reward_dataset(&root, &cfg, false, 0, &|_, _| {}).unwrap();
    assert!(s.computed && s.frames > 0);
    let ds = LeRobotDataset::open(&root).unwrap();
    let ep = ds.read_episode(0).unwrap();
    assert_eq!(ep.columns[COMPONENTS].dim(), 4);
    assert_eq!(ep.columns[RTG].dim(), 5);
    let Column::I64(seg) = &ep.columns[SUBGOAL_INDEX] else {
        panic!("sub-goal index is int64")
    };
    assert_eq!(seg[0], 1);
    assert!(seg.windows(2).all(|w| w[1] >= w[0]));
    // RTG decreases by the reward of each step: g_t - g_{t+1} = r_t.
    let rtg = &ep.columns[RTG];
    let reward = &ep.columns["next.reward"];
    for t in 0..ep.len() - 1 {
        assert!((rtg.row(t)[0] - rtg.row(t + 1)[0] - reward.row(t)[0]).abs() < 1e-3);
    }
    // Idempotent: a second run with the same config changes nothing.
    let before = tree_bytes(&root);
    assert!(
        !reward_dataset(&root, &cfg, false, 0, &|_, _| {})
            .unwrap()
            .computed
    );
    assert_eq!(before, tree_bytes(&root));
    // --force recomputes to the same values.
    assert!(
        reward_dataset(&root, &cfg, true, 1, &|_, _| {})
            .unwrap()
            .computed
    );
    assert_eq!(
        LeRobotDataset::open(&root)
            .unwrap()
            .read_episode(0)
            .unwrap(),
        ep
    );

    // Mean return per task: expert > noisy > failed wherever both are present.
    let summary = summarise(&root).unwrap();
    let mut compared = 0;
    for (task, by_src) in &summary.by_task {
        let mean = |s: &str| by_src.get(s).map(|x| x.mean);
        for (hi, lo) in [
            ("expert", "noisy"),
            ("noisy", "failed"),
            ("expert", "failed"),
        ] {
            if let (Some(a), Some(b)) = (mean(hi), mean(lo)) {
                assert!(a > b, "{task}: {hi} {a:.3} should beat {lo} {b:.3}");
                compared += 1;
            }
        }
    }
    assert!(
        compared >= 4,
        "too few comparisons: {:?}",
        summary.by_task.keys()
    );
    let dense = &summary.by_source["dense"];
    assert!(dense["expert"].mean > dense["failed"].mean);
    let _ = Source::Play;
}

#[test]
fn a_state_only_dataset_gets_proprio_rewards_and_one_without_proprio_is_refused_intact() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("ds");
    let names = serde_json::json!(["hand_x", "hand_y", "hand_z", "gripper_open"]);
    let opts = reinbot_data::lerobot::WriterOptions {
        feature_names: [("action".to_string(), names.clone())].into(),
        ..Default::default()
    };
    let mut w = reinbot_data::DatasetWriter::create(&root, opts).unwrap();
    let mut ep = reinbot_data::Episode::new("x", Default::default());
    ep.meta.success = true;
    // The arm moves for 10 steps, stops for 10 (a sub-goal), moves again.
    let states: Vec<f32> = (0..30)
        .flat_map(|t| {
            let x = match t {
                0..10 => t as f32 * 0.1,
                10..20 => 1.0,
                _ => 1.0 + (t - 19) as f32 * 0.1,
            };
            let mut row = vec![0.0f32; 12];
            row[7] = x;
            row
        })
        .collect();
    ep.columns.insert(
        "observation.state".into(),
        Column::F32 {
            dim: 12,
            values: states,
        },
    );
    ep.columns.insert(
        "action".into(),
        Column::F32 {
            dim: 4,
            values: vec![0.0; 120],
        },
    );
    w.add(&ep).unwrap();
    w.finish().unwrap();
    reward_dataset(&root, &RewardConfig::default(), false, 0, &|_, _| {}).unwrap();
    let ds = LeRobotDataset::open(&root).unwrap();
    let action = ds.features().iter().find(|(k, _)| k == "action").unwrap();
    assert_eq!(
        action.1.names, names,
        "the rewrite keeps the dimensions' names"
    );
    let ep = ds.read_episode(0).unwrap();
    let (dim, c) = ep.f32(COMPONENTS).unwrap();
    assert_eq!(dim, 4);
    let r1: Vec<f32> = c.chunks(4).map(|r| r[0]).collect();
    // Without cameras r1 is the proprio similarity alone: in (0, 1], 1 at each sub-goal.
    assert!(r1.iter().all(|x| *x > 0.0 && *x <= 1.0), "{r1:?}");
    assert!(r1.iter().any(|x| *x < 0.99), "{r1:?}");
    let Some(Column::I64(segment)) = ep.columns.get(SUBGOAL_INDEX) else {
        panic!("no {SUBGOAL_INDEX} column");
    };
    assert!(
        segment.iter().max() >= Some(&2),
        "the stop splits the episode: {segment:?}"
    );

    let root2 = tmp.path().join("ds2");
    let mut w = reinbot_data::DatasetWriter::create(&root2, Default::default()).unwrap();
    let mut ep = reinbot_data::Episode::new("x", Default::default());
    ep.columns.insert(
        "action".into(),
        Column::F32 {
            dim: 5,
            values: vec![0.0; 15],
        },
    );
    ep.images.insert(
        "observation.images.static".into(),
        vec![reinbot_core::Image::new(8, 8); 3],
    );
    w.add(&ep).unwrap();
    w.finish().unwrap();
    let before = tree_bytes(&root2);
    let err = reward_dataset(&root2, &RewardConfig::default(), false, 0, &|_, _| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("observation.state"), "{err}");
    assert_eq!(before, tree_bytes(&root2), "nothing written");
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        2,
        "no temporary left behind"
    );
}

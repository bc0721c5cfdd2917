//! The return-ranking measurement runs end to end: episodes of every quality level are
//! collected, rewarded and ranked per task.

use reinbot_core::RewardMode;
use reinbot_reward::reward::RewardConfig;
use reinbot_study::returns::rank_returns;

#[test]
fn each_task_is_ranked_and_the_sparse_return_pays_failures_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let tasks = vec!["turn_off_led".to_string()];
    let sparse = rank_returns(
        &tasks,
        3,
        0,
        &RewardConfig::default(),
        RewardMode::Sparse,
        &tmp.path().join("data"),
    )
    .unwrap();
    let r = &sparse[0];
    eprintln!("{r:?}");
    assert_eq!(r.task, "turn_off_led");
    assert!(
        r.episodes >= 12,
        "expert, three noise levels and failures: {}",
        r.episodes
    );
    assert!((-1.0..=1.0).contains(&r.spearman_start));
    assert_eq!(r.mean_start.len(), 5);
    if r.failed > 0 {
        assert_eq!(r.mean_start[4], 0.0, "a failure earns no sparse return");
        assert!(r.spearman_start > 0.0, "successes rank above failures");
    }
}

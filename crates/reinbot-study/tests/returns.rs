//! The return-ranking measurement runs end to end: episodes of every quality level are
//! collected, rewarded and ranked per task.

use reinbot_core::RewardMode;
use reinbot_reward::reward::RewardConfig;
use reinbot_study::returns::rank_returns;

/// Dense, full returns under `cfg` ranked on three articulated tasks, 3 episodes per quality
/// level, seed 0.
fn rank_three_tasks(cfg: &RewardConfig) -> Vec<reinbot_study::returns::TaskRanking> {
    let tmp = tempfile::tempdir().unwrap();
    use reinbot_sim::Task::{MoveSliderLeft, OpenDrawer, TurnOffLed};
    let tasks = [OpenDrawer, MoveSliderLeft, TurnOffLed];
    rank_returns(
        &tasks,
        3,
        true,
        0,
        cfg,
        RewardMode::DenseFull,
        &tmp.path().join("data"),
    )
    .unwrap()
}

/// The reward config the repository ships as `configs/{file}`.
fn shipped_config(file: &str) -> RewardConfig {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../configs")
        .join(file);
    toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The config file the repository ships under `configs/` is the preset it says it is.
fn assert_ships_preset(file: &str, preset: &RewardConfig) {
    assert_eq!(
        &shipped_config(file),
        preset,
        "configs/{file} is the preset"
    );
}

#[test]
fn each_task_is_ranked_and_the_sparse_return_pays_failures_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let tasks = [reinbot_sim::Task::TurnOffLed];
    let sparse = rank_returns(
        &tasks,
        3,
        true,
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

/// Within every task the `ranked` dense return orders clean expert > noise 0.05 > 0.1 > 0.15 >
/// failed with Spearman ρ ≥ 0.8, at the first step and at matched task progress (the first
/// recorded sub-goal). The paper's weights and per-step smoothness fail it (noisier demos earn
/// more: ρ −0.28 on open_drawer), so this can only pass with a return that ranks.
#[test]
fn the_ranked_dense_return_orders_behaviour_quality_within_each_task() {
    let table = rank_three_tasks(&RewardConfig::ranked());
    assert_ships_preset("reward_ranked.toml", &RewardConfig::ranked());
    for r in &table {
        eprintln!(
            "{}: ρ start {:.2}, ρ progress {:.2}, mean RTG₀ {:?}",
            r.task, r.spearman_start, r.spearman_progress, r.mean_start
        );
        assert!(r.episodes >= 12, "{}: {} episodes", r.task, r.episodes);
        assert!(r.spearman_start >= 0.8, "{}: {}", r.task, r.spearman_start);
        assert!(
            r.spearman_progress >= 0.8,
            "{}: {}",
            r.task,
            r.spearman_progress
        );
        // Its return-to-go is more than a countdown (R² on the share of the episode left
        // 0.61 / 0.64 / 0.19 here; the paper's weights: 0.98 / 0.98 / 0.85, the test below).
        assert!(r.time_r2 <= 0.75, "{}: R² on time {:.2}", r.task, r.time_r2);
    }
}

/// `untimed` pays completion on a success's last steps only, so its return-to-go is no
/// countdown (R² on the share of the episode left ≤ 0.2, where `ranked`'s reaches 0.64 on these
/// tasks) and still ranks behaviour (ρ ≥ 0.7); with completion paid that way at `ranked`'s
/// weight 1.0 the dense terms drown it (ρ 0.26 … 0.60 on the eight articulated tasks).
#[test]
fn the_untimed_dense_return_ranks_behaviour_without_counting_down() {
    let untimed = RewardConfig::preset(reinbot_core::RewardPreset::Untimed);
    let table = rank_three_tasks(&untimed);
    for r in &table {
        eprintln!(
            "{}: ρ start {:.2}, R² on time {:.2}, mean RTG₀ {:?}",
            r.task, r.spearman_start, r.time_r2, r.mean_start
        );
        assert!(
            r.spearman_start >= 0.7,
            "{}: ρ {:.2}",
            r.task,
            r.spearman_start
        );
        assert!(r.time_r2 <= 0.2, "{}: R² on time {:.2}", r.task, r.time_r2);
    }
    assert_ships_preset("reward_untimed.toml", &untimed);
}

/// `configs/reward_discounted.toml` is the `discounted` preset, which the detours study and
/// advantage weighting use (its behaviour: the reward crate's detour test).
#[test]
fn the_discounted_preset_ships_as_its_config_file() {
    let discounted = RewardConfig::preset(reinbot_core::RewardPreset::Discounted);
    assert_eq!(
        (discounted.discount, discounted.length_normalize),
        (0.97, 0.0)
    );
    assert_ships_preset("reward_discounted.toml", &discounted);
}

/// Sub-goals from the nearest clean demo of the task (`subgoal_source = "reference"`) cannot be
/// earned by a failure: under the paper's weights, where an episode's own sub-goals let noisy
/// demos out-earn the expert (ρ 0.15 / 0.27 / 0.40 on these tasks, seed 0), the same return
/// with reference sub-goals ranks quality (0.87 / 0.95 / 0.71); every successful episode gets
/// through all of its reference's keyframes, the failures (stall, miss, sibling, noise 0.5)
/// through about half.
#[test]
fn reference_subgoals_are_not_earned_by_failures_and_make_the_papers_return_rank() {
    let reference = RewardConfig {
        subgoal_source: reinbot_core::SubgoalSource::Reference,
        ..RewardConfig::default()
    };
    let own = rank_three_tasks(&RewardConfig::default());
    let with_reference = rank_three_tasks(&reference);
    for (o, r) in own.iter().zip(&with_reference) {
        eprintln!(
            "{}: ρ start own {:.2}, reference {:.2}; progress at the end {:?}",
            r.task, o.spearman_start, r.spearman_start, r.mean_progress
        );
        assert!(r.failed > 0, "{}: no failure drawn", r.task);
        // Under the paper's weights the return-to-go mostly counts down with time.
        assert!(o.time_r2 >= 0.8, "{}: R² on time {:.2}", o.task, o.time_r2);
        assert!(
            r.spearman_start >= 0.6 && r.spearman_start >= o.spearman_start + 0.25,
            "{}: ρ {:.2} with reference sub-goals, {:.2} with its own",
            r.task,
            r.spearman_start,
            o.spearman_start
        );
        assert!(
            r.mean_progress[..4].iter().all(|p| *p >= 0.95),
            "{}: every success reaches its reference's keyframes: {:?}",
            r.task,
            r.mean_progress
        );
        assert!(
            r.mean_progress[4] <= 0.75,
            "{}: failures do not: {:?}",
            r.task,
            r.mean_progress
        );
    }
    assert_ships_preset(
        "reward_reference.toml",
        &RewardConfig::preset(reinbot_core::RewardPreset::Reference),
    );
}

/// The reward study's controls (docs/DESIGN.md §2) read `configs/reward_ranked_over12.toml` and
/// `configs/reward_ranked_completion5.toml` as `ranked` rescaled; a drifted file would make their
/// rows measure something else.
#[test]
fn the_rescaled_experiment_configs_are_ranked_rescaled() {
    let ranked = RewardConfig::ranked();
    let over12 = RewardConfig {
        weights: ranked.weights.map(|w| w / 12.0),
        ..ranked.clone()
    };
    let shipped = shipped_config("reward_ranked_over12.toml");
    for (got, want) in shipped.weights.iter().zip(over12.weights) {
        assert!((got - want).abs() <= 1e-6 * want.abs(), "{got} vs {want}");
    }
    assert_eq!(
        RewardConfig {
            weights: over12.weights,
            ..shipped
        },
        over12,
        "only the weights differ from ranked"
    );
    let mut completion5 = ranked.clone();
    completion5.weights[3] = 5.0;
    assert_ships_preset("reward_ranked_completion5.toml", &completion5);
}

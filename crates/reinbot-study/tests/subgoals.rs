//! The sub-goal detector against the phase boundaries the simulator's experts record: ARM's
//! rule on clean demonstrations, and the noise-robust rule under action noise.

use reinbot_reward::subgoal::SubgoalConfig;
use reinbot_study::subgoals::score_subgoals;

#[test]
fn clean_demonstrations_keep_90_percent_of_their_phase_boundaries() {
    let s = &score_subgoals(&SubgoalConfig::default(), &[0.0], 4, 0.5, 2, 0).unwrap()[0];
    eprintln!("{s:?}");
    assert_eq!(s.episodes, reinbot_sim::Task::all().len() * 4);
    assert!(s.recall >= 0.9, "recall {:.3}", s.recall);
    assert!(s.precision >= 0.75, "precision {:.3}", s.precision);
}

#[test]
fn under_action_noise_the_robust_rule_finds_what_arms_rule_loses() {
    let noise = [0.1];
    let arm = &score_subgoals(&SubgoalConfig::default(), &noise, 2, 0.5, 2, 0).unwrap()[0];
    let robust = &score_subgoals(&SubgoalConfig::noise_robust(), &noise, 2, 0.5, 2, 0).unwrap()[0];
    eprintln!("ARM {arm:?}\nrobust {robust:?}");
    assert!(
        arm.recall < 0.7,
        "ARM's rule at noise 0.1: recall {:.3}",
        arm.recall
    );
    assert!(
        robust.recall >= 0.8,
        "robust rule: recall {:.3}",
        robust.recall
    );
    assert!(
        robust.precision >= 0.5,
        "robust rule: precision {:.3}",
        robust.precision
    );
}

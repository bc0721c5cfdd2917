//! The sub-goal detector against the phase boundaries the simulator's experts record.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reinbot_reward::subgoal::{SubgoalConfig, detect, precision_recall};
use reinbot_sim::{Env, ExpertStyle, SimConfig, Task, prepare, run_expert};

#[test]
fn default_thresholds_find_90_percent_of_recorded_phase_boundaries_within_2_steps() {
    let cfg = SubgoalConfig::default();
    let sim = SimConfig::default();
    let mut env = Env::new(sim.clone()).unwrap();
    let (mut hits, mut detected, mut recorded) = (0, 0, 0);
    for (k, task) in Task::all().into_iter().enumerate() {
        for e in 0..4u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 * k as u64 + e);
            prepare(&mut env, task, rng.random()).unwrap();
            let style = ExpertStyle::sample(&mut rng, 0.5, 0.0);
            let (mut joints, mut grip) = (Vec::new(), Vec::new());
            let ep = run_expert(
                &mut env,
                task,
                style,
                rng.random(),
                sim.ep_len,
                false,
                |env, a| {
                    let obs = env.observe(false);
                    joints.push(obs.robot_obs[7..11].to_vec());
                    grip.push(a[4]);
                },
            )
            .unwrap();
            let keys = detect(&joints, &grip, sim.control_hz, &cfg);
            let truth: Vec<usize> = ep.boundaries.iter().map(|b| b.step as usize).collect();
            let (h, d, r) = precision_recall(&keys, &truth, 2);
            if std::env::var_os("SHOW").is_some() && h < r {
                eprintln!(
                    "{} truth {truth:?} phases {:?}\n   detected {keys:?}",
                    task.name(),
                    ep.boundaries
                        .iter()
                        .map(|b| format!("{:?}", b.phase))
                        .collect::<Vec<_>>()
                );
            }
            hits += h;
            detected += d;
            recorded += r;
        }
    }
    let (precision, recall) = (hits as f64 / detected as f64, hits as f64 / recorded as f64);
    eprintln!(
        "sub-goal detection: precision {precision:.3}, recall {recall:.3} ({hits} hits, {detected} detected, {recorded} recorded)"
    );
    assert!(recall >= 0.9, "recall {recall:.3}");
    assert!(precision >= 0.75, "precision {precision:.3}");
}

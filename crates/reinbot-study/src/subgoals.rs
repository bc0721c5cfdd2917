//! The sub-goal detector validated against the phase boundaries the simulator's experts
//! record, at each action-noise level a recipe uses.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reinbot_reward::subgoal::{SubgoalConfig, detect, precision_recall};
use reinbot_sim::{Env, ExpertStyle, SimConfig, Task, prepare, run_expert};
use serde::Serialize;

use crate::StudyError;

/// Detection quality at one noise level.
#[derive(Debug, Clone, Serialize)]
pub struct SubgoalScore {
    pub noise: f32,
    pub episodes: usize,
    /// Detected keypoints within `tol` steps of an unmatched recorded boundary.
    pub hits: usize,
    pub detected: usize,
    pub recorded: usize,
    pub precision: f64,
    pub recall: f64,
}

/// Runs `per_task` expert episodes of every task at each noise level (styles of
/// `sloppiness`, seeds from `seed`) and scores `cfg`'s detections within `tol` steps.
pub fn score_subgoals(
    cfg: &SubgoalConfig,
    noise_levels: &[f32],
    per_task: usize,
    sloppiness: f32,
    tol: usize,
    seed: u64,
) -> Result<Vec<SubgoalScore>, StudyError> {
    let sim = SimConfig::default();
    let mut env = Env::new(sim.clone()).map_err(reinbot_eval::EvalError::from)?;
    let [j0, j1] = cfg.joints;
    let mut out = Vec::new();
    for &noise in noise_levels {
        let (mut hits, mut detected, mut recorded, mut episodes) = (0, 0, 0, 0);
        for (k, task) in Task::all().into_iter().enumerate() {
            for e in 0..per_task as u64 {
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (1000 * k as u64 + e));
                if prepare(&mut env, task, rng.random()).is_err() {
                    continue;
                }
                let style = ExpertStyle::sample(&mut rng, sloppiness, noise);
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
                        joints.push(obs.robot_obs[j0..j1].to_vec());
                        grip.push(a[4]);
                    },
                )
                .map_err(reinbot_eval::EvalError::from)?;
                let keys = detect(&joints, &grip, sim.control_hz, cfg);
                let truth: Vec<usize> = ep.boundaries.iter().map(|b| b.step as usize).collect();
                let (h, d, r) = precision_recall(&keys, &truth, tol);
                hits += h;
                detected += d;
                recorded += r;
                episodes += 1;
            }
        }
        out.push(SubgoalScore {
            noise,
            episodes,
            hits,
            detected,
            recorded,
            precision: hits as f64 / detected.max(1) as f64,
            recall: hits as f64 / recorded.max(1) as f64,
        });
    }
    Ok(out)
}

//! Sub-goal (critical state) detection, the ARM / PerAct keyframe heuristic (docs/DESIGN.md §2):
//! a step is critical when the gripper opens or closes, or when the arm comes to rest (all
//! joint velocities ≈ 0, gripper steady around it, and no stop found in the last
//! `stop_buffer` steps); the last step always is; keypoints closer than `min_gap` merge.

use serde::{Deserialize, Serialize};

/// Where the gripper command is read from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GripperSignal {
    /// Component `index` of the action (reinbot-sim: 4; CALVIN rel_actions: 6).
    Action(usize),
    /// Component `index` of the state (e.g. the last gripper action in CALVIN's robot_obs: 14).
    State(usize),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SubgoalConfig {
    /// State components that are joint positions (reinbot-sim: 7..11; CALVIN: 7..14).
    pub joints: [usize; 2],
    pub gripper: GripperSignal,
    /// A joint counts as still below this speed (units per second; ARM: 0.1 rad/s).
    pub vel_eps: f32,
    /// Steps after a detected stop during which no new stop is detected (ARM: 4).
    pub stop_buffer: usize,
    /// Keypoints closer than this many steps merge into the later one (**ours**).
    pub min_gap: usize,
    /// **Ours**, for noisy data: where the trajectory's noise floor (below) exceeds `vel_eps`,
    /// joint velocities are averaged over `vel_window` steps on each side (0, or a clean
    /// trajectory: ARM's per-step differences).
    pub vel_window: usize,
    /// **Ours**: a joint also counts as still while its averaged speed stays within this many
    /// standard deviations of the trajectory's own noise floor (estimated from the spread of
    /// its second differences; ≈ 0 for a clean trajectory). 0: `vel_eps` alone.
    pub noise_sigmas: f32,
    /// **Ours**: a gripper change counts once the new state has held this many steps, so a
    /// noisy command that flickers is not a sub-goal each time (1: every change).
    pub gripper_debounce: usize,
    /// A gripper value above this is one state (open or closed), below it the other: the
    /// midpoint of the embodiment's closed and open values (0 for ±1 commands).
    pub gripper_threshold: f32,
}

impl SubgoalConfig {
    /// **Ours**, for data under action noise: velocities averaged over 3 steps each side,
    /// stillness thresholds raised by 3 σ of the trajectory's noise floor, gripper changes
    /// held 2 steps, 8 steps between stops. Against the simulator's recorded phase boundaries
    /// (`reinbot-lab bench subgoals --per-task 3`, sloppiness 0.5, ±2 steps) it finds 93% / 90% /
    /// 82% of them at noise 0.05 / 0.1 / 0.15 where the default (ARM's rule) finds 62% / 54%
    /// / 53%, at a lower precision (76% / 69% / 57% against 74% / 92% / 99%).
    pub fn noise_robust() -> Self {
        Self {
            vel_window: 3,
            noise_sigmas: 3.0,
            gripper_debounce: 2,
            stop_buffer: 8,
            ..Self::default()
        }
    }
}

impl Default for SubgoalConfig {
    fn default() -> Self {
        Self {
            joints: [7, 11],
            gripper: GripperSignal::Action(4),
            vel_eps: 0.02,
            stop_buffer: 4,
            min_gap: 2,
            vel_window: 0,
            noise_sigmas: 0.0,
            gripper_debounce: 1,
            gripper_threshold: 0.0,
        }
    }
}

/// Joint velocities by forward differences, `(q[t+1] - q[t]) * fps`, zero at the last step.
pub fn joint_velocities(joints: &[Vec<f32>], fps: f32) -> Vec<Vec<f32>> {
    (0..joints.len())
        .map(|t| match joints.get(t + 1) {
            Some(next) => next
                .iter()
                .zip(&joints[t])
                .map(|(a, b)| (a - b) * fps)
                .collect(),
            None => vec![0.0; joints[t].len()],
        })
        .collect()
}

/// Velocities averaged over `w` steps on each side, `(q[t+w] - q[t-w]) / (2w) * fps`, the
/// window cut at the ends; `w = 0` is [`joint_velocities`].
pub fn smoothed_velocities(joints: &[Vec<f32>], fps: f32, w: usize) -> Vec<Vec<f32>> {
    if w == 0 {
        return joint_velocities(joints, fps);
    }
    let n = joints.len();
    (0..n)
        .map(|t| {
            let (a, b) = (t.saturating_sub(w), (t + w).min(n - 1));
            let span = (b - a).max(1) as f32;
            joints[b]
                .iter()
                .zip(&joints[a])
                .map(|(q1, q0)| (q1 - q0) / span * fps)
                .collect()
        })
        .collect()
}

/// Per joint, the standard deviation of the per-step increments' noise, from the median
/// absolute deviation of the second differences (robust to the motion itself, which changes
/// slowly): σ̂ = 1.4826 · MAD(Δ²q) / √2.
pub fn increment_noise(joints: &[Vec<f32>]) -> Vec<f32> {
    let dims = joints.first().map_or(0, |j| j.len());
    (0..dims)
        .map(|d| {
            let second: Vec<f32> = joints
                .windows(3)
                .map(|w| w[2][d] - 2.0 * w[1][d] + w[0][d])
                .collect();
            if second.is_empty() {
                return 0.0;
            }
            let med = median(second.clone());
            let mad = median(second.iter().map(|x| (x - med).abs()).collect());
            1.4826 * mad / std::f32::consts::SQRT_2
        })
        .collect()
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// The gripper's open state with flickers shorter than `hold` steps removed: a change takes
/// effect only when the new state holds for `hold` steps.
pub fn debounced_open(gripper: &[f32], hold: usize, threshold: f32) -> Vec<bool> {
    let raw: Vec<bool> = gripper.iter().map(|g| *g > threshold).collect();
    let hold = hold.max(1);
    let mut out = Vec::with_capacity(raw.len());
    let mut state = raw.first().copied().unwrap_or(true);
    for t in 0..raw.len() {
        if raw[t] != state {
            let end = (t + hold).min(raw.len());
            if raw[t..end].iter().all(|&x| x == raw[t]) {
                state = raw[t];
            }
        }
        out.push(state);
    }
    out
}

/// Critical steps of a trajectory, ascending; the last step is always included.
/// `joints[t]` are joint positions, `gripper[t]` the gripper signal (> 0 open).
pub fn detect(joints: &[Vec<f32>], gripper: &[f32], fps: f32, cfg: &SubgoalConfig) -> Vec<usize> {
    let n = joints.len();
    if n == 0 {
        return Vec::new();
    }
    let open = debounced_open(gripper, cfg.gripper_debounce, cfg.gripper_threshold);
    // A clean trajectory keeps ARM's rule; a noisy one (its noise floor above `vel_eps`) is
    // judged on averaged velocities against thresholds raised by that floor.
    let noise = increment_noise(joints);
    let noisy = noise
        .iter()
        .any(|s| cfg.noise_sigmas * s * fps > cfg.vel_eps);
    let window = if noisy { cfg.vel_window } else { 0 };
    let vel = smoothed_velocities(joints, fps, window);
    let floor_scale = cfg.noise_sigmas * fps / ((2 * window).max(1) as f32).sqrt();
    // Per joint: the speed below which it counts as still.
    let eps: Vec<f32> = noise
        .into_iter()
        .map(|s| cfg.vel_eps + if noisy { floor_scale * s } else { 0.0 })
        .collect();
    let mut keys = Vec::new();
    let mut buffer = 0usize;
    for t in 0..n {
        let changed = t > 0 && open[t] != open[t - 1];
        let speed = vel[t]
            .iter()
            .zip(&eps)
            .map(|(v, e)| v.abs() / e.max(1e-12))
            .fold(0.0f32, f32::max);
        let still = speed <= 1.0;
        let steady = t >= 2
            && t + 1 < n
            && open[t] == open[t - 1]
            && open[t] == open[t + 1]
            && open[t - 2] == open[t - 1];
        let stopped = buffer == 0 && still && steady && t + 2 < n;
        if changed || stopped {
            keys.push(t);
        }
        buffer = if stopped {
            cfg.stop_buffer
        } else {
            buffer.saturating_sub(1)
        };
        // A rest continues until the arm moves again: only its first step is a keypoint.
        if still && buffer == 0 {
            buffer = 1;
        }
    }
    keys.push(n - 1);
    // Merge close keypoints into the later one.
    let mut merged: Vec<usize> = Vec::new();
    for k in keys {
        match merged.last_mut() {
            Some(last) if k - *last < cfg.min_gap.max(1) => *last = k,
            _ => merged.push(k),
        }
    }
    merged.dedup();
    merged
}

/// For each step, the (0-based) segment it belongs to: segment `n` ends at `keys[n]`.
pub fn segment_of(len: usize, keys: &[usize]) -> Vec<usize> {
    let mut seg = 0;
    (0..len)
        .map(|t| {
            while seg + 1 < keys.len() && t > keys[seg] {
                seg += 1;
            }
            seg
        })
        .collect()
}

/// Precision and recall of detected keypoints against recorded ones, a detection matching
/// an unmatched recorded keypoint within `tol` steps.
pub fn precision_recall(
    detected: &[usize],
    recorded: &[usize],
    tol: usize,
) -> (usize, usize, usize) {
    let mut used = vec![false; recorded.len()];
    let mut hits = 0;
    for d in detected {
        if let Some(j) = recorded
            .iter()
            .enumerate()
            .filter(|(j, r)| !used[*j] && r.abs_diff(*d) <= tol)
            .min_by_key(|(_, r)| r.abs_diff(*d))
            .map(|(j, _)| j)
        {
            used[j] = true;
            hits += 1;
        }
    }
    (hits, detected.len(), recorded.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(points: &[f32]) -> Vec<Vec<f32>> {
        points.iter().map(|p| vec![*p, 0.0]).collect()
    }

    #[test]
    fn a_rest_and_a_gripper_change_are_found_once_each() {
        // Move, rest for 5 steps (from step 3), move, close the gripper at step 12, move.
        let q = line(&[
            0.0, 0.1, 0.2, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0,
        ]);
        let g: Vec<f32> = (0..16).map(|t| if t < 12 { 1.0 } else { -1.0 }).collect();
        let keys = detect(
            &q,
            &g,
            10.0,
            &SubgoalConfig {
                vel_eps: 0.01,
                min_gap: 1,
                ..Default::default()
            },
        );
        assert_eq!(keys, vec![3, 12, 15]);
        assert_eq!(
            segment_of(16, &keys),
            [vec![0; 4], vec![1; 9], vec![2; 3]].concat()
        );
    }

    #[test]
    fn close_keypoints_merge_and_the_last_step_is_always_one() {
        let q = line(&[0.0; 6]);
        let g = [1.0, 1.0, -1.0, 1.0, 1.0, 1.0];
        let keys = detect(
            &q,
            &g,
            10.0,
            &SubgoalConfig {
                min_gap: 3,
                ..Default::default()
            },
        );
        assert_eq!(keys.last(), Some(&5));
        assert!(keys.windows(2).all(|w| w[1] - w[0] >= 3), "{keys:?}");
    }

    /// Move at 1 unit/s for 20 steps, rest 20 steps, move again, all under ±0.004 jitter
    /// per step (10 Hz: the jitter alone is a speed of up to 0.08 > `vel_eps`).
    fn noisy_rest() -> Vec<Vec<f32>> {
        let mut q = 0.0f32;
        (0..60)
            .map(|t| {
                if !(20..40).contains(&t) {
                    q += 0.1;
                }
                let jitter = if t % 2 == 0 { 0.004 } else { -0.004 };
                vec![q + jitter, jitter]
            })
            .collect()
    }

    #[test]
    fn a_rest_under_noise_is_found_by_the_noise_robust_rule_only() {
        let q = noisy_rest();
        let g = vec![1.0; q.len()];
        let arm = detect(&q, &g, 10.0, &SubgoalConfig::default());
        assert_eq!(arm, vec![59], "ARM's rule sees no rest under the jitter");
        let robust = detect(&q, &g, 10.0, &SubgoalConfig::noise_robust());
        assert_eq!(robust.len(), 2, "{robust:?}");
        assert!(
            robust[0].abs_diff(20) <= 3,
            "the rest starts near step 20: {robust:?}"
        );
        // The noise floor sees the jitter (its increments are ±0.008) on both joints.
        let floor = increment_noise(&q);
        assert!(floor.iter().all(|s| (0.005..0.05).contains(s)), "{floor:?}");
        // A clean trajectory has no noise floor.
        assert!(increment_noise(&line(&[0.0, 0.1, 0.2, 0.3]))[0] < 1e-6);
    }

    #[test]
    fn a_one_step_gripper_flicker_is_debounced() {
        let g = [1.0, 1.0, -1.0, 1.0, 1.0, -1.0, -1.0, -1.0];
        assert_eq!(
            debounced_open(&g, 2, 0.0),
            [true, true, true, true, true, false, false, false]
        );
        assert_eq!(debounced_open(&g, 1, 0.0), g.map(|x| x > 0.0));
    }

    #[test]
    fn precision_and_recall_count_each_recorded_keypoint_once() {
        assert_eq!(
            precision_recall(&[3, 4, 10, 20], &[4, 11, 30], 2),
            (2, 4, 3)
        );
    }
}

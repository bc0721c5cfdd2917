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
}

impl Default for SubgoalConfig {
    fn default() -> Self {
        Self {
            joints: [7, 11],
            gripper: GripperSignal::Action(4),
            vel_eps: 0.02,
            stop_buffer: 4,
            min_gap: 2,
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

/// Critical steps of a trajectory, ascending; the last step is always included.
/// `joints[t]` are joint positions, `gripper[t]` the gripper signal (> 0 open).
pub fn detect(joints: &[Vec<f32>], gripper: &[f32], fps: f32, cfg: &SubgoalConfig) -> Vec<usize> {
    let n = joints.len();
    if n == 0 {
        return Vec::new();
    }
    let open: Vec<bool> = gripper.iter().map(|g| *g > 0.0).collect();
    let vel = joint_velocities(joints, fps);
    let mut keys = Vec::new();
    let mut buffer = 0usize;
    for t in 0..n {
        let changed = t > 0 && open[t] != open[t - 1];
        let still = vel[t].iter().all(|v| v.abs() <= cfg.vel_eps);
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

    #[test]
    fn precision_and_recall_count_each_recorded_keypoint_once() {
        assert_eq!(
            precision_recall(&[3, 4, 10, 20], &[4, 11, 30], 2),
            (2, 4, 3)
        );
    }
}

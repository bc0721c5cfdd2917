//! Dense rewards r1–r4 and returns-to-go (paper §4.1, docs/DESIGN.md §2), and the sparse
//! baselines of Table 1.

pub use reinbot_core::returns::discounted_return;
use reinbot_core::vocab::{PerComponent, RewardComponent};
pub use reinbot_core::{Image, ReferencePool, RewardMode, SubgoalSource};
use serde::{Deserialize, Serialize};

use crate::RewardError;
use crate::metrics::{SsimReference, mse, state_mse};
use crate::orb::{Descriptor, OrbConfig, detect_and_describe, orb_match_described};
use crate::reference::{Keyframes, reach};
use crate::subgoal::{SubgoalConfig, detect, segment_of};

/// How r4 is paid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CompletionMode {
    /// 1{success} at every step (the paper's formula).
    EveryStep,
    /// 1{success} on the last `sparse_steps` steps only (**ours**).
    FinalSteps,
}

/// The units r3's derivatives are taken in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SmoothnessUnits {
    /// Per-step differences (Δq, Δ²q, Δa, Δ²a): at 20 Hz a joint's step is ~1e-2, so the
    /// joint terms are ~1e-4 and jerk costs next to nothing.
    PerStep,
    /// Per second and per second² (q̇ = Δq·fps, q̈ = Δ²q·fps², likewise for the action), as
    /// the paper's formula reads: noisy, jerky motion costs what it should.
    Physical,
}

/// The default [`RewardConfig::reach_tolerance`] (chosen by measurement: docs/DESIGN.md §2).
pub const REACH_TOLERANCE: f32 = 0.05;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// Weights of r1..r4 (paper: 0.1, 0.1, 0.01, 0.1; [`RewardConfig::ranked`] changes them).
    pub weights: PerComponent<f32>,
    /// Components left out ("w/o r_i" ablations): `false` drops r_i from the total.
    pub use_components: PerComponent<bool>,
    pub completion: CompletionMode,
    /// Steps at the end of a successful episode that get the sparse reward (3).
    pub sparse_steps: usize,
    /// **Ours**: scale each episode's rewards by `horizon / length` before summing, so returns
    /// of episodes of different lengths compare (a slow demo does not earn more by taking
    /// longer). 64 is CALVIN's annotated-episode length; 0 gives the paper's plain sum.
    pub length_normalize: f32,
    /// **Ours**: the returns-to-go are discounted, g_t = Σ γ^{j−t} r_j (1, the paper's plain
    /// sum, by default). Below 1 a step that delays what follows it lowers its own return, so
    /// the return tells a good action from a bad one taken in the same state.
    #[serde(skip_serializing_if = "is_one")]
    pub discount: f32,
    /// Units of r3's velocities and accelerations.
    pub smoothness: SmoothnessUnits,
    /// **Ours**: the most r3 costs in one step (in its units; 0: no cap). In physical units a
    /// step of heavy action noise (0.5) costs a thousand times a clean one, and a few such
    /// episodes would set the RTG head's scale; capped, a failure under noise still ranks last.
    pub smoothness_cap: f32,
    pub subgoals: SubgoalConfig,
    /// Where r1's targets and r2's count come from (the paper's: the episode's own sub-goals).
    pub subgoal_source: SubgoalSource,
    /// With reference sub-goals: the largest mean squared difference of normalised proprio
    /// states at which a reference keyframe counts as reached.
    pub reach_tolerance: f32,
    /// With reference sub-goals: which episodes serve as references (`auto`, the default, is
    /// not written, so rewards recorded before it existed still match).
    #[serde(skip_serializing_if = "is_auto")]
    pub reference_pool: ReferencePool,
    pub orb: OrbConfig,
    /// Where each episode's success comes from.
    pub success: reinbot_core::SuccessRule,
    /// With `success = "from_reward"`: the recorded reward at or above which a frame succeeds.
    pub success_threshold: Option<f32>,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            weights: [0.1, 0.1, 0.01, 0.1],
            use_components: [true; RewardComponent::COUNT],
            completion: CompletionMode::EveryStep,
            sparse_steps: 3,
            length_normalize: 64.0,
            discount: 1.0,
            smoothness: SmoothnessUnits::PerStep,
            smoothness_cap: 0.0,
            subgoals: SubgoalConfig::default(),
            subgoal_source: SubgoalSource::Own,
            reach_tolerance: REACH_TOLERANCE,
            reference_pool: ReferencePool::Auto,
            orb: OrbConfig::default(),
            success: reinbot_core::SuccessRule::Recorded,
            success_threshold: None,
        }
    }
}

/// Unchanged configs serialise as they did before `discount` existed, so rewards recorded then
/// still match.
fn is_one(v: &f32) -> bool {
    *v == 1.0
}

fn is_auto(pool: &ReferencePool) -> bool {
    *pool == ReferencePool::Auto
}

impl RewardConfig {
    /// A reward config from a TOML file (fields of `RewardConfig`; the rest the defaults').
    pub fn from_toml_file(path: &std::path::Path) -> Result<Self, RewardError> {
        let bad = |message: String| RewardError::Config {
            file: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let cfg: Self =
            toml::from_str(&text).map_err(|e| bad(format!("{e} (fields of RewardConfig)")))?;
        cfg.check().map_err(bad)?;
        Ok(cfg)
    }

    /// The config in `file` where one is given, else `preset`'s (the CLIs' `--reward-config` /
    /// `--config` against `--rewards`).
    pub fn resolve(
        file: Option<&std::path::Path>,
        preset: reinbot_core::RewardPreset,
    ) -> Result<Self, RewardError> {
        match file {
            Some(path) => Self::from_toml_file(path),
            None => Ok(Self::preset(preset)),
        }
    }

    /// The first field out of range, named with what it takes.
    pub fn check(&self) -> Result<(), String> {
        if !(self.discount > 0.0 && self.discount <= 1.0) {
            return Err(format!(
                "discount = {} must be in (0, 1] (1: the paper's undiscounted sum)",
                self.discount
            ));
        }
        if !(self.length_normalize.is_finite() && self.length_normalize >= 0.0) {
            return Err(format!(
                "length_normalize = {} must be ≥ 0 (0: no normalisation)",
                self.length_normalize
            ));
        }
        Ok(())
    }

    /// `paper`: the defaults. `ranked` (**ours**): a dense return that ranks behaviour within a
    /// task: r3 in physical units, capped and weighted so that a smooth failure ranks below a
    /// jerky success (docs/DESIGN.md §2 has the measurements).
    pub fn preset(preset: reinbot_core::RewardPreset) -> Self {
        match preset {
            reinbot_core::RewardPreset::Paper => Self::default(),
            reinbot_core::RewardPreset::Ranked => Self::ranked(),
            reinbot_core::RewardPreset::Reference => Self {
                subgoal_source: SubgoalSource::Reference,
                ..Self::ranked()
            },
            reinbot_core::RewardPreset::Untimed => Self::untimed(),
            reinbot_core::RewardPreset::Discounted => Self::discounted(),
        }
    }

    /// See [`RewardConfig::preset`]'s `ranked`.
    pub fn ranked() -> Self {
        Self {
            weights: [0.1, 0.1, 5e-6, 1.0],
            smoothness: SmoothnessUnits::Physical,
            smoothness_cap: 2e5,
            ..Self::default()
        }
    }

    /// `untimed` (**ours**): `ranked` with r4 paid on a success's last `sparse_steps` steps
    /// only (weight 10), so the return-to-go ranks behaviour without counting down the time left
    /// (docs/DESIGN.md §2 has the measurements).
    pub fn untimed() -> Self {
        let ranked = Self::ranked();
        Self {
            weights: [
                ranked.weights[0],
                ranked.weights[1],
                ranked.weights[2],
                10.0,
            ],
            completion: CompletionMode::FinalSteps,
            ..ranked
        }
    }

    /// `discounted` (**ours**): `untimed` with γ = 0.97 and no length normalisation. Under the
    /// paper's weights every reward is paid per step, so a step that starts a detour adds
    /// return-to-go, and an advantage favours it; discounted, with completion paid at the end,
    /// the delay costs more than the detour's steps earn (docs/STUDIES.md, demos with detours).
    pub fn discounted() -> Self {
        Self {
            discount: 0.97,
            length_normalize: 0.0,
            ..Self::untimed()
        }
    }
}

/// What one episode brings to the reward computation.
pub struct Trajectory<'a> {
    /// Per-step state rows (raw).
    pub states: &'a [Vec<f32>],
    /// Per-step action rows.
    pub actions: &'a [Vec<f32>],
    /// Per camera, per-step frames.
    pub cameras: Vec<&'a [Image]>,
    pub success: bool,
    pub fps: f32,
    /// Per state dimension: mean and std used to normalise states for r1.
    pub state_mean: &'a [f32],
    pub state_std: &'a [f32],
    /// With [`SubgoalSource::Reference`]: the clean demo's keyframes this episode is scored
    /// against (`None`: its own sub-goals).
    pub reference: Option<&'a Keyframes>,
}

/// Per-step rewards of one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRewards {
    /// Raw components r1..r4 per step.
    pub components: Vec<PerComponent<f32>>,
    /// Detected sub-goal steps (ascending, the last step included).
    pub subgoals: Vec<usize>,
    /// 1-based index of the segment each step belongs to.
    pub segment: Vec<usize>,
    pub sparse: Vec<f32>,
    pub subgoal_sparse: Vec<f32>,
}

/// Squared norm of a vector.
fn sq(v: impl Iterator<Item = f32>) -> f32 {
    v.map(|x| x * x).sum()
}

/// A state normalised per dimension (a missing statistic leaves the dimension as it is).
pub(crate) fn normalised(s: &[f32], mean: &[f32], std: &[f32]) -> Vec<f32> {
    s.iter()
        .enumerate()
        .map(|(i, v)| {
            (v - mean.get(i).copied().unwrap_or(0.0)) / std.get(i).copied().unwrap_or(1.0).max(1e-6)
        })
        .collect()
}

/// The episode's own sub-goal steps (the paper's detector on its joints and gripper signal).
pub fn own_subgoals(
    states: &[Vec<f32>],
    actions: &[Vec<f32>],
    fps: f32,
    cfg: &SubgoalConfig,
) -> Vec<usize> {
    let [j0, j1] = cfg.joints;
    let gripper: Vec<f32> = match cfg.gripper {
        crate::subgoal::GripperSignal::Action(i) => actions
            .iter()
            .map(|a| a.get(i).copied().unwrap_or(1.0))
            .collect(),
        crate::subgoal::GripperSignal::State(i) => states
            .iter()
            .map(|s| s.get(i).copied().unwrap_or(1.0))
            .collect(),
    };
    detect(&joint_rows(states, j0, j1), &gripper, fps, cfg)
}

fn joint_rows(states: &[Vec<f32>], j0: usize, j1: usize) -> Vec<Vec<f32>> {
    states
        .iter()
        .map(|s| s[j0.min(s.len())..j1.min(s.len())].to_vec())
        .collect()
}

/// Every state of a trajectory, normalised as r1 compares them.
pub fn normalised_states(traj: &Trajectory<'_>) -> Vec<Vec<f32>> {
    traj.states
        .iter()
        .map(|s| normalised(s, traj.state_mean, traj.state_std))
        .collect()
}

/// What each step of an episode is scored against (r1) and how far it has got (r2).
struct Goals<'a> {
    /// Per goal: its normalised state, and per camera its image.
    states: Vec<&'a [f32]>,
    frames: Vec<Vec<&'a Image>>,
    /// Per goal: the step of this episode that it is (own sub-goals only).
    own_step: Vec<Option<usize>>,
    /// Per step: the goal it is scored against.
    target: Vec<usize>,
    /// Per step: r2.
    progress: Vec<f32>,
    /// The steps that count as sub-goals (ascending, the last step included).
    steps: Vec<usize>,
}

impl<'a> Goals<'a> {
    /// The paper's: the episode's own sub-goals, each step scored against its segment's end.
    fn own(traj: &'a Trajectory<'_>, norm: &'a [Vec<f32>], cfg: &RewardConfig) -> Self {
        let n = traj.states.len();
        let subgoals = own_subgoals(traj.states, traj.actions, traj.fps, &cfg.subgoals);
        let seg = segment_of(n, &subgoals);
        let k = subgoals.len().max(1) as f32;
        Self {
            states: subgoals.iter().map(|g| norm[*g].as_slice()).collect(),
            frames: traj
                .cameras
                .iter()
                .map(|frames| subgoals.iter().map(|g| &frames[*g]).collect())
                .collect(),
            own_step: subgoals.iter().map(|g| Some(*g)).collect(),
            progress: seg.iter().map(|s| (s + 1) as f32 / k).collect(),
            target: seg,
            steps: subgoals,
        }
    }

    /// **Ours**: a clean demo's keyframes, reached in order; a step is scored against the
    /// first keyframe not reached before it, and r2 counts the keyframes reached.
    fn reference(norm: &'a [Vec<f32>], kf: &'a Keyframes, cfg: &RewardConfig) -> Self {
        let n = norm.len();
        let k = kf.states.len();
        let reached = reach(norm, &kf.states, cfg.reach_tolerance);
        let mut steps = reached.steps;
        if steps.last() != Some(&(n - 1)) {
            steps.push(n - 1);
        }
        Self {
            states: kf.states.iter().map(|s| s.as_slice()).collect(),
            frames: kf.frames.iter().map(|f| f.iter().collect()).collect(),
            own_step: vec![None; k],
            target: reached.before.iter().map(|b| (*b).min(k - 1)).collect(),
            progress: reached
                .before
                .iter()
                .map(|b| (b + 1).min(k) as f32 / k as f32)
                .collect(),
            steps,
        }
    }
}

/// Computes r1..r4, sub-goals and the sparse rewards of one episode.
pub fn episode_rewards(traj: &Trajectory<'_>, cfg: &RewardConfig) -> EpisodeRewards {
    let n = traj.states.len();
    let [j0, j1] = cfg.subgoals.joints;
    let joints = joint_rows(traj.states, j0, j1);
    let norm = normalised_states(traj);
    let goals = match traj.reference {
        // A reference without a keyframe, or with other cameras, cannot score this episode.
        Some(kf)
            if cfg.subgoal_source == SubgoalSource::Reference
                && n > 0
                && !kf.states.is_empty()
                && kf.frames.len() == traj.cameras.len() =>
        {
            Goals::reference(&norm, kf, cfg)
        }
        _ => Goals::own(traj, &norm, cfg),
    };

    // Goal frames, described once per goal.
    let goal_desc: Vec<Vec<(Vec<Descriptor>, usize)>> = goals
        .frames
        .iter()
        .map(|frames| {
            frames
                .iter()
                .map(|f| {
                    let (kp, d) = detect_and_describe(f, &cfg.orb);
                    (d, kp.len())
                })
                .collect()
        })
        .collect();
    let goal_ssim: Vec<Vec<SsimReference>> = goals
        .frames
        .iter()
        .map(|frames| frames.iter().map(|f| SsimReference::new(f)).collect())
        .collect();
    let cams = traj.cameras.len().max(1) as f32;

    let mut components = Vec::with_capacity(n);
    for t in 0..n {
        let g = goals.target[t];
        // r1: sub-goal achievement; each term is a similarity, 1 at the sub-goal itself.
        let s_mse = state_mse(&norm[t], goals.states[g]);
        let (mut img_mse, mut img_ssim, mut img_orb) = (0.0f32, 0.0f32, 0.0f32);
        for (c, frames) in traj.cameras.iter().enumerate() {
            let (o, o_star) = (&frames[t], goals.frames[c][g]);
            img_mse += (-mse(o, o_star) as f32).exp();
            img_ssim += (goal_ssim[c][g].ssim(o) as f32 - 1.0).exp();
            let orb = if goals.own_step[g] == Some(t) {
                1.0
            } else {
                let (kp, d) = detect_and_describe(o, &cfg.orb);
                let (gd, gk) = &goal_desc[c][g];
                orb_match_described(&d, gd, kp.len(), *gk).ratio as f32
            };
            img_orb += (orb - 1.0).exp();
        }
        let r1 = (-s_mse).exp()
            + if traj.cameras.is_empty() {
                0.0
            } else {
                (img_mse + img_ssim + img_orb) / cams
            };
        // r2: task progress.
        let r2 = goals.progress[t];
        // r3: smoothness, from per-step joint and action differences.
        let qd = |i: usize| -> Vec<f32> {
            match joints.get(i + 1) {
                Some(next) => next.iter().zip(&joints[i]).map(|(a, b)| a - b).collect(),
                None => vec![0.0; joints[i].len()],
            }
        };
        let v = qd(t);
        let acc = if t > 0 {
            sq(v.iter().zip(qd(t - 1)).map(|(a, b)| a - b))
        } else {
            0.0
        };
        let a = &traj.actions[t];
        let da = if t > 0 {
            sq(a.iter().zip(&traj.actions[t - 1]).map(|(x, y)| y - x))
        } else {
            0.0
        };
        let dda = if t > 1 {
            sq((0..a.len()).map(|i| traj.actions[t - 2][i] - 2.0 * traj.actions[t - 1][i] + a[i]))
        } else {
            0.0
        };
        let speed = sq(v.iter().copied());
        let jerk = match cfg.smoothness {
            // The paper's term order, so returns stay bit for bit what they were before the
            // physical units existed.
            SmoothnessUnits::PerStep => speed + acc + da + dda,
            // First differences per second (squared: × fps²), second ones per second² (× fps⁴).
            SmoothnessUnits::Physical => {
                let rate2 = traj.fps * traj.fps;
                (speed + da) * rate2 + (acc + dda) * rate2 * rate2
            }
        };
        let r3 = -if cfg.smoothness_cap > 0.0 {
            jerk.min(cfg.smoothness_cap)
        } else {
            jerk
        };
        // r4: task completion.
        let r4 = match cfg.completion {
            CompletionMode::EveryStep => traj.success as u8 as f32,
            CompletionMode::FinalSteps => (traj.success && t + cfg.sparse_steps >= n) as u8 as f32,
        };
        components.push([r1, r2, r3, r4]);
    }
    let sparse: Vec<f32> = (0..n)
        .map(|t| (traj.success && t + cfg.sparse_steps >= n) as u8 as f32)
        .collect();
    let subgoal_sparse: Vec<f32> = (0..n)
        .map(|t| sparse[t] + goals.steps.contains(&t) as u8 as f32)
        .collect();
    EpisodeRewards {
        components,
        segment: goals.target.iter().map(|s| s + 1).collect(),
        subgoals: goals.steps,
        sparse,
        subgoal_sparse,
    }
}

/// Weighted components with the ablation mask applied.
pub fn weighted(components: &[PerComponent<f32>], cfg: &RewardConfig) -> Vec<PerComponent<f32>> {
    components
        .iter()
        .map(|c| {
            std::array::from_fn(|i| {
                if cfg.use_components[i] {
                    cfg.weights[i] * c[i]
                } else {
                    0.0
                }
            })
        })
        .collect()
}

/// The factor every reward of an `n`-step episode is scaled by before summing.
pub fn length_scale(n: usize, cfg: &RewardConfig) -> f32 {
    if cfg.length_normalize > 0.0 && n > 0 {
        cfg.length_normalize / n as f32
    } else {
        1.0
    }
}

/// Per-step return-to-go vector for `mode`: `[g]` or, for dense_full, `[g, g1, …, gK]` (one
/// per [`RewardComponent`]).
pub fn rtg_for_mode(r: &EpisodeRewards, cfg: &RewardConfig, mode: RewardMode) -> Vec<Vec<f32>> {
    let n = r.components.len();
    let k = length_scale(n, cfg);
    let scaled = |v: &[f32]| v.iter().map(|x| x * k).collect::<Vec<f32>>();
    let return_to_go = |v: &[f32]| discounted_return(v, cfg.discount);
    match mode {
        RewardMode::Sparse => return_to_go(&scaled(&r.sparse))
            .into_iter()
            .map(|g| vec![g])
            .collect(),
        RewardMode::SubgoalSparse => return_to_go(&scaled(&r.subgoal_sparse))
            .into_iter()
            .map(|g| vec![g])
            .collect(),
        RewardMode::DenseSingle | RewardMode::DenseFull => {
            let w = weighted(&r.components, cfg);
            let total: Vec<f32> = w.iter().map(|c| c.iter().sum::<f32>() * k).collect();
            let g = return_to_go(&total);
            if mode == RewardMode::DenseSingle {
                return g.into_iter().map(|x| vec![x]).collect();
            }
            let parts: Vec<Vec<f32>> = RewardComponent::ALL
                .iter()
                .map(|c| return_to_go(&w.iter().map(|w| w[c.index()] * k).collect::<Vec<_>>()))
                .collect();
            (0..n)
                .map(|t| {
                    std::iter::once(g[t])
                        .chain(parts.iter().map(|p| p[t]))
                        .collect()
                })
                .collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(w: u32, v: u8) -> Image {
        Image {
            width: w,
            height: w,
            data: vec![v; (w * w * 3) as usize],
        }
    }

    /// A hand-built 6-step trajectory: moves, rests at step 2, closes the gripper at step 4.
    fn traj_data() -> (Vec<Vec<f32>>, Vec<Vec<f32>>, Vec<Image>) {
        let pos = [0.0, 0.1, 0.2, 0.2, 0.2, 0.3];
        let states: Vec<Vec<f32>> = pos
            .iter()
            .map(|p| {
                let mut s = vec![0.0; 12];
                s[7] = *p;
                s
            })
            .collect();
        let grip = [1.0, 1.0, 1.0, 1.0, -1.0, -1.0];
        let actions: Vec<Vec<f32>> = (0..6)
            .map(|t| vec![0.5 * (t % 2) as f32, 0.0, 0.0, 0.0, grip[t]])
            .collect();
        let frames: Vec<Image> = (0..6).map(|t| flat(16, 40 * t as u8)).collect();
        (states, actions, frames)
    }

    const MEAN: [f32; 12] = [0.0; 12];
    const STD: [f32; 12] = [1.0; 12];

    fn trajectory<'a>(
        states: &'a [Vec<f32>],
        actions: &'a [Vec<f32>],
        frames: &'a [Image],
        success: bool,
    ) -> Trajectory<'a> {
        Trajectory {
            states,
            actions,
            cameras: vec![frames],
            success,
            fps: 10.0,
            state_mean: &MEAN,
            state_std: &STD,
            reference: None,
        }
    }

    fn cfg() -> RewardConfig {
        RewardConfig {
            subgoals: SubgoalConfig {
                vel_eps: 0.01,
                min_gap: 1,
                ..Default::default()
            },
            length_normalize: 0.0,
            smoothness: SmoothnessUnits::PerStep,
            smoothness_cap: 0.0,
            weights: [0.1, 0.1, 0.01, 0.1],
            completion: CompletionMode::EveryStep,
            ..Default::default()
        }
    }

    #[test]
    fn each_component_has_its_hand_computed_value() {
        let (states, actions, frames) = traj_data();
        let traj = trajectory(&states, &actions, &frames, true);
        let r = episode_rewards(&traj, &cfg());
        assert_eq!(r.subgoals, vec![2, 4, 5]);
        assert_eq!(r.segment, vec![1, 1, 1, 2, 2, 3]);
        // r1 at a sub-goal step is its maximum, 4: every similarity is 1.
        assert!((r.components[2][0] - 4.0).abs() < 1e-6);
        // r1 at step 0: proprio MSE 0.04/12, image MSE (80/255)^2, flat images: SSIM of flats, no ORB keypoints.
        let s_term = (-(0.2f32 * 0.2) / 12.0).exp();
        let m = (80.0f32 / 255.0).powi(2);
        let ssim0 = crate::metrics::ssim(&frames[0], &frames[2]) as f32;
        let want = s_term + (-m).exp() + (ssim0 - 1.0).exp() + (-1.0f32).exp();
        assert!(
            (r.components[0][0] - want).abs() < 1e-5,
            "{} vs {want}",
            r.components[0][0]
        );
        // r2 = n / K.
        let r2: Vec<f32> = r.components.iter().map(|c| c[1]).collect();
        assert_eq!(
            r2,
            vec![1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0, 1.0]
        );
        // r3 at step 1: velocity 0.1, acceleration 0, action change 0.5, jerk 0.5 - 0 ... by hand:
        let v = 0.1f32;
        let acc = 0.0f32;
        let da = 0.5f32 * 0.5;
        let want3 = -(v * v) - acc - da;
        assert!(
            (r.components[1][2] - want3).abs() < 1e-6,
            "{} vs {want3}",
            r.components[1][2]
        );
        // r3 at step 2: velocity 0, acceleration -0.1, action change -0.5, second difference 0 - 2·0.5 + 0.
        let want3 = -(0.1f32 * 0.1) - 0.25 - 1.0;
        assert!(
            (r.components[2][2] - want3).abs() < 1e-6,
            "{} vs {want3}",
            r.components[2][2]
        );
        // r4 = 1 everywhere for a success.
        assert!(r.components.iter().all(|c| c[3] == 1.0));
        // Sparse: the last 3 steps; sub-goal sparse adds the sub-goals.
        assert_eq!(r.sparse, vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        assert_eq!(r.subgoal_sparse, vec![0.0, 0.0, 1.0, 1.0, 2.0, 2.0]);
    }

    #[test]
    fn reference_subgoals_count_what_is_reached_and_a_stall_reaches_nothing() {
        let (states, actions, _) = traj_data();
        let own_cfg = cfg();
        fn state_only_traj<'a>(states: &'a [Vec<f32>], actions: &'a [Vec<f32>]) -> Trajectory<'a> {
            Trajectory {
                cameras: Vec::new(),
                ..trajectory(states, actions, &[], true)
            }
        }
        // The clean trajectory's own sub-goals (steps 2, 4, 5) as the reference's keyframes.
        let own = episode_rewards(&state_only_traj(&states, &actions), &own_cfg);
        let kf = Keyframes {
            states: own.subgoals.iter().map(|g| states[*g].clone()).collect(),
            frames: Vec::new(),
        };
        let ref_cfg = RewardConfig {
            subgoal_source: SubgoalSource::Reference,
            reach_tolerance: 1e-4,
            ..own_cfg.clone()
        };
        let scored = |states: &[Vec<f32>]| {
            episode_rewards(
                &Trajectory {
                    reference: Some(&kf),
                    ..state_only_traj(states, &actions)
                },
                &ref_cfg,
            )
        };
        let r2 = |r: &EpisodeRewards| r.components.iter().map(|c| c[1]).collect::<Vec<_>>();
        // Steps 2–4 rest at the first two keyframes' state, so the second is reached at step 3.
        let clean = scored(&states);
        assert_eq!(clean.subgoals, vec![2, 3, 5]);
        assert_eq!(r2(&clean), [1.0, 1.0, 1.0, 2.0, 3.0, 3.0].map(|n| n / 3.0));
        assert_eq!(clean.components[2][0], 1.0, "at a keyframe's state r1 is 1");
        // A trajectory that stalls short of the first keyframe earns r2 to the end with its
        // own sub-goals, but stays at 1/K with the reference's.
        let mut stalled = states.clone();
        for s in stalled.iter_mut().skip(1) {
            s[7] = 0.1;
        }
        let stalled_own = episode_rewards(&state_only_traj(&stalled, &actions), &own_cfg);
        assert_eq!(r2(&stalled_own).last(), Some(&1.0));
        let stalled_ref = scored(&stalled);
        assert_eq!(r2(&stalled_ref), vec![1.0 / 3.0; 6]);
        assert_eq!(
            stalled_ref.subgoals,
            vec![5],
            "only the last step, as always"
        );
        assert!(stalled_ref.components[5][0] < clean.components[5][0]);
        // Without a reference (play, a task's only demo) the episode keeps its own sub-goals.
        let unreferenced = episode_rewards(&state_only_traj(&stalled, &actions), &ref_cfg);
        assert_eq!(unreferenced, stalled_own);
    }

    #[test]
    fn physical_smoothness_takes_derivatives_per_second() {
        let (states, actions, frames) = traj_data();
        let traj = trajectory(&states, &actions, &frames, true);
        let physical = RewardConfig {
            smoothness: SmoothnessUnits::Physical,
            ..cfg()
        };
        let r = episode_rewards(&traj, &physical);
        // Step 1 at 10 Hz: q̇ = 1 /s, q̈ = 0, ȧ = 5 /s, no second action difference yet.
        let want1 = -(1.0f32 + 25.0);
        assert!(
            (r.components[1][2] - want1).abs() < 1e-4,
            "{}",
            r.components[1][2]
        );
        // Step 2: q̇ = 0, q̈ = -10 /s², ȧ = -5 /s, ä = -100 /s² (Δ²a = -1).
        let want2 = -(25.0f32 + 100.0 + 10_000.0);
        assert!(
            (r.components[2][2] - want2).abs() < 1e-2,
            "{}",
            r.components[2][2]
        );
        // A cap bounds the cost of the jerky step and leaves the smooth one alone.
        let capped = episode_rewards(
            &traj,
            &RewardConfig {
                smoothness_cap: 100.0,
                ..physical.clone()
            },
        );
        assert_eq!(capped.components[2][2], -100.0);
        assert!((capped.components[1][2] - want1).abs() < 1e-4);
        // The other components do not depend on the units.
        let per_step = episode_rewards(&traj, &cfg());
        for (a, b) in r.components.iter().zip(&per_step.components) {
            assert_eq!((a[0], a[1], a[3]), (b[0], b[1], b[3]));
        }
    }

    #[test]
    fn a_failure_gets_no_completion_or_sparse_reward() {
        let (states, actions, frames) = traj_data();
        let traj = trajectory(&states, &actions, &frames, false);
        let r = episode_rewards(&traj, &cfg());
        assert!(r.components.iter().all(|c| c[3] == 0.0));
        assert!(r.sparse.iter().all(|v| *v == 0.0));
        assert_eq!(r.subgoal_sparse.iter().sum::<f32>(), 3.0);
    }

    #[test]
    fn returns_to_go_sum_the_future_and_modes_have_their_shapes() {
        let (states, actions, frames) = traj_data();
        let traj = trajectory(&states, &actions, &frames, true);
        let c = cfg();
        let r = episode_rewards(&traj, &c);
        let full = rtg_for_mode(&r, &c, RewardMode::DenseFull);
        let single = rtg_for_mode(&r, &c, RewardMode::DenseSingle);
        assert_eq!((full[0].len(), single[0].len()), (5, 1));
        for t in 0..6 {
            assert!((full[t][0] - single[t][0]).abs() < 1e-5);
            assert!(
                (full[t][1..].iter().sum::<f32>() - full[t][0]).abs() < 1e-4,
                "components add up to the total"
            );
        }
        assert_eq!(rtg_for_mode(&r, &c, RewardMode::Sparse)[0], vec![3.0]);
        assert_eq!(
            rtg_for_mode(&r, &c, RewardMode::SubgoalSparse)[0],
            vec![6.0]
        );
        // Dropping r4 ("w/o r4") lowers a successful episode's return by 0.1 per remaining step.
        let mut no_r4 = c.clone();
        no_r4.use_components[3] = false;
        let g = rtg_for_mode(&r, &no_r4, RewardMode::DenseSingle);
        assert!((single[0][0] - g[0][0] - 0.6).abs() < 1e-5);
        // Length normalisation scales a 6-step episode's returns to a 64-step horizon.
        let norm = RewardConfig {
            length_normalize: 64.0,
            ..c.clone()
        };
        let gn = rtg_for_mode(&r, &norm, RewardMode::DenseSingle);
        assert!((gn[0][0] - single[0][0] * 64.0 / 6.0).abs() < 1e-3);
    }

    /// The reason for `discounted`: under the paper's weights every reward, completion included,
    /// is paid per step, so at the step where two episodes part, the one that detours and
    /// succeeds later has the higher return-to-go (length normalisation does not undo that
    /// after t = 0); discounted, with completion paid at the end, it has the lower one.
    #[test]
    fn a_detour_raises_the_papers_return_and_lowers_the_discounted_one() {
        let episode = |n: usize, completion: CompletionMode| EpisodeRewards {
            components: (0..n)
                .map(|t| {
                    let done = completion == CompletionMode::EveryStep || t + 3 >= n;
                    [0.5, 0.5, 0.0, done as u8 as f32]
                })
                .collect(),
            subgoals: vec![n - 1],
            segment: vec![1; n],
            sparse: vec![0.0; n],
            subgoal_sparse: vec![0.0; n],
        };
        // Both share their first 30 steps; one then goes straight on, the other detours.
        let (parted, direct, detour) = (30, 60, 90);
        let at_parting = |cfg: &RewardConfig, n: usize| {
            rtg_for_mode(&episode(n, cfg.completion), cfg, RewardMode::DenseFull)[parted][0]
        };
        let paper = RewardConfig::default();
        assert!(at_parting(&paper, detour) > at_parting(&paper, direct));
        let discounted = RewardConfig::discounted();
        assert!(at_parting(&discounted, detour) < at_parting(&discounted, direct));
        // g_t = r_t + γ·g_{t+1}, the total and each part.
        let e = episode(direct, discounted.completion);
        let g = rtg_for_mode(&e, &discounted, RewardMode::DenseFull);
        let w = weighted(&e.components, &discounted);
        for t in 0..direct - 1 {
            let r: f32 = w[t].iter().sum();
            assert!(
                (g[t][0] - (r + 0.97 * g[t + 1][0])).abs() < 1e-3,
                "step {t}"
            );
            assert!((g[t][4] - (w[t][3] + 0.97 * g[t + 1][4])).abs() < 1e-3);
        }
    }

    #[test]
    fn a_reward_config_file_out_of_range_is_refused_naming_the_field() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rewards.toml");
        for (text, field) in [
            ("discount = 1.5", "discount"),
            ("discount = 0.0", "discount"),
            ("length_normalize = -1.0", "length_normalize"),
        ] {
            std::fs::write(&path, text).unwrap();
            let e = RewardConfig::from_toml_file(&path).unwrap_err().to_string();
            assert!(e.contains("rewards.toml") && e.contains(field), "{e}");
        }
        std::fs::write(&path, "discount = 0.9").unwrap();
        assert_eq!(RewardConfig::from_toml_file(&path).unwrap().discount, 0.9);
    }
}

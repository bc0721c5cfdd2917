//! **Ours** (issue 18): sub-goals taken from a clean expert demonstration of the same task.
//!
//! Under the paper's rule every trajectory is scored against its own rests and gripper
//! changes, so a failure that stalls, or pulls the wrong way, "achieves" the sub-goals it made
//! and earns r1 and r2 as an expert does. With [`SubgoalSource::Reference`] a step is scored
//! against the keyframes of a clean expert demo of the same task in the same scene, the one
//! whose start is nearest, reached in order: keyframe j counts as achieved at the first step
//! after keyframe j−1's whose normalised proprio state lies within `reach_tolerance` (mean
//! squared difference) of it.
//!
//! Which episodes serve is [`ReferencePool`]'s choice: a robot's own data label no episode
//! expert, so there (under `auto`) the task's successful episodes serve instead.
//!
//! [`SubgoalSource::Reference`]: reinbot_core::SubgoalSource::Reference

use std::collections::{BTreeMap, BTreeSet};

use reinbot_core::{Image, ReferencePool, SceneName, Source};
use reinbot_data::episode::EpisodeMeta;

/// A clean demonstration's keyframes: what the other episodes of its task are scored against.
#[derive(Debug, Clone, PartialEq)]
pub struct Keyframes {
    /// Normalised proprio state at each keyframe (the demo's detected sub-goals, its last step
    /// included).
    pub states: Vec<Vec<f32>>,
    /// Per camera (in the episode's camera order), the image at each keyframe.
    pub frames: Vec<Vec<Image>>,
}

/// One demo that other episodes of its task can be scored against.
#[derive(Debug, Clone)]
pub struct ReferenceDemo {
    /// Its episode index in the dataset (an episode is never its own reference).
    pub episode: usize,
    pub task: String,
    pub scene: SceneName,
    /// Its first state, normalised.
    pub start: Vec<f32>,
    pub keyframes: Keyframes,
}

/// A dataset's reference demos.
#[derive(Debug, Clone, Default)]
pub struct References {
    pub demos: Vec<ReferenceDemo>,
}

/// What the choice of references reads of one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// [`task_of`] the episode; empty for play.
    pub task: String,
    /// A clean (noise-free) expert demo by its metadata.
    pub labelled_expert: bool,
    /// Whether it succeeded, as the reward config's `success` rule decides.
    pub success: bool,
}

impl Candidate {
    pub fn of(meta: &EpisodeMeta, instruction: &str, success: bool) -> Self {
        Self {
            task: task_of(meta, instruction).to_string(),
            labelled_expert: meta.source == Source::Expert && meta.noise == 0.0,
            success,
        }
    }
}

/// The task whose episodes an episode is scored against: the simulator's task id, else (a
/// robot's own data) its instruction.
pub fn task_of<'a>(meta: &'a EpisodeMeta, instruction: &'a str) -> &'a str {
    if meta.sim_task.is_empty() {
        instruction
    } else {
        &meta.sim_task
    }
}

/// How each task's references were chosen, for the reward pass to print.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PoolReport {
    /// Tasks whose references are labelled expert demos.
    pub from_experts: usize,
    /// Tasks with no labelled expert demo whose successful episodes serve.
    pub from_successes: usize,
    /// Tasks with no episode that can serve (their episodes use their own sub-goals, as does
    /// a task's only reference: an episode is never its own).
    pub without: Vec<String>,
}

/// The episodes (indices into `episodes`) that serve as references under `pool`: successful
/// ones of a known task, labelled expert demos for `experts`, any for `successes`, and for
/// `auto` labelled ones in the tasks that have any and any elsewhere.
pub fn choose(pool: ReferencePool, episodes: &[Candidate]) -> (Vec<usize>, PoolReport) {
    let serves_as_expert = |c: &Candidate| c.success && c.labelled_expert;
    let labelled: BTreeSet<&str> = episodes
        .iter()
        .filter(|c| serves_as_expert(c))
        .map(|c| c.task.as_str())
        .collect();
    let chosen: Vec<usize> = (0..episodes.len())
        .filter(|&e| {
            let c = &episodes[e];
            !c.task.is_empty()
                && match pool {
                    ReferencePool::Experts => serves_as_expert(c),
                    ReferencePool::Successes => c.success,
                    ReferencePool::Auto if labelled.contains(c.task.as_str()) => {
                        serves_as_expert(c)
                    }
                    ReferencePool::Auto => c.success,
                }
        })
        .collect();
    let mut per_task: BTreeMap<&str, usize> = episodes
        .iter()
        .filter(|c| !c.task.is_empty())
        .map(|c| (c.task.as_str(), 0))
        .collect();
    for &e in &chosen {
        *per_task.entry(episodes[e].task.as_str()).or_default() += 1;
    }
    let mut report = PoolReport::default();
    for (task, n) in per_task {
        if n == 0 {
            report.without.push(task.to_string());
        } else if labelled.contains(task) && pool != ReferencePool::Successes {
            report.from_experts += 1;
        } else {
            report.from_successes += 1;
        }
    }
    (chosen, report)
}

impl References {
    /// The keyframes that episode `episode` of `task` in `scene` is scored against: those of
    /// the reference demo of the same task and scene, other than the episode itself, whose
    /// normalised start is nearest `start`. `None` where there is none (play, imported data, a
    /// task with a single clean demo): the episode then uses its own sub-goals.
    pub fn nearest(
        &self,
        episode: usize,
        task: &str,
        scene: SceneName,
        start: &[f32],
    ) -> Option<&Keyframes> {
        if task.is_empty() {
            return None;
        }
        self.demos
            .iter()
            .filter(|d| d.episode != episode && d.task == task && d.scene == scene)
            .map(|d| (crate::metrics::state_mse(&d.start, start), d))
            // The first of equally near demos, so the choice does not depend on float ties.
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, d)| &d.keyframes)
    }
}

/// Where a trajectory reaches a reference's keyframes, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Reached {
    /// Per step: how many keyframes were reached before it.
    pub before: Vec<usize>,
    /// The step at which each reached keyframe was reached (ascending).
    pub steps: Vec<usize>,
}

/// Walks the normalised states `norm` through `keyframes`: the next keyframe is reached at
/// the first step whose state lies within `tolerance` (mean squared difference) of it; one
/// keyframe per step at most.
pub fn reach(norm: &[Vec<f32>], keyframes: &[Vec<f32>], tolerance: f32) -> Reached {
    let mut before = Vec::with_capacity(norm.len());
    let mut steps = Vec::new();
    for (t, s) in norm.iter().enumerate() {
        before.push(steps.len());
        if let Some(next) = keyframes.get(steps.len())
            && crate::metrics::state_mse(s, next) <= tolerance
        {
            steps.push(t);
        }
    }
    Reached { before, steps }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn demo(episode: usize, task: &str, scene: SceneName, start: f32) -> ReferenceDemo {
        ReferenceDemo {
            episode,
            task: task.into(),
            scene,
            start: vec![start],
            keyframes: Keyframes {
                states: vec![vec![episode as f32]],
                frames: Vec::new(),
            },
        }
    }

    #[test]
    fn the_nearest_demo_of_the_task_and_scene_serves_and_never_the_episode_itself() {
        let refs = References {
            demos: vec![
                demo(0, "open_drawer", SceneName::A, 0.0),
                demo(1, "open_drawer", SceneName::A, 1.0),
                demo(2, "close_drawer", SceneName::A, 0.9),
                demo(3, "open_drawer", SceneName::D, 0.9),
            ],
        };
        let id = |k: Option<&Keyframes>| k.map(|k| k.states[0][0] as usize);
        assert_eq!(
            id(refs.nearest(9, "open_drawer", SceneName::A, &[0.8])),
            Some(1)
        );
        assert_eq!(
            id(refs.nearest(1, "open_drawer", SceneName::A, &[0.8])),
            Some(0)
        );
        assert_eq!(
            id(refs.nearest(9, "open_drawer", SceneName::D, &[0.0])),
            Some(3)
        );
        assert_eq!(refs.nearest(3, "open_drawer", SceneName::D, &[0.0]), None);
        assert_eq!(refs.nearest(9, "", SceneName::A, &[0.0]), None);
        assert_eq!(refs.nearest(9, "turn_on_led", SceneName::A, &[0.0]), None);
    }

    #[test]
    fn a_task_without_labelled_demos_draws_its_references_from_its_successes() {
        let c = |task: &str, labelled_expert: bool, success: bool| Candidate {
            task: task.into(),
            labelled_expert,
            success,
        };
        let eps = [
            c("open_drawer", true, true),
            c("open_drawer", false, true),
            c("open_drawer", true, false),
            c("pick up the cup", false, true),
            c("pick up the cup", false, false),
            c("pick up the cup", false, true),
            c("wipe the table", false, false),
            c("", false, true),
        ];
        let (auto, report) = choose(ReferencePool::Auto, &eps);
        assert_eq!(auto, vec![0, 3, 5]);
        assert_eq!(
            report,
            PoolReport {
                from_experts: 1,
                from_successes: 1,
                without: vec!["wipe the table".into()],
            }
        );
        assert_eq!(choose(ReferencePool::Experts, &eps).0, vec![0]);
        let (successes, report) = choose(ReferencePool::Successes, &eps);
        assert_eq!(successes, vec![0, 1, 3, 5]);
        assert_eq!((report.from_experts, report.from_successes), (0, 2));
        // The simulator's task id names the task; a robot's own data, the instruction.
        let meta = EpisodeMeta {
            sim_task: "open_drawer".into(),
            ..EpisodeMeta::default()
        };
        assert_eq!(task_of(&meta, "open the drawer"), "open_drawer");
        assert_eq!(
            task_of(&EpisodeMeta::default(), "open the drawer"),
            "open the drawer"
        );
    }

    #[test]
    fn keyframes_are_reached_in_order_within_the_tolerance() {
        let norm: Vec<Vec<f32>> = [0.0, 2.0, 1.05, 2.0, 3.0, 2.0]
            .iter()
            .map(|x| vec![*x])
            .collect();
        // Keyframe 2.0 is passed at step 1 before keyframe 1.0 is reached: it does not count
        // until keyframe 1.0 has been (step 2).
        let r = reach(&norm, &[vec![1.0], vec![2.0], vec![5.0]], 0.01);
        assert_eq!(r.steps, vec![2, 3]);
        assert_eq!(r.before, vec![0, 0, 0, 1, 2, 2]);
        assert_eq!(reach(&norm, &[vec![1.0]], 0.001).steps, Vec::<usize>::new());
    }
}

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
//! [`SubgoalSource::Reference`]: reinbot_core::SubgoalSource::Reference

use reinbot_core::{Image, SceneName, Source};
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

impl References {
    /// Whether an episode can serve as a reference: a clean (noise-free), successful expert
    /// demo of a known task.
    pub fn serves(meta: &EpisodeMeta) -> bool {
        meta.source == Source::Expert
            && meta.success
            && meta.noise == 0.0
            && !meta.sim_task.is_empty()
    }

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

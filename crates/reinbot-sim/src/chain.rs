//! The CALVIN evaluation protocol's task chains: sequences of five tasks whose preconditions
//! hold one after another from a sampled start state, no task category repeated.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::layout::{Layout, SceneName};
use crate::scene::BlockId;
use crate::state::{InitialState, Place, Symbolic};
use crate::tasks::Task;

/// A start state and the tasks to do from it, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Chain {
    pub initial: InitialState,
    pub tasks: Vec<Task>,
}

/// The symbolic state a start state realises.
pub fn symbolic_of(initial: &InitialState) -> Symbolic {
    let mut blocks = [Place::Table; 3];
    if let Some((top, bottom)) = initial.stack {
        blocks[top] = Place::On(BlockId::ALL[bottom]);
    }
    Symbolic {
        drawer_open: initial.drawer_open,
        slider_right: initial.slider_right,
        led: initial.led,
        bulb: initial.bulb,
        blocks,
    }
}

/// A random chain of `len` tasks feasible from `start`, or `None` when there is none.
/// Depth-first over shuffled candidates, so every feasible chain can come out.
pub fn sample_chain(
    rng: &mut ChaCha8Rng,
    start: &Symbolic,
    tasks: &[Task],
    len: usize,
) -> Option<Vec<Task>> {
    fn extend(
        rng: &mut ChaCha8Rng,
        state: &Symbolic,
        tasks: &[Task],
        len: usize,
        chain: &mut Vec<Task>,
    ) -> bool {
        if chain.len() == len {
            return true;
        }
        let mut candidates: Vec<Task> = tasks
            .iter()
            .copied()
            .filter(|t| t.precondition_failure(state).is_none())
            .filter(|t| chain.iter().all(|c| c.category() != t.category()))
            .collect();
        candidates.shuffle(rng);
        for t in candidates {
            chain.push(t);
            if extend(rng, &t.effect(state), tasks, len, chain) {
                return true;
            }
            chain.pop();
        }
        false
    }
    let mut chain = Vec::with_capacity(len);
    extend(rng, start, tasks, len, &mut chain).then_some(chain)
}

/// Draws seeded chains: chain `i` of seed `s` is always the same.
#[derive(Debug, Clone)]
pub struct ChainSampler {
    pub seed: u64,
    pub len: usize,
    pub distractors: usize,
    pub tasks: Vec<Task>,
    /// Where blocks may start (the scene's block region).
    pub layout: &'static Layout,
}

impl ChainSampler {
    pub fn new(seed: u64, distractors: usize) -> Self {
        Self {
            seed,
            len: 5,
            distractors,
            tasks: Task::all(),
            layout: Layout::of(SceneName::A),
        }
    }

    /// The same chains' tasks, with start states drawn in `scene`'s layout.
    pub fn in_scene(mut self, scene: SceneName) -> Self {
        self.layout = Layout::of(scene);
        self
    }

    /// Chains of `len` tasks (CALVIN: 5) drawn from `tasks` only (empty: all). Errors when
    /// the tasks cannot make such chains (a chain repeats no task category, so `len`
    /// categories must be feasible one after another).
    pub fn with_tasks(
        seed: u64,
        distractors: usize,
        tasks: &[Task],
        len: usize,
    ) -> Result<Self, String> {
        let mut sampler = Self::new(seed, distractors);
        if !(1..=5).contains(&len) {
            return Err(format!("chains have 1 to 5 tasks, not {len}"));
        }
        sampler.len = len;
        if tasks.is_empty() {
            return Ok(sampler);
        }
        sampler.tasks = tasks.to_vec();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let feasible = (0..200).any(|_| {
            let initial = InitialState::sample(&mut rng, sampler.layout, distractors);
            sample_chain(
                &mut rng,
                &symbolic_of(&initial),
                &sampler.tasks,
                sampler.len,
            )
            .is_some()
        });
        if !feasible {
            let names: Vec<String> = tasks.iter().map(Task::name).collect();
            return Err(format!(
                "the tasks [{}] make no chain of {} from 200 sampled start states; \
                 chains need {} task categories that can follow one another",
                names.join(", "),
                sampler.len,
                sampler.len
            ));
        }
        Ok(sampler)
    }

    pub fn chain(&self, index: u64) -> Chain {
        let mut rng =
            ChaCha8Rng::seed_from_u64(self.seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        loop {
            let initial = InitialState::sample(&mut rng, self.layout, self.distractors);
            if let Some(tasks) =
                sample_chain(&mut rng, &symbolic_of(&initial), &self.tasks, self.len)
            {
                return Chain { initial, tasks };
            }
        }
    }

    pub fn chains(&self, n: u64) -> Vec<Chain> {
        (0..n).map(|i| self.chain(i)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chains_in_a_scene_start_with_the_blocks_in_its_block_region() {
        for &scene in SceneName::ALL {
            let layout = Layout::of(scene);
            let sampler = ChainSampler::new(5, 0).in_scene(scene);
            for i in 0..20 {
                for b in sampler.chain(i).initial.blocks {
                    let inside = (layout.block_region_x[0]..=layout.block_region_x[1])
                        .contains(&b[0])
                        && (layout.block_region_y[0]..=layout.block_region_y[1]).contains(&b[1]);
                    assert!(inside, "scene {scene}, chain {i}: block at {b:?}");
                }
            }
        }
    }

    #[test]
    fn a_task_subset_gives_chains_of_those_tasks_or_an_error() {
        let names = crate::tasks::ARTICULATED;
        let sampler = ChainSampler::with_tasks(1, 0, &names, 5).unwrap();
        for chain in sampler.chains(50) {
            assert_eq!(chain.tasks.len(), 5);
            assert!(chain.tasks.iter().all(|t| names.contains(t)), "{chain:?}");
        }
        let few = [Task::OpenDrawer, Task::TurnOnLed];
        let single = ChainSampler::with_tasks(1, 0, &few[1..], 1).unwrap();
        assert!(
            single
                .chains(10)
                .iter()
                .all(|c| c.tasks == [Task::TurnOnLed])
        );
        let err = ChainSampler::with_tasks(1, 0, &few, 5).unwrap_err();
        assert!(err.contains("no chain of 5"), "{err}");
    }

    #[test]
    fn chains_are_feasible_and_repeat_no_category() {
        let sampler = ChainSampler::new(3, 0);
        for chain in sampler.chains(200) {
            let tasks = &chain.tasks;
            assert_eq!(tasks.len(), 5);
            let mut state = symbolic_of(&chain.initial);
            for (i, t) in tasks.iter().enumerate() {
                assert!(
                    t.precondition_failure(&state).is_none(),
                    "{:?} step {i}",
                    chain.tasks
                );
                for u in &tasks[..i] {
                    assert_ne!(u.category(), t.category());
                }
                state = t.effect(&state);
            }
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_chains_and_another_seed_others() {
        let a = ChainSampler::new(11, 0).chains(20);
        assert_eq!(a, ChainSampler::new(11, 0).chains(20));
        assert_ne!(a, ChainSampler::new(12, 0).chains(20));
    }
}

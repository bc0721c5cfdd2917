//! A data-parallel training step on the CPU: the batch split into shards, each shard's
//! forward and backward on its own thread (on a copy of the network whose parameters are fresh
//! autodiff leaves, so that the shards' graphs are disjoint), the gradients summed.
//!
//! Most of Burn's CPU kernels other than the matrix multiply run on one thread, so one
//! forward/backward keeps ~1.1 cores busy; shards keep every core busy. Each shard divides its
//! loss sums by the whole batch's counts ([`Denominators`]), so the shards' losses add up to
//! the whole batch's loss and their gradients to its gradient: the same step as one thread,
//! up to the order of float additions. A shard may run its part in micro-batches one after
//! another ([`StepPlan::micro_batch`]) to bound the memory the graphs hold. Dropout masks are
//! drawn from one stream per shard ([`crate::random::with_stream`]), so a run is reproducible
//! for a given plan.

use std::ops::Range;

use burn::module::{Module, ModuleMapper, Param};
use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::prelude::*;
use burn::tensor::kind::Basic;
use rayon::prelude::*;

use crate::ModelError;
use crate::batch::{FrameInput, TrainBatch};
use crate::loss::{Denominators, Targets};
use crate::model::{Act, Observations, ReinboT};
use crate::random::with_stream;
use crate::text::LanguageInput;

/// The loss terms of a step (as [`crate::loss::Losses::values`] names them) and the gradient.
pub struct StepGradients {
    pub values: Vec<(&'static str, f32)>,
    pub grads: GradientsParams,
}

/// Re-roots every parameter as a new autodiff leaf with the same id and value. Unlike
/// `Module::fork`, whose `to_device` records a step on the original leaf that no backward pass
/// ever consumes (Burn's autodiff then keeps it, and with one fork per step each step got
/// slower than the last: 791 → 468 samples/s over 600 tiny steps), this records nothing.
struct FreshLeaves;

impl ModuleMapper for FreshLeaves {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        param.map(|t| {
            let trainable = t.is_require_grad();
            let leaf = Tensor::from_inner(t.inner());
            if trainable { leaf.require_grad() } else { leaf }
        })
    }
}

/// `n` items split into `shards` contiguous ranges whose sizes differ by at most one.
pub fn shard_ranges(n: usize, shards: usize) -> Vec<Range<usize>> {
    let shards = shards.clamp(1, n.max(1));
    (0..shards)
        .map(|i| (i * n / shards)..((i + 1) * n / shards))
        .filter(|r| !r.is_empty())
        .collect()
}

/// The most shards a step may use and still be the whole batch's step: advantage weights are
/// standardised over the batch, which a shard (or a micro-batch) cannot see.
pub fn usable_shards(net: &ReinboT, shards: usize) -> usize {
    if needs_whole_batch(net) {
        1
    } else {
        shards.max(1)
    }
}

fn needs_whole_batch(net: &ReinboT) -> bool {
    net.config().loss.advantage_beta > 0.0
}

/// How a step's batch is spread: over `shards` threads at once, each running its part in
/// pieces of at most `micro_batch` windows one after another (gradients summed), so that the
/// autodiff graphs held at once cover `shards × micro_batch` windows, not the batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepPlan {
    pub shards: usize,
    /// None: each shard in one piece.
    pub micro_batch: Option<usize>,
}

impl StepPlan {
    pub fn threads(shards: usize) -> Self {
        Self {
            shards,
            micro_batch: None,
        }
    }
}

/// Forward, loss and backward of `batch` as `plan` spreads it, with the forward pass's
/// randomness drawn from `seed`. The summed loss values and the gradient of the whole batch.
pub fn loss_and_gradients(
    net: &ReinboT,
    batch: &TrainBatch,
    plan: StepPlan,
    seed: u64,
) -> Result<StepGradients, ModelError> {
    let den = Denominators::of(&batch.targets);
    let n = batch.batch_size();
    let ranges = shard_ranges(n, usable_shards(net, plan.shards));
    // One shard: its pieces in order on this thread, one autodiff graph at a time.
    let run = |net: &ReinboT, part: &TrainBatch, seed: u64| {
        with_stream(seed, || -> Result<_, ModelError> {
            let size = part.batch_size();
            let micro = plan.micro_batch.filter(|_| !needs_whole_batch(net));
            let pieces = size.div_ceil(micro.unwrap_or(size).max(1));
            let mut values: Vec<(&'static str, f32)> = Vec::new();
            let mut accumulator = GradientsAccumulator::<ReinboT>::new();
            for r in shard_ranges(size, pieces) {
                let piece = if pieces == 1 {
                    part.clone()
                } else {
                    part.shard(r)
                };
                let (losses, _) = net.loss_over(&piece, &den)?;
                add_values(&mut values, losses.values());
                let grads = GradientsParams::from_grads(losses.total.backward(), net);
                if pieces == 1 {
                    return Ok((values, grads));
                }
                accumulator.accumulate(net, grads);
            }
            Ok((values, accumulator.grads()))
        })
    };
    if ranges.len() <= 1 {
        let (values, grads) = run(net, batch, seed)?;
        return Ok(StepGradients { values, grads });
    }
    let parts: Vec<(ReinboT, TrainBatch, u64)> = ranges
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let shard_seed = seed ^ (i as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            // Shard 0 runs on the network's own parameters, the others on copies whose
            // parameters are fresh autodiff leaves, so that no two graphs share a node.
            let local = if i == 0 {
                net.clone()
            } else {
                net.clone().map(&mut FreshLeaves)
            };
            (local, batch.shard(r.clone()), shard_seed)
        })
        .collect();
    let results: Vec<_> = parts
        .into_par_iter()
        .map(|(local, part, s)| run(&local, &part, s))
        .collect::<Result<_, _>>()?;
    let mut values: Vec<(&'static str, f32)> = Vec::new();
    let mut accumulator = GradientsAccumulator::<ReinboT>::new();
    for (shard_values, grads) in results {
        add_values(&mut values, shard_values);
        accumulator.accumulate(net, grads);
    }
    Ok(StepGradients {
        values,
        grads: accumulator.grads(),
    })
}

/// Adds one piece's loss values to the running sums (every term, `rtg_weighted` included, is
/// linear in the piece's sums, so the sums are the whole batch's values).
fn add_values(sums: &mut Vec<(&'static str, f32)>, piece: Vec<(&'static str, f32)>) {
    if sums.is_empty() {
        *sums = piece;
    } else {
        for ((_, sum), (_, v)) in sums.iter_mut().zip(piece) {
            *sum += v;
        }
    }
}

/// [`ReinboT::act`] for a batch of slots split into `shards` contiguous parts, each on its own
/// thread (inference holds no autodiff graph, so the threads share the network). Acting rows are
/// independent, so this is `act` on the whole batch up to the order of float additions in the
/// matrix multiplies.
pub fn act_in_shards(net: &ReinboT, obs: &Observations, shards: usize) -> Result<Act, ModelError> {
    let n = obs.valid.dims()[0];
    let ranges = shard_ranges(n, shards);
    if ranges.len() <= 1 {
        return net.act(obs);
    }
    let acts: Vec<Act> = ranges
        .into_par_iter()
        .map(|r| net.act(&obs.rows(&r)))
        .collect::<Result<_, _>>()?;
    let rtg = acts
        .iter()
        .map(|a| a.rtg.clone())
        .collect::<Option<Vec<_>>>()
        .map(|parts| Tensor::cat(parts, 0));
    let (arm, gripper_open): (Vec<_>, Vec<_>) =
        acts.into_iter().map(|a| (a.arm, a.gripper_open)).unzip();
    Ok(Act {
        arm: Tensor::cat(arm, 0),
        gripper_open: Tensor::cat(gripper_open, 0),
        rtg,
    })
}

impl LanguageInput {
    /// The batch rows `r` (word ids or sentence features).
    pub fn rows(&self, r: &Range<usize>) -> LanguageInput {
        match self {
            LanguageInput::Words(w) => LanguageInput::Words(rows(w, r)),
            LanguageInput::Features(f) => LanguageInput::Features(rows(f, r)),
        }
    }
}

impl Observations {
    /// The slots `r` of the batch (every tensor's first axis).
    pub fn rows(&self, r: &Range<usize>) -> Observations {
        Observations {
            language: self.language.rows(r),
            state_arm: rows(&self.state_arm, r),
            gripper_open: rows(&self.gripper_open, r),
            scene: self.scene.as_ref().map(|s| rows(s, r)),
            frames: self.frames.iter().map(|f| rows(f, r)).collect(),
            valid: rows(&self.valid, r),
        }
    }
}

fn rows<const D: usize, K: Basic>(x: &Tensor<D, K>, r: &Range<usize>) -> Tensor<D, K> {
    x.clone().narrow(0, r.start, r.len())
}

impl TrainBatch {
    /// The windows `r` of the batch (every tensor's first axis; the CVAE noise's `b·t` rows).
    pub fn shard(&self, r: Range<usize>) -> TrainBatch {
        let t = self.targets.valid.dims()[1];
        let steps = (r.start * t)..(r.end * t);
        let y = &self.targets;
        TrainBatch {
            language: self.language.rows(&r),
            state_arm: rows(&self.state_arm, &r),
            gripper_open: rows(&self.gripper_open, &r),
            scene: self.scene.as_ref().map(|s| rows(s, &r)),
            frames: self
                .frames
                .iter()
                .map(|f| match f {
                    FrameInput::Images(x) => FrameInput::Images(rows(x, &r)),
                    FrameInput::Features(x) => FrameInput::Features(rows(x, &r)),
                })
                .collect(),
            targets: Targets {
                valid: rows(&y.valid, &r),
                rtg: y.rtg.as_ref().map(|x| rows(x, &r)),
                rtg_scale: y.rtg_scale,
                outcome: y.outcome.as_ref().map(|x| rows(x, &r)),
                arm: rows(&y.arm, &r),
                gripper_open: rows(&y.gripper_open, &r),
                chunk_present: rows(&y.chunk_present, &r),
                future: y.future.iter().map(|x| rows(x, &r)).collect(),
                future_present: rows(&y.future_present, &r),
                action_weight: y.action_weight.as_ref().map(|x| rows(x, &r)),
            },
            style_noise: self.style_noise.as_ref().map(|x| rows(x, &steps)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_the_batch_in_order_with_sizes_within_one() {
        assert_eq!(shard_ranges(8, 2), vec![0..4, 4..8]);
        assert_eq!(shard_ranges(7, 3), vec![0..2, 2..4, 4..7]);
        assert_eq!(shard_ranges(1, 4), vec![0..1]);
        assert_eq!(shard_ranges(5, 0), vec![0..5]);
    }
}

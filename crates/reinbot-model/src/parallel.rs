//! A data-parallel training step on the CPU: the batch split into shards, each shard's
//! forward and backward on its own thread (a fork of the network, so that the shards' autodiff
//! graphs are disjoint), the gradients summed.
//!
//! Most of Burn's CPU kernels other than the matrix multiply run on one thread, so one
//! forward/backward keeps ~1.1 cores busy; shards keep every core busy. Each shard divides its
//! loss sums by the whole batch's counts ([`Denominators`]), so the shards' losses add up to
//! the whole batch's loss and their gradients to its gradient: the same step as one thread,
//! up to the order of float additions. Dropout masks are drawn from one stream per shard
//! ([`crate::random::with_stream`]), so a run is reproducible for a given shard count.

use std::ops::Range;

use burn::module::Module;
use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::prelude::*;
use burn::tensor::kind::Basic;
use rayon::prelude::*;

use crate::ModelError;
use crate::batch::{FrameInput, TrainBatch};
use crate::loss::{Denominators, Targets, reinbot_loss_over};
use crate::model::ReinboT;
use crate::random::with_stream;
use crate::text::LanguageInput;

/// The loss terms of a step (as [`crate::loss::Losses::values`] names them) and the gradient.
pub struct StepGradients {
    pub values: Vec<(&'static str, f32)>,
    pub grads: GradientsParams,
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
/// standardised over the batch, which a shard cannot see.
pub fn usable_shards(net: &ReinboT, shards: usize) -> usize {
    if net.config().loss.advantage_beta > 0.0 {
        1
    } else {
        shards.max(1)
    }
}

/// Forward, loss and backward of `batch` over up to `shards` threads, with the forward pass's
/// randomness drawn from `seed`. The summed loss values and the gradient of the whole batch.
pub fn loss_and_gradients(
    net: &ReinboT,
    batch: &TrainBatch,
    shards: usize,
    seed: u64,
) -> Result<StepGradients, ModelError> {
    let den = Denominators::of(&batch.targets);
    let ranges = shard_ranges(batch.batch_size(), usable_shards(net, shards));
    let run = |net: &ReinboT, part: &TrainBatch, seed: u64| {
        with_stream(seed, || -> Result<_, ModelError> {
            let obs = net.observations(part);
            let cfg = net.config();
            let value = cfg
                .rtg
                .as_ref()
                .and_then(|r| part.targets.value(r.conditioning));
            let out = net.forward(&obs, &part.chunks(), value)?;
            let losses = reinbot_loss_over(cfg, &cfg.loss, &out, &part.targets, &den);
            let values = losses.values();
            let grads = GradientsParams::from_grads(losses.total.backward(), net);
            Ok((values, grads))
        })
    };
    if ranges.len() <= 1 {
        let (values, grads) = run(net, batch, seed)?;
        return Ok(StepGradients { values, grads });
    }
    let device = batch.state_arm.device();
    let parts: Vec<(ReinboT, TrainBatch, u64)> = ranges
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let shard_seed = seed ^ (i as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            (
                net.clone().fork(&device),
                batch.shard(r.clone()),
                shard_seed,
            )
        })
        .collect();
    let results: Vec<_> = parts
        .into_par_iter()
        .map(|(local, part, s)| run(&local, &part, s))
        .collect::<Result<_, _>>()?;
    let mut values: Vec<(&'static str, f32)> = Vec::new();
    let mut accumulator = GradientsAccumulator::<ReinboT>::new();
    for (shard_values, grads) in results {
        if values.is_empty() {
            values = shard_values;
        } else {
            for ((_, sum), (_, v)) in values.iter_mut().zip(shard_values) {
                *sum += v;
            }
        }
        accumulator.accumulate(net, grads);
    }
    // `rtg_weighted` is λ·rtg of the sums, which is the sum of the shards' — linear like the rest.
    Ok(StepGradients {
        values,
        grads: accumulator.grads(),
    })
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
            language: match &self.language {
                LanguageInput::Words(w) => LanguageInput::Words(rows(w, &r)),
                LanguageInput::Features(f) => LanguageInput::Features(rows(f, &r)),
            },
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

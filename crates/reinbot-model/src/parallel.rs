//! A data-parallel training step: the batch split into shards, each shard's forward and
//! backward on its own thread (on a copy of the network whose parameters are fresh autodiff
//! leaves, so that the shards' graphs are disjoint), the gradients summed. On the CPU the
//! shards share the device; given several devices ([`StepPlan::devices`]), shard i runs on
//! device i and its gradient is moved to the first, which holds the parameters.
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
/// With `device`, the leaves are made on that (plain) device instead.
struct FreshLeaves<'a> {
    device: Option<&'a Device>,
}

impl ModuleMapper for FreshLeaves<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        param.map(|t| {
            let trainable = t.is_require_grad();
            let value = match self.device {
                Some(device) => t.inner().to_device(device),
                None => t.inner(),
            };
            let leaf = Tensor::from_inner(value);
            if trainable { leaf.require_grad() } else { leaf }
        })
    }
}

/// The network on `device`: on an autodiff device (from one), each parameter a fresh leaf
/// that keeps its trainability; on a plain device, the inference copy. The identity when it
/// is there already.
pub fn move_to(net: ReinboT, device: &Device) -> ReinboT {
    if net.devices().first() == Some(device) {
        return net;
    }
    if !device.is_autodiff() {
        return net.valid().to_device(device);
    }
    let plain = device.clone().inner();
    net.map(&mut FreshLeaves {
        device: Some(&plain),
    })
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
#[derive(Debug, Clone, PartialEq)]
pub struct StepPlan {
    /// Threads on the network's device when that is the CPU (a GPU takes the batch at once).
    pub shards: usize,
    /// None: each shard in one piece.
    pub micro_batch: Option<usize>,
    /// Autodiff devices, one shard each, the network's own first; replaces `shards` when it
    /// holds more than one (a device may be listed twice: two shards on it).
    pub devices: Vec<Device>,
}

impl StepPlan {
    pub fn threads(shards: usize) -> Self {
        Self {
            shards,
            micro_batch: None,
            devices: Vec::new(),
        }
    }

    /// The shards this plan splits a batch of `net` into, one per device where it lists several.
    fn shard_count(&self, net: &ReinboT) -> Result<usize, ModelError> {
        if self.devices.len() > 1 {
            if needs_whole_batch(net) {
                return Err(ModelError::Config {
                    field: "loss.advantage_beta".into(),
                    message: "advantage weights are standardised over the whole batch, which a \
                              device's shard cannot see: train on one device"
                        .into(),
                });
            }
            return Ok(self.devices.len());
        }
        let on_cpu = net.devices().first().is_none_or(crate::device::is_cpu);
        Ok(if on_cpu {
            usable_shards(net, self.shards)
        } else {
            1
        })
    }
}

/// Forward, loss and backward of `batch` as `plan` spreads it, with the forward pass's
/// randomness drawn from `seed`. The summed loss values and the gradient of the whole batch.
pub fn loss_and_gradients(
    net: &ReinboT,
    batch: &TrainBatch,
    plan: &StepPlan,
    seed: u64,
) -> Result<StepGradients, ModelError> {
    let den = Denominators::of(&batch.targets);
    let n = batch.batch_size();
    let ranges = shard_ranges(n, plan.shard_count(net)?);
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
    let on_devices = plan.devices.len() > 1;
    let parts: Vec<(ReinboT, TrainBatch, u64)> = ranges
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let shard_seed = seed ^ (i as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            let device = on_devices.then(|| &plan.devices[i]);
            // Shard 0 runs on the network's own parameters, the others on copies whose
            // parameters are fresh autodiff leaves, so that no two graphs share a node.
            let local = if i == 0 {
                net.clone()
            } else {
                let plain = device.map(|d| d.clone().inner());
                net.clone().map(&mut FreshLeaves {
                    device: plain.as_ref(),
                })
            };
            let part = batch.part(r.clone(), device.filter(|_| i > 0));
            (local, part, shard_seed)
        })
        .collect();
    let results: Vec<_> = parts
        .into_par_iter()
        .map(|(local, part, s)| run(&local, &part, s))
        .collect::<Result<_, _>>()?;
    let main = on_devices.then(|| plan.devices[0].clone().inner());
    let mut values: Vec<(&'static str, f32)> = Vec::new();
    let mut accumulator = GradientsAccumulator::<ReinboT>::new();
    for (shard_values, grads) in results {
        add_values(&mut values, shard_values);
        let grads = match &main {
            Some(device) => grads.to_device(device, net),
            None => grads,
        };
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
        self.part(r, None)
    }

    /// The batch on `device`.
    pub fn to_device(&self, device: &Device) -> TrainBatch {
        self.part(0..self.batch_size(), Some(device))
    }

    /// [`Self::shard`], moved to `device` where one is given.
    fn part(&self, r: Range<usize>, device: Option<&Device>) -> TrainBatch {
        let t = self.targets.valid.dims()[1];
        let steps = (r.start * t)..(r.end * t);
        let y = &self.targets;
        TrainBatch {
            language: match self.language.rows(&r) {
                LanguageInput::Words(w) => LanguageInput::Words(moved(w, device)),
                LanguageInput::Features(f) => LanguageInput::Features(moved(f, device)),
            },
            state_arm: pick(&self.state_arm, &r, device),
            gripper_open: pick(&self.gripper_open, &r, device),
            scene: self.scene.as_ref().map(|s| pick(s, &r, device)),
            frames: self
                .frames
                .iter()
                .map(|f| match f {
                    FrameInput::Images(x) => FrameInput::Images(pick(x, &r, device)),
                    FrameInput::Features(x) => FrameInput::Features(pick(x, &r, device)),
                })
                .collect(),
            targets: Targets {
                valid: pick(&y.valid, &r, device),
                rtg: y.rtg.as_ref().map(|x| pick(x, &r, device)),
                rtg_scale: y.rtg_scale,
                outcome: y.outcome.as_ref().map(|x| pick(x, &r, device)),
                arm: pick(&y.arm, &r, device),
                gripper_open: pick(&y.gripper_open, &r, device),
                chunk_present: pick(&y.chunk_present, &r, device),
                future: y.future.iter().map(|x| pick(x, &r, device)).collect(),
                future_present: pick(&y.future_present, &r, device),
                action_weight: y.action_weight.as_ref().map(|x| pick(x, &r, device)),
                advantage: y.advantage,
            },
            style_noise: self.style_noise.as_ref().map(|x| pick(x, &steps, device)),
        }
    }
}

/// The rows `r` of `x`, on `device` where one is given.
fn pick<const D: usize, K: Basic>(
    x: &Tensor<D, K>,
    r: &Range<usize>,
    device: Option<&Device>,
) -> Tensor<D, K> {
    moved(rows(x, r), device)
}

fn moved<const D: usize, K: Basic>(x: Tensor<D, K>, device: Option<&Device>) -> Tensor<D, K> {
    match device {
        Some(d) => x.to_device(d),
        None => x,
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

//! Random numbers drawn inside the training forward pass: dropout masks, value dropout.
//!
//! Burn's `Dropout` draws every mask element from its ChaCha generator one at a time, which was
//! 17% of a `small` training step (13 M draws); here a mask is made from one seed with a
//! counter-based generator, in parallel chunks, 16 bits per element. The seed comes from the
//! calling thread's stream when one is set ([`with_stream`]: data-parallel shards, each with
//! its own) and otherwise from Burn's device generator, so `device.seed(s)` still fixes it.

use std::cell::Cell;

use burn::module::Param;
use burn::nn::Dropout;
use burn::prelude::*;
use burn::tensor::Distribution;
use rayon::prelude::*;

thread_local! {
    static STREAM: Cell<Option<u64>> = const { Cell::new(None) };
}

/// Runs `f` with this thread's forward-pass randomness drawn from `seed` instead of the device
/// generator; the previous stream (or none) is restored afterwards.
pub fn with_stream<R>(seed: u64, f: impl FnOnce() -> R) -> R {
    let previous = STREAM.with(|s| s.replace(Some(seed)));
    let out = f();
    STREAM.with(|s| s.set(previous));
    out
}

/// SplitMix64's output function: a bijective mix of a 64-bit counter.
pub(crate) fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The next seed: from the thread's stream, or two draws of the device generator.
fn next_seed(device: &Device) -> u64 {
    let from_stream = STREAM.with(|s| {
        s.get().map(|state| {
            let next = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            s.set(Some(next));
            mix(next)
        })
    });
    from_stream.unwrap_or_else(|| {
        let words = Tensor::<1>::random([2], Distribution::Uniform(0.0, 1.0), device)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap_or_default();
        mix(words
            .iter()
            .fold(0u64, |acc, &w| (acc << 24) ^ (w * 16_777_216.0) as u64))
    })
}

/// Elements per parallel chunk of a mask (a multiple of 4: one 64-bit draw serves 4 elements).
const CHUNK: usize = 1 << 14;

/// `n` values, each `scale` with probability `keep` and 0 otherwise, from `seed`.
pub fn keep_mask_values(n: usize, keep: f64, scale: f32, seed: u64) -> Vec<f32> {
    let threshold = (keep * 65536.0).round().clamp(0.0, 65536.0) as u32;
    let mut values = vec![0.0f32; n];
    values
        .par_chunks_mut(CHUNK)
        .enumerate()
        .for_each(|(c, chunk)| {
            let base = mix(seed ^ mix(c as u64 + 1));
            for (i, quad) in chunk.chunks_mut(4).enumerate() {
                let bits = mix(base.wrapping_add(i as u64));
                for (j, v) in quad.iter_mut().enumerate() {
                    let draw = ((bits >> (16 * j)) & 0xffff) as u32;
                    *v = if draw < threshold { scale } else { 0.0 };
                }
            }
        });
    values
}

/// A tensor of 1 with probability `keep` and 0 otherwise, from this thread's stream.
pub fn bernoulli<const D: usize>(shape: [usize; D], keep: f64, device: &Device) -> Tensor<D> {
    let n = shape.iter().product();
    let values = keep_mask_values(n, keep, 1.0, next_seed(device));
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// Burn's dropout (the same module and flags: off outside autodiff, when frozen, at p = 0),
/// with the mask made by [`keep_mask_values`].
pub fn dropout<const D: usize>(module: &Dropout, input: Tensor<D>) -> Tensor<D> {
    let device = input.device();
    if !module.training.is_enabled() || !device.is_autodiff() || module.prob == 0.0 {
        return input;
    }
    let keep = 1.0 - module.prob;
    let shape = input.shape();
    let values = keep_mask_values(
        shape.num_elements(),
        keep,
        (1.0 / keep) as f32,
        next_seed(&device),
    );
    let mask = Tensor::<D>::from_data(TensorData::new(values, shape), &device);
    input * mask
}

/// A parameter initialised from N(0, std²), as GR-1 initialises its query tokens.
pub(crate) fn normal_param<const D: usize>(
    shape: [usize; D],
    std: f64,
    device: &Device,
) -> Param<Tensor<D>> {
    Param::from_tensor(Tensor::random(
        shape,
        Distribution::Normal(0.0, std),
        device,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mask_keeps_its_fraction_scaled_and_is_fixed_by_its_seed() {
        let a = keep_mask_values(100_003, 0.9, 1.0 / 0.9, 7);
        assert_eq!(a, keep_mask_values(100_003, 0.9, 1.0 / 0.9, 7));
        assert_ne!(a, keep_mask_values(100_003, 0.9, 1.0 / 0.9, 8));
        let kept = a.iter().filter(|&&v| v > 0.0).count() as f64 / a.len() as f64;
        assert!((kept - 0.9).abs() < 0.005, "kept {kept}");
        assert!(a.iter().all(|&v| v == 0.0 || (v - 1.0 / 0.9).abs() < 1e-6));
        // Chunks are independent draws, not one chunk repeated.
        assert_ne!(a[..CHUNK], a[CHUNK..2 * CHUNK]);
    }

    #[test]
    fn a_stream_fixes_the_seeds_drawn_inside_it_and_is_restored_after() {
        let device = Device::flex();
        let first = with_stream(3, || (next_seed(&device), next_seed(&device)));
        let again = with_stream(3, || (next_seed(&device), next_seed(&device)));
        assert_eq!(first, again);
        assert_ne!(first.0, first.1);
        assert_eq!(STREAM.with(|s| s.get()), None);
    }
}

//! Row-wise work of one forward pass split over two cores: layers call these, so they live
//! below the network (the training step's data parallelism is `parallel`'s).

use std::ops::Range;

use burn::prelude::*;

/// Tokens `r` (axis 1) of `x` [b, n, w]; all of them is `x` itself, so that a training graph
/// gets no slice node (another node would change the order in which autodiff sums the
/// gradients of a tensor read in several places).
pub fn token_rows(x: &Tensor<3>, r: Range<usize>) -> Tensor<3> {
    let [b, n, w] = x.dims();
    if r == (0..n) {
        return x.clone();
    }
    x.clone().slice([0..b, r, 0..w])
}

/// `f` over the rows (axis 1) of a tensor like `x` [b, n, w], in two halves on two threads,
/// each output joined along its rows: for row-wise work (norms, projections, MLPs) of a single
/// forward pass, which Burn's kernels alone keep on little more than one core. Only without
/// gradient, with at least 64 rows, and when not already on one of rayon's threads (batches
/// acted in shards keep every core busy already).
pub fn on_row_halves<const N: usize>(
    x: &Tensor<3>,
    f: impl Fn(Range<usize>) -> [Tensor<3>; N] + Sync,
) -> [Tensor<3>; N] {
    let n = x.dims()[1];
    let split = !x.device().is_autodiff()
        && n >= 64
        && rayon::current_num_threads() > 1
        && rayon::current_thread_index().is_none();
    if !split {
        return f(0..n);
    }
    let (a, b) = rayon::join(|| f(0..n / 2), || f(n / 2..n));
    let mut b = b.into_iter();
    a.map(|a| Tensor::cat(vec![a, b.next().expect("as many outputs")], 1))
}

//! Masked multi-head attention without gradient, on host memory: what every CPU forward pass
//! that needs no gradient runs (acting, serving, evaluation, a frozen ViT).
//!
//! Burn-flex's fused attention computes the two matrix products with gemm but masks,
//! exponentiates and normalises the scores one at a time with a scalar `exp`: at batch 1 in
//! `small` that loop was most of each attention call. Here the scores of a row are masked,
//! exponentiated (a vectorisable polynomial `exp`, within 2 ulp of libm's) and normalised as
//! whole slices, and the heads are read and written in place in the `[batch, tokens, heads ·
//! head_dim]` rows the projections produce, so no `swap_dims` copy is made either way. The
//! semantics are the fused kernel's: a blocked score weighs exactly 0, and a row with every key
//! blocked gives 0.

use rayon::prelude::*;

/// Below this many multiply-adds (both products, all heads) one thread does the whole call.
const PARALLEL_MACS: usize = 1 << 18;

/// One attention call's operands, rows of `heads · head_dim` values.
pub struct AttentionOperands<'a> {
    pub batch: usize,
    pub heads: usize,
    pub head_dim: usize,
    /// [batch, nq, heads · head_dim]
    pub queries: &'a [f32],
    pub nq: usize,
    /// [batch, nk, heads · head_dim] each.
    pub keys: &'a [f32],
    pub values: &'a [f32],
    pub nk: usize,
    /// [mask batch, nq, nk], true where a query may not read a key; the mask batch is 1
    /// (shared) or `batch`. None: every query reads every key.
    pub blocked: Option<&'a [bool]>,
    /// Each query's own key and value ([batch, nq, heads · head_dim]) read besides `keys`: the
    /// GPT layout's queries, which read the inputs and themselves only.
    pub own: Option<OwnKeys<'a>>,
    /// Scale of the scores, usually `1 / √head_dim`.
    pub scale: f32,
}

/// A key and value per query, with the queries whose own key is blocked (padded steps).
pub struct OwnKeys<'a> {
    pub keys: &'a [f32],
    pub values: &'a [f32],
    /// [batch, nq]; None: no query is padded.
    pub blocked: Option<&'a [bool]>,
}

/// `softmax(scale · q kᵀ, masked) v` per head; returns [batch, nq, heads · head_dim].
pub fn attention(ops: &AttentionOperands<'_>) -> Vec<f32> {
    let (b, h, d) = (ops.batch, ops.heads, ops.head_dim);
    let width = h * d;
    assert_eq!(ops.queries.len(), b * ops.nq * width, "queries' length");
    assert_eq!(ops.keys.len(), b * ops.nk * width, "keys' length");
    assert_eq!(ops.values.len(), b * ops.nk * width, "values' length");
    if let Some(m) = ops.blocked {
        let tile = ops.nq * ops.nk;
        assert!(m.len() == tile || m.len() == b * tile, "mask's length");
    }
    if let Some(own) = &ops.own {
        assert_eq!(own.keys.len(), b * ops.nq * width, "own keys' length");
        assert_eq!(own.values.len(), b * ops.nq * width, "own values' length");
        assert!(
            own.blocked.is_none_or(|p| p.len() == b * ops.nq),
            "own mask's length"
        );
    }
    let mut out = vec![0.0f32; b * ops.nq * width];
    if out.is_empty() {
        return out;
    }
    let pairs = b * h;
    let per_pair = ops.nq * d;
    let spans = KeySpans::of(ops);
    let run = |pair: usize, scratch: &mut Scratch| {
        let mut head_out = vec![0.0f32; per_pair];
        one_head(ops, &spans, pair / h, pair % h, scratch, &mut head_out);
        head_out
    };
    let heads_out: Vec<Vec<f32>> = if 2 * pairs * ops.nq * (ops.nk + 1) * d >= PARALLEL_MACS {
        (0..pairs)
            .into_par_iter()
            .map_init(Scratch::default, |s, pair| run(pair, s))
            .collect()
    } else {
        let mut scratch = Scratch::default();
        (0..pairs).map(|pair| run(pair, &mut scratch)).collect()
    };
    for (pair, head_out) in heads_out.iter().enumerate() {
        let (bi, hi) = (pair / h, pair % h);
        for (i, row) in head_out.chunks_exact(d).enumerate() {
            let at = (bi * ops.nq + i) * width + hi * d;
            out[at..at + d].copy_from_slice(row);
        }
    }
    out
}

/// Rows per block of queries whose scores are computed together.
const ROW_BLOCK: usize = 32;

/// For each block of [`ROW_BLOCK`] queries, the keys any of them may read, `lo..hi`: a causal
/// mask leaves the keys right of the block's last row out, which halves the work of both
/// products.
struct KeySpans {
    /// [mask batch][block]
    spans: Vec<Vec<(usize, usize)>>,
}

impl KeySpans {
    fn of(ops: &AttentionOperands<'_>) -> Self {
        let (nq, nk) = (ops.nq, ops.nk);
        let blocks = nq.div_ceil(ROW_BLOCK);
        if nk == 0 {
            // No keys to read: only a query's own key, if any.
            return Self {
                spans: vec![vec![(0, 0); blocks]],
            };
        }
        let Some(blocked) = ops.blocked else {
            return Self {
                spans: vec![vec![(0, nk); blocks]],
            };
        };
        let spans = blocked
            .chunks_exact(nq * nk)
            .map(|mask| {
                (0..blocks)
                    .map(|block| {
                        let rows = block * ROW_BLOCK..((block + 1) * ROW_BLOCK).min(nq);
                        let mut span = (nk, 0);
                        for row in mask[rows.start * nk..rows.end * nk].chunks_exact(nk) {
                            if let Some(first) = row.iter().position(|&b| !b) {
                                let last = row.iter().rposition(|&b| !b).unwrap_or(first);
                                span = (span.0.min(first), span.1.max(last + 1));
                            }
                        }
                        if span.0 >= span.1 { (0, 0) } else { span }
                    })
                    .collect()
            })
            .collect();
        Self { spans }
    }

    fn of_batch(&self, bi: usize) -> &[(usize, usize)] {
        &self.spans[if self.spans.len() == 1 { 0 } else { bi }]
    }
}

#[derive(Default)]
struct Scratch {
    /// [rows of a block, its span] scores, then weights.
    scores: Vec<f32>,
    /// [nq] each query's own score, then weight.
    own: Vec<f32>,
}

/// Head `hi` of batch row `bi` into `out` [nq, head_dim], a block of queries at a time.
fn one_head(
    ops: &AttentionOperands<'_>,
    spans: &KeySpans,
    bi: usize,
    hi: usize,
    s: &mut Scratch,
    out: &mut [f32],
) {
    let (nq, nk, d) = (ops.nq, ops.nk, ops.head_dim);
    let width = ops.heads * d;
    let q = &ops.queries[bi * nq * width + hi * d..];
    // Without keys (nk = 0) there is nothing to slice: empty views, never read.
    let k = ops.keys.get(bi * nk * width + hi * d..).unwrap_or(&[]);
    let v = ops.values.get(bi * nk * width + hi * d..).unwrap_or(&[]);
    let own = ops.own.as_ref().map(|own| {
        (
            &own.keys[bi * nq * width + hi * d..],
            &own.values[bi * nq * width + hi * d..],
            own.blocked,
        )
    });
    let mask = ops
        .blocked
        .map(|m| &m[if m.len() == nq * nk { 0 } else { bi * nq * nk }..]);
    for (block, &(lo, hi_key)) in spans.of_batch(bi).iter().enumerate() {
        let r0 = block * ROW_BLOCK;
        let rows = ROW_BLOCK.min(nq - r0);
        let span = hi_key - lo;
        s.scores.resize(rows * span, 0.0);
        if span > 0 {
            // scores = scale · Q Kᵀ for these rows and keys: Q's rows at stride `width`, Kᵀ
            // read from K's rows.
            // SAFETY: the strides reach rows r0..r0+rows < nq of q, rows lo..hi_key ≤ nk of k
            // and columns < d ≤ width − hi·d of both (lengths checked in `attention`), and
            // rows × span entries of scores.
            unsafe {
                gemm::gemm(
                    rows,
                    span,
                    d,
                    s.scores.as_mut_ptr(),
                    1,
                    span as isize,
                    false,
                    q[r0 * width..].as_ptr(),
                    1,
                    width as isize,
                    k[lo * width..].as_ptr(),
                    width as isize,
                    1,
                    0.0,
                    ops.scale,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                );
            }
        }
        s.own.clear();
        if let Some((ko, _, padded)) = own {
            for i in r0..r0 + rows {
                let dot: f32 = q[i * width..i * width + d]
                    .iter()
                    .zip(&ko[i * width..i * width + d])
                    .map(|(a, b)| a * b)
                    .sum();
                let padded = padded.is_some_and(|p| p[bi * nq + i]);
                s.own.push(if padded {
                    f32::NEG_INFINITY
                } else {
                    dot * ops.scale
                });
            }
        }
        for r in 0..rows {
            let row = &mut s.scores[r * span..(r + 1) * span];
            let blocked = mask.map(|m| &m[(r0 + r) * nk + lo..(r0 + r) * nk + hi_key]);
            softmax_row(row, blocked, s.own.get_mut(r));
        }
        let out_rows = &mut out[r0 * d..(r0 + rows) * d];
        if span > 0 {
            // out = W V over the span's values.
            // SAFETY: as above; out_rows is rows × d.
            unsafe {
                gemm::gemm(
                    rows,
                    d,
                    span,
                    out_rows.as_mut_ptr(),
                    1,
                    d as isize,
                    false,
                    s.scores.as_ptr(),
                    1,
                    span as isize,
                    v[lo * width..].as_ptr(),
                    1,
                    width as isize,
                    0.0,
                    1.0,
                    false,
                    false,
                    false,
                    gemm::Parallelism::None,
                );
            }
        } else {
            out_rows.fill(0.0);
        }
        if let Some((_, vo, _)) = own {
            for (r, row) in out_rows.chunks_exact_mut(d).enumerate() {
                let weight = s.own[r];
                let i = r0 + r;
                for (o, v) in row.iter_mut().zip(&vo[i * width..i * width + d]) {
                    *o += weight * v;
                }
            }
        }
    }
}

/// Scores → softmax weights in place, over the row and the query's own score if any.
fn softmax_row(row: &mut [f32], blocked: Option<&[bool]>, own: Option<&mut f32>) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA (checked just above).
        return unsafe { softmax_row_avx2(row, blocked, own) };
    }
    softmax_row_portable(row, blocked, own)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn softmax_row_avx2(row: &mut [f32], blocked: Option<&[bool]>, own: Option<&mut f32>) {
    softmax_row_portable(row, blocked, own)
}

#[inline(always)]
fn softmax_row_portable(row: &mut [f32], blocked: Option<&[bool]>, own: Option<&mut f32>) {
    if let Some(blocked) = blocked {
        for (s, &b) in row.iter_mut().zip(blocked) {
            *s = if b { f32::NEG_INFINITY } else { *s };
        }
    }
    let own_score = own.as_ref().map_or(f32::NEG_INFINITY, |o| **o);
    let max = max_of(row).max(own_score);
    if max == f32::NEG_INFINITY {
        // Every key blocked: no weight anywhere (the fused kernel's convention).
        row.fill(0.0);
        if let Some(o) = own {
            *o = 0.0;
        }
        return;
    }
    for s in row.iter_mut() {
        // exp(-inf) is exactly 0 for a blocked key, as the clamp inside exp would not give.
        *s = if *s == f32::NEG_INFINITY {
            0.0
        } else {
            exp(*s - max)
        };
    }
    let own_weight = if own_score == f32::NEG_INFINITY {
        0.0
    } else {
        exp(own_score - max)
    };
    let inv = 1.0 / (sum_of(row) + own_weight);
    for s in row.iter_mut() {
        *s *= inv;
    }
    if let Some(o) = own {
        *o = own_weight * inv;
    }
}

/// Lanes of the reductions: eight partial results, which the compiler keeps in one register.
const LANES: usize = 8;

#[inline(always)]
fn max_of(x: &[f32]) -> f32 {
    let mut acc = [f32::NEG_INFINITY; LANES];
    let chunks = x.chunks_exact(LANES);
    let tail = chunks.remainder();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a = if v > *a { v } else { *a };
        }
    }
    tail.iter()
        .chain(acc.iter())
        .fold(f32::NEG_INFINITY, |m, &v| if v > m { v } else { m })
}

#[inline(always)]
fn sum_of(x: &[f32]) -> f32 {
    let mut acc = [0.0f32; LANES];
    let chunks = x.chunks_exact(LANES);
    let tail = chunks.remainder();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += v;
        }
    }
    acc.iter().sum::<f32>() + tail.iter().sum::<f32>()
}

/// `e^x` for x ≤ 0 within 2 ulp (Cephes' `expf`: x = n ln 2 + r, |r| ≤ ln 2 / 2, a degree-5
/// polynomial for e^r), without branches so that a loop over it vectorises. Arguments below
/// -87 give e^-87 (a weight below 1e-37, never a whole row's).
#[inline(always)]
fn exp(x: f32) -> f32 {
    // 1.5 · 2^23: adding it rounds to an integer, which then sits in the low mantissa bits.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let t = x * std::f32::consts::LOG2_E + ROUND;
    let n = t - ROUND;
    let r = x - n * 0.693_359_4 - n * -2.121_944_4e-4;
    let p = ((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 1.666_666_5e-1)
        * r
        + 5e-1;
    let e_r = p * r * r + r + 1.0;
    let n = t.to_bits() as i32 - ROUND.to_bits() as i32;
    e_r * f32::from_bits(((n + 127) as u32) << 23)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_within_two_ulp_of_libm() {
        let mut x = -87.0f32;
        while x <= 0.0 {
            let (got, want) = (exp(x), x.exp());
            let ulp = (want.to_bits() as i64 - got.to_bits() as i64).abs();
            assert!(ulp <= 2, "exp({x}) = {got}, libm {want}: {ulp} ulp");
            x += 0.001_7;
        }
        assert_eq!(exp(0.0), 1.0);
    }

    /// The definition, one score at a time in f64.
    fn reference(ops: &AttentionOperands<'_>) -> Vec<f32> {
        let (b, h, d, nq, nk) = (ops.batch, ops.heads, ops.head_dim, ops.nq, ops.nk);
        let w = h * d;
        let mut out = vec![0.0f32; b * nq * w];
        for bi in 0..b {
            for hi in 0..h {
                for i in 0..nq {
                    let q = &ops.queries[(bi * nq + i) * w + hi * d..][..d];
                    let dot = |k: &[f32]| {
                        q.iter()
                            .zip(k)
                            .map(|(a, b)| *a as f64 * *b as f64)
                            .sum::<f64>()
                            * ops.scale as f64
                    };
                    let mut scores: Vec<(f64, &[f32])> = Vec::new();
                    for j in 0..nk {
                        let blocked = ops.blocked.is_some_and(|m| {
                            let mb = if m.len() == nq * nk { 0 } else { bi };
                            m[(mb * nq + i) * nk + j]
                        });
                        if !blocked {
                            let k = &ops.keys[(bi * nk + j) * w + hi * d..][..d];
                            let v = &ops.values[(bi * nk + j) * w + hi * d..][..d];
                            scores.push((dot(k), v));
                        }
                    }
                    if let Some(own) = &ops.own
                        && !own.blocked.is_some_and(|p| p[bi * nq + i])
                    {
                        let at = (bi * nq + i) * w + hi * d;
                        scores.push((dot(&own.keys[at..at + d]), &own.values[at..at + d]));
                    }
                    let max = scores.iter().map(|s| s.0).fold(f64::NEG_INFINITY, f64::max);
                    let total: f64 = scores.iter().map(|s| (s.0 - max).exp()).sum();
                    for (s, v) in &scores {
                        let weight = (s - max).exp() / total;
                        for (o, x) in out[(bi * nq + i) * w + hi * d..][..d].iter_mut().zip(*v) {
                            *o += (weight * *x as f64) as f32;
                        }
                    }
                }
            }
        }
        out
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        let mut state = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
        (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                (state as f32 / u32::MAX as f32) * 4.0 - 2.0
            })
            .collect()
    }

    #[test]
    fn without_keys_a_query_reads_its_own_value_or_nothing() {
        let (q, own_v) = (values(2 * 8, 7), values(2 * 8, 8));
        for (padded, want) in [(false, own_v.clone()), (true, vec![0.0; 16])] {
            let padded = [padded, false];
            let ops = AttentionOperands {
                batch: 1,
                heads: 2,
                head_dim: 4,
                queries: &q,
                nq: 2,
                keys: &[],
                values: &[],
                nk: 0,
                blocked: Some(&[]),
                own: Some(OwnKeys {
                    keys: &q,
                    values: &own_v,
                    blocked: Some(&padded),
                }),
                scale: 0.5,
            };
            let got = attention(&ops);
            assert_eq!(&got[..8], &want[..8]);
            assert_eq!(&got[8..], &own_v[8..]);
        }
    }

    #[test]
    fn masked_heads_with_own_keys_match_the_definition() {
        let (b, h, d, nq, nk) = (3, 2, 5, 70, 75);
        let w = h * d;
        let (q, k, v) = (
            values(b * nq * w, 1),
            values(b * nk * w, 2),
            values(b * nk * w, 3),
        );
        let (ko, vo) = (values(b * nq * w, 4), values(b * nq * w, 5));
        // A per-batch mask: causal-like (so blocks of queries read spans of keys), one row fully
        // blocked, batch row 2 reads nothing.
        let blocked: Vec<bool> = (0..b * nq * nk)
            .map(|x| {
                let (bi, i, j) = (x / (nq * nk), x / nk % nq, x % nk);
                bi == 2 || j > i + 3 || (bi == 1 && i == 4)
            })
            .collect();
        let own_blocked: Vec<bool> = (0..b * nq).map(|x| x % 5 == 2).collect();
        for own in [false, true] {
            for mask in [None, Some(&blocked[..]), Some(&blocked[..nq * nk])] {
                let ops = AttentionOperands {
                    batch: b,
                    heads: h,
                    head_dim: d,
                    queries: &q,
                    nq,
                    keys: &k,
                    values: &v,
                    nk,
                    blocked: mask,
                    own: own.then(|| OwnKeys {
                        keys: &ko,
                        values: &vo,
                        blocked: Some(&own_blocked),
                    }),
                    scale: 0.4,
                };
                let (got, want) = (attention(&ops), reference(&ops));
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert!((g - w).abs() < 1e-5, "own {own}, element {i}: {g} vs {w}");
                }
            }
        }
    }
}

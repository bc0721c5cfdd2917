//! ORB (Rublee et al. 2011) as OpenCV runs it, for the sub-goal image term: oriented FAST-9
//! keypoints on an image pyramid, ranked by the Harris response, intensity-centroid
//! orientation, and rotated BRIEF descriptors (256 tests) on a blurred image; Hamming
//! brute-force matching with cross-check. Like OpenCV for patch sizes other than 31, the test
//! pattern is a fixed pseudo-random one.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reinbot_core::Image;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OrbConfig {
    pub nfeatures: usize,
    pub scale_factor: f32,
    pub nlevels: usize,
    pub edge_threshold: usize,
    pub patch_size: usize,
    pub fast_threshold: u8,
}

impl Default for OrbConfig {
    /// OpenCV's defaults with edgeThreshold = patchSize = 15, which small (64–96 px) camera
    /// frames need (patch 31 finds no keypoint on a 64×64 image).
    fn default() -> Self {
        Self {
            nfeatures: 500,
            scale_factor: 1.2,
            nlevels: 8,
            edge_threshold: 15,
            patch_size: 15,
            fast_threshold: 20,
        }
    }
}

/// `v.round() as i64` (half away from zero) without a call into libm: the integer part plus
/// one where the fraction is at least a half. Both steps are exact below 2^23, the only range
/// used here (pixel values and coordinates).
fn round_half_away(v: f32) -> i64 {
    let a = v.abs();
    let whole = a as i64;
    let r = whole + i64::from(a - whole as f32 >= 0.5);
    if v < 0.0 { -r } else { r }
}

/// `v.round().clamp(0, 255) as u8` for a filtered pixel value.
fn to_pixel(v: f32) -> u8 {
    round_half_away(v).clamp(0, 255) as u8
}

/// A grey image (OpenCV's fixed-point RGB→grey).
#[derive(Debug, Clone)]
pub struct Gray {
    pub w: usize,
    pub h: usize,
    pub px: Vec<u8>,
}

impl Gray {
    pub fn from_rgb(img: &Image) -> Self {
        let px = img
            .data
            .chunks_exact(3)
            .map(|p| {
                ((p[0] as u32 * 4899 + p[1] as u32 * 9617 + p[2] as u32 * 1868 + 8192) >> 14) as u8
            })
            .collect();
        Self {
            w: img.width as usize,
            h: img.height as usize,
            px,
        }
    }
    fn at(&self, x: i64, y: i64) -> u8 {
        self.px[y as usize * self.w + x as usize]
    }
    /// Bilinear resize to `w`×`h`.
    #[inline(always)]
    fn resize(&self, w: usize, h: usize) -> Gray {
        let (sx, sy) = (self.w as f32 / w as f32, self.h as f32 / h as f32);
        // Source coordinates are clamped to be non-negative, so floor is truncation and the
        // fraction is what is left (`f32::fract`).
        let split = |f: f32| {
            let i = f as usize;
            (i, f - i as f32)
        };
        let xs: Vec<(usize, usize, f32)> = (0..w)
            .map(|x| {
                let (x0, tx) = split(((x as f32 + 0.5) * sx - 0.5).clamp(0.0, (self.w - 1) as f32));
                (x0, (x0 + 1).min(self.w - 1), tx)
            })
            .collect();
        let mut px = Vec::with_capacity(w * h);
        for y in 0..h {
            let (y0, ty) = split(((y as f32 + 0.5) * sy - 0.5).clamp(0.0, (self.h - 1) as f32));
            let y1 = (y0 + 1).min(self.h - 1);
            let (r0, r1) = (
                &self.px[y0 * self.w..][..self.w],
                &self.px[y1 * self.w..][..self.w],
            );
            for &(x0, x1, tx) in &xs {
                let v = (r0[x0] as f32 * (1.0 - tx) + r0[x1] as f32 * tx) * (1.0 - ty)
                    + (r1[x0] as f32 * (1.0 - tx) + r1[x1] as f32 * tx) * ty;
                px.push(to_pixel(v));
            }
        }
        Gray { w, h, px }
    }
    /// 7×7 Gaussian blur, σ = 2, reflect-101 border (what ORB describes on).
    #[inline(always)]
    fn blur(&self) -> Gray {
        let k: Vec<f32> = (-3i32..=3).map(|i| (-(i * i) as f32 / 8.0).exp()).collect();
        let s: f32 = k.iter().sum();
        let k: Vec<f32> = k.iter().map(|v| v / s).collect();
        let refl = |i: i64, n: usize| -> usize {
            let n = n as i64;
            if n == 1 {
                return 0;
            }
            let mut i = i;
            while i < 0 || i >= n {
                i = if i < 0 { -i } else { 2 * n - 2 - i };
            }
            i as usize
        };
        // Each output sums its 7 taps in kernel order (as `sum(k * v)` does), one tap at a time
        // across a whole row so the loops vectorise; rows go through a line padded by the
        // border rule, columns read the rows above and below through the same rule.
        let (w, h) = (self.w, self.h);
        let mut line = vec![0f32; w + 6];
        let mut tmp = vec![0f32; w * h];
        for (y, acc) in tmp.chunks_exact_mut(w).enumerate() {
            for (i, v) in line.iter_mut().enumerate() {
                *v = self.px[y * w + refl(i as i64 - 3, w)] as f32;
            }
            for (j, kj) in k.iter().enumerate() {
                for (a, v) in acc.iter_mut().zip(&line[j..]) {
                    *a = if j == 0 { kj * v } else { *a + kj * v };
                }
            }
        }
        let mut acc = vec![0f32; w];
        let mut px = vec![0u8; w * h];
        for (y, out) in px.chunks_exact_mut(w).enumerate() {
            for (j, kj) in k.iter().enumerate() {
                let row = &tmp[refl(y as i64 + j as i64 - 3, h) * w..][..w];
                for (a, v) in acc.iter_mut().zip(row) {
                    *a = if j == 0 { kj * v } else { *a + kj * v };
                }
            }
            for (o, a) in out.iter_mut().zip(&acc) {
                *o = to_pixel(*a);
            }
        }
        Gray { w, h, px }
    }
}

/// The 16-pixel Bresenham circle of radius 3.
const CIRCLE: [(i64, i64); 16] = [
    (0, -3),
    (1, -3),
    (2, -2),
    (3, -1),
    (3, 0),
    (3, 1),
    (2, 2),
    (1, 3),
    (0, 3),
    (-1, 3),
    (-2, 2),
    (-3, 1),
    (-3, 0),
    (-3, -1),
    (-2, -2),
    (-1, -3),
];

/// The FAST-9 test at threshold `t` of the pixel at `at` (row-major index) and, for a corner,
/// its score. `ring[i]` is the index offset of the circle's pixel `i`. Four compass pixels
/// reject most points before the other twelve are read.
#[inline(always)]
fn corner_score(px: &[u8], at: usize, ring: &[isize; 16], t: i32) -> Option<i32> {
    let c = px[at] as i32;
    let d = |i: usize| px[at.wrapping_add_signed(ring[i])] as i32 - c;
    if !may_be_corner([d(0), d(4), d(8), d(12)], t) {
        return None;
    }
    let mut all = [0i32; 16];
    for (i, v) in all.iter_mut().enumerate() {
        *v = d(i);
    }
    let strength = arc_strength(&all);
    (strength > t).then(|| fast_score(strength))
}

/// The largest `t` for which some arc of 9 contiguous ring pixels all differ from the centre by
/// more than `t` (brighter, or darker): a point is a FAST-9 corner at threshold `t` exactly when
/// `t < arc_strength`.
fn arc_strength(d: &[i32; 16]) -> i32 {
    let mut best = i32::MIN;
    for start in 0..16 {
        let (mut bright, mut dark) = (i32::MAX, i32::MAX);
        for i in start..start + 9 {
            let v = d[i % 16];
            bright = bright.min(v);
            dark = dark.min(-v);
        }
        best = best.max(bright).max(dark);
    }
    best
}

/// OpenCV's FAST score of a corner: the largest threshold at which the point is still a
/// corner, from its [`arc_strength`].
fn fast_score(strength: i32) -> i32 {
    strength - 1
}

/// Whether the point can be a FAST-9 corner at threshold `t`, from the differences of ring
/// pixels 0, 4, 8 and 12: any arc of 9 holds two neighbours among those four, so one of 0 and 8
/// and one of 4 and 12 must pass.
fn may_be_corner([d0, d4, d8, d12]: [i32; 4], t: i32) -> bool {
    (d0 > t || d8 > t) && (d4 > t || d12 > t) || (d0 < -t || d8 < -t) && (d4 < -t || d12 < -t)
}

#[inline(always)]
fn harris(g: &Gray, x: i64, y: i64) -> f32 {
    let (mut a, mut b, mut c) = (0f32, 0f32, 0f32);
    for dy in -3..=3 {
        for dx in -3..=3 {
            let (px, py) = (x + dx, y + dy);
            let p = |ox: i64, oy: i64| g.at(px + ox, py + oy) as f32;
            let ix = (p(1, -1) + 2.0 * p(1, 0) + p(1, 1)) - (p(-1, -1) + 2.0 * p(-1, 0) + p(-1, 1));
            let iy = (p(-1, 1) + 2.0 * p(0, 1) + p(1, 1)) - (p(-1, -1) + 2.0 * p(0, -1) + p(1, -1));
            a += ix * ix;
            b += iy * iy;
            c += ix * iy;
        }
    }
    a * b - c * c - 0.04 * (a + b) * (a + b)
}

/// A keypoint on pyramid `level`, at (x, y) in that level's pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    pub x: f32,
    pub y: f32,
    pub level: usize,
    pub angle: f32,
    pub response: f32,
}

pub type Descriptor = [u8; 32];

/// The 256 BRIEF tests' points, test i comparing point 2i with point 2i + 1.
struct Pattern {
    x: Vec<f32>,
    y: Vec<f32>,
}

fn make_pattern(patch: usize) -> Pattern {
    let mut rng = ChaCha8Rng::seed_from_u64(0x3498_5739);
    let half = (patch / 2) as f32;
    let (mut x, mut y) = (Vec::with_capacity(512), Vec::with_capacity(512));
    for _ in 0..512 {
        x.push(rng.random_range(-half..=half).round());
        y.push(rng.random_range(-half..=half).round());
    }
    Pattern { x, y }
}

/// The BRIEF test pattern for a patch size, drawn once per process (every frame uses it).
fn pattern(patch: usize) -> Arc<Pattern> {
    static PATTERNS: OnceLock<Mutex<HashMap<usize, Arc<Pattern>>>> = OnceLock::new();
    let mut cache = PATTERNS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    cache
        .entry(patch)
        .or_insert_with(|| Arc::new(make_pattern(patch)))
        .clone()
}

/// Keypoints and descriptors of an image.
pub fn detect_and_describe(img: &Image, cfg: &OrbConfig) -> (Vec<Keypoint>, Vec<Descriptor>) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { detect_and_describe_avx2(img, cfg) };
    }
    detect_and_describe_portable(img, cfg)
}

/// [`detect_and_describe_portable`] compiled for AVX2: wider vectors, the same operations in the
/// same order (Rust never fuses a multiply and an add), so the same keypoints and bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn detect_and_describe_avx2(img: &Image, cfg: &OrbConfig) -> (Vec<Keypoint>, Vec<Descriptor>) {
    detect_and_describe_portable(img, cfg)
}

#[inline(always)]
fn detect_and_describe_portable(img: &Image, cfg: &OrbConfig) -> (Vec<Keypoint>, Vec<Descriptor>) {
    let base = Gray::from_rgb(img);
    let factor = 1.0 / cfg.scale_factor;
    let total_weight: f32 = (0..cfg.nlevels).map(|l| factor.powi(l as i32)).sum();
    let tests = pattern(cfg.patch_size);
    let half = (cfg.patch_size / 2) as i64;
    let border = cfg.edge_threshold.max(cfg.patch_size / 2 + 1) as i64;
    let (mut kps, mut descs) = (Vec::new(), Vec::new());
    for level in 0..cfg.nlevels {
        let s = cfg.scale_factor.powi(level as i32);
        let (w, h) = (
            (base.w as f32 / s).round() as usize,
            (base.h as f32 / s).round() as usize,
        );
        if w as i64 <= 2 * border || h as i64 <= 2 * border {
            break;
        }
        let g = if level == 0 {
            base.clone()
        } else {
            base.resize(w, h)
        };
        let want = ((cfg.nfeatures as f32 * factor.powi(level as i32) / total_weight).round()
            as usize)
            .max(1);
        let score = fast_scores(&g, border, cfg.fast_threshold as i32);
        let mut ranked: Vec<(i64, i64, f32)> = local_maxima(&score, w, h, border)
            .map(|(x, y)| (x, y, harris(&g, x, y)))
            .collect();
        ranked.sort_by(|a, b| b.2.total_cmp(&a.2).then((a.1, a.0).cmp(&(b.1, b.0))));
        ranked.truncate(want);
        let blurred = g.blur();
        for (x, y, response) in ranked {
            let angle = orientation(&g, x, y, half);
            kps.push(Keypoint {
                x: x as f32,
                y: y as f32,
                level,
                angle,
                response,
            });
            descs.push(describe(&blurred, x, y, angle, &tests));
        }
    }
    (kps, descs)
}

/// FAST-9 scores at threshold `t` (0 where no corner) of every pixel the suppression reads.
#[inline(always)]
fn fast_scores(g: &Gray, border: i64, t: i32) -> Vec<i32> {
    let (w, h) = (g.w, g.h);
    let mut score = vec![0i32; w * h];
    let ring = CIRCLE.map(|(dx, dy)| dy as isize * w as isize + dx as isize);
    for y in 3.max(border - 1)..(h as i64 - 3).min(h as i64 - border + 1) {
        for x in 3.max(border - 1)..(w as i64 - 3).min(w as i64 - border + 1) {
            let at = y as usize * w + x as usize;
            if let Some(v) = corner_score(&g.px, at, &ring, t) {
                score[at] = v;
            }
        }
    }
    score
}

/// Corners inside the border whose score no 8-neighbour beats (ties go to the first in raster
/// order), in raster order.
#[inline(always)]
fn local_maxima(
    score: &[i32],
    w: usize,
    h: usize,
    border: i64,
) -> impl Iterator<Item = (i64, i64)> {
    (border..h as i64 - border)
        .flat_map(move |y| (border..w as i64 - border).map(move |x| (x, y)))
        .filter(move |&(x, y)| {
            let v = score[y as usize * w + x as usize];
            v != 0
                && (-1..=1i64).all(|dy| {
                    (-1..=1i64).all(|dx| {
                        let n = score[(y + dy) as usize * w + (x + dx) as usize];
                        (dx, dy) == (0, 0) || !(n > v || (n == v && (dy, dx) < (0, 0)))
                    })
                })
        })
}

/// The intensity-centroid angle over the disc of radius `half` around (x, y).
#[inline(always)]
fn orientation(g: &Gray, x: i64, y: i64, half: i64) -> f32 {
    let (mut m01, mut m10) = (0f32, 0f32);
    for dy in -half..=half {
        let span = ((half * half - dy * dy) as f32).sqrt() as i64;
        let row = &g.px[(y + dy) as usize * g.w..];
        for dx in -span..=span {
            let v = row[(x + dx) as usize] as f32;
            m10 += dx as f32 * v;
            m01 += dy as f32 * v;
        }
    }
    m01.atan2(m10)
}

/// Rotated BRIEF: bit i is set where the blurred image is darker at the pattern's point 2i
/// than at its point 2i + 1, both rotated by `angle` about (x, y).
#[inline(always)]
fn describe(blurred: &Gray, x: i64, y: i64, angle: f32, tests: &Pattern) -> Descriptor {
    let (sa, ca) = angle.sin_cos();
    let (w, h) = (blurred.w as i64, blurred.h as i64);
    let mut at = [0usize; 512];
    for ((a, px), py) in at.iter_mut().zip(&tests.x).zip(&tests.y) {
        let rx = round_half_away(ca * px - sa * py);
        let ry = round_half_away(sa * px + ca * py);
        *a = ((y + ry).clamp(0, h - 1) * w + (x + rx).clamp(0, w - 1)) as usize;
    }
    let mut d = [0u8; 32];
    for (i, pair) in at.chunks_exact(2).enumerate() {
        if blurred.px[pair[0]] < blurred.px[pair[1]] {
            d[i / 8] |= 1 << (i % 8);
        }
    }
    d
}

fn hamming(a: &Descriptor, b: &Descriptor) -> u32 {
    let word = |d: &Descriptor, i: usize| {
        u64::from_le_bytes(d[i * 8..i * 8 + 8].try_into().expect("8 bytes"))
    };
    (0..4).map(|i| (word(a, i) ^ word(b, i)).count_ones()).sum()
}

/// Brute-force Hamming matches kept only when each is the other's nearest (first on ties).
pub fn match_cross_check(a: &[Descriptor], b: &[Descriptor]) -> Vec<(usize, usize, u32)> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let nearest = |d: &Descriptor, set: &[Descriptor]| -> (usize, u32) {
        set.iter()
            .enumerate()
            .map(|(j, e)| (j, hamming(d, e)))
            .min_by_key(|(j, dist)| (*dist, *j))
            .expect("non-empty")
    };
    let back: Vec<usize> = b.iter().map(|d| nearest(d, a).0).collect();
    a.iter()
        .enumerate()
        .filter_map(|(i, d)| {
            let (j, dist) = nearest(d, b);
            (back[j] == i).then_some((i, j, dist))
        })
        .collect()
}

/// What ORB matching says about two images.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OrbMatch {
    pub kp_a: usize,
    pub kp_b: usize,
    pub matches: usize,
    /// matches / max(1, min(kp_a, kp_b)), in [0, 1].
    pub ratio: f64,
}

pub fn orb_match(a: &Image, b: &Image, cfg: &OrbConfig) -> OrbMatch {
    let (ka, da) = detect_and_describe(a, cfg);
    let (kb, db) = detect_and_describe(b, cfg);
    orb_match_described(&da, &db, ka.len(), kb.len())
}

/// [`orb_match`] on descriptors computed beforehand (a sub-goal frame is described once).
pub fn orb_match_described(
    da: &[Descriptor],
    db: &[Descriptor],
    kp_a: usize,
    kp_b: usize,
) -> OrbMatch {
    let matches = match_cross_check(da, db).len();
    OrbMatch {
        kp_a,
        kp_b,
        matches,
        ratio: matches as f64 / kp_a.min(kp_b).max(1) as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// FAST-9 as the segment test states it: a run of 9 ring pixels beyond `t`.
    fn segment_test(d: &[i32; 16], t: i32) -> bool {
        [1, -1].iter().any(|sign| {
            let mut run = 0;
            (0..32).any(|i| {
                run = if sign * d[i % 16] > t { run + 1 } else { 0 };
                run >= 9
            })
        })
    }

    #[test]
    fn rounding_is_f32_round() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let halves = (-40..40).map(|i| i as f32 * 0.5);
        let near = (-40..40).flat_map(|i| {
            let v = i as f32 * 0.5;
            [v.next_down(), v.next_up()]
        });
        let random = (0..10_000).map(|_| rng.random_range(-300.0f32..300.0));
        for v in halves.chain(near).chain(random) {
            assert_eq!(round_half_away(v), v.round() as i64, "{v}");
        }
    }

    #[test]
    fn the_closed_form_score_is_the_largest_threshold_that_still_passes() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for case in 0..20_000 {
            // Rings biased to one side so that many are corners.
            let bias: i32 = rng.random_range(-120..=120);
            let d: [i32; 16] =
                std::array::from_fn(|_| (bias + rng.random_range(-80..=80)).clamp(-255, 255));
            for t in [0, 10, 20, 60] {
                let corner = segment_test(&d, t);
                assert_eq!(arc_strength(&d) > t, corner, "case {case}, t {t}: {d:?}");
                if corner {
                    assert!(
                        may_be_corner([d[0], d[4], d[8], d[12]], t),
                        "case {case}: the quick test rejects a corner"
                    );
                    let largest = (t..=255).rev().find(|&u| segment_test(&d, u)).unwrap();
                    assert_eq!(fast_score(arc_strength(&d)), largest, "case {case}");
                }
            }
        }
    }
}

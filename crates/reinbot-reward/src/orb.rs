//! ORB (Rublee et al. 2011) as OpenCV runs it, for the sub-goal image term: oriented FAST-9
//! keypoints on an image pyramid, ranked by the Harris response, intensity-centroid
//! orientation, and rotated BRIEF descriptors (256 tests) on a blurred image; Hamming
//! brute-force matching with cross-check. Like OpenCV for patch sizes other than 31, the test
//! pattern is a fixed pseudo-random one.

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
    fn resize(&self, w: usize, h: usize) -> Gray {
        let (sx, sy) = (self.w as f32 / w as f32, self.h as f32 / h as f32);
        let mut px = Vec::with_capacity(w * h);
        for y in 0..h {
            let fy = ((y as f32 + 0.5) * sy - 0.5).clamp(0.0, (self.h - 1) as f32);
            let (y0, ty) = (fy.floor() as usize, fy.fract());
            let y1 = (y0 + 1).min(self.h - 1);
            for x in 0..w {
                let fx = ((x as f32 + 0.5) * sx - 0.5).clamp(0.0, (self.w - 1) as f32);
                let (x0, tx) = (fx.floor() as usize, fx.fract());
                let x1 = (x0 + 1).min(self.w - 1);
                let g = |xx: usize, yy: usize| self.px[yy * self.w + xx] as f32;
                let v = (g(x0, y0) * (1.0 - tx) + g(x1, y0) * tx) * (1.0 - ty)
                    + (g(x0, y1) * (1.0 - tx) + g(x1, y1) * tx) * ty;
                px.push(v.round().clamp(0.0, 255.0) as u8);
            }
        }
        Gray { w, h, px }
    }
    /// 7×7 Gaussian blur, σ = 2, reflect-101 border (what ORB describes on).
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
        let mut tmp = vec![0f32; self.w * self.h];
        for y in 0..self.h {
            for x in 0..self.w {
                tmp[y * self.w + x] = (0..7)
                    .map(|j| {
                        k[j] * self.px[y * self.w + refl(x as i64 + j as i64 - 3, self.w)] as f32
                    })
                    .sum();
            }
        }
        let mut px = vec![0u8; self.w * self.h];
        for y in 0..self.h {
            for x in 0..self.w {
                let v: f32 = (0..7)
                    .map(|j| k[j] * tmp[refl(y as i64 + j as i64 - 3, self.h) * self.w + x])
                    .sum();
                px[y * self.w + x] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
        Gray {
            w: self.w,
            h: self.h,
            px,
        }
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

/// FAST-9 segment test at threshold `t`.
fn is_corner(g: &Gray, x: i64, y: i64, t: i32) -> bool {
    let c = g.at(x, y) as i32;
    let ring: Vec<i32> = CIRCLE
        .iter()
        .map(|(dx, dy)| g.at(x + dx, y + dy) as i32)
        .collect();
    for sign in [1, -1] {
        let mut run = 0;
        for i in 0..32 {
            let v = ring[i % 16];
            if sign * (v - c) > t {
                run += 1;
                if run >= 9 {
                    return true;
                }
            } else {
                run = 0;
            }
        }
    }
    false
}

/// OpenCV's FAST score: the largest threshold at which the point is still a corner.
fn fast_score(g: &Gray, x: i64, y: i64, t0: i32) -> i32 {
    let (mut lo, mut hi) = (t0, 255);
    while lo < hi {
        let mid = (lo + hi + 1) / 2;
        if is_corner(g, x, y, mid) {
            lo = mid
        } else {
            hi = mid - 1
        }
    }
    lo
}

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

fn pattern(patch: usize) -> Vec<[(f32, f32); 2]> {
    let mut rng = ChaCha8Rng::seed_from_u64(0x3498_5739);
    let half = (patch / 2) as f32;
    (0..256)
        .map(|_| {
            let mut p = || {
                (
                    rng.random_range(-half..=half).round(),
                    rng.random_range(-half..=half).round(),
                )
            };
            [p(), p()]
        })
        .collect()
}

/// Keypoints and descriptors of an image.
pub fn detect_and_describe(img: &Image, cfg: &OrbConfig) -> (Vec<Keypoint>, Vec<Descriptor>) {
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
        // FAST-9 with non-maximum suppression on the score.
        let mut cand: Vec<(i64, i64, i32)> = Vec::new();
        let mut score = vec![0i32; w * h];
        for y in 3.max(border - 1)..(h as i64 - 3).min(h as i64 - border + 1) {
            for x in 3.max(border - 1)..(w as i64 - 3).min(w as i64 - border + 1) {
                if is_corner(&g, x, y, cfg.fast_threshold as i32) {
                    score[y as usize * w + x as usize] =
                        fast_score(&g, x, y, cfg.fast_threshold as i32);
                }
            }
        }
        for y in border..h as i64 - border {
            for x in border..w as i64 - border {
                let v = score[y as usize * w + x as usize];
                if v == 0 {
                    continue;
                }
                // Ties go to the first in raster order.
                let mut is_max = true;
                for dy in -1..=1i64 {
                    for dx in -1..=1i64 {
                        let n = score[(y + dy) as usize * w + (x + dx) as usize];
                        if (dx, dy) != (0, 0) && (n > v || (n == v && (dy, dx) < (0, 0))) {
                            is_max = false;
                        }
                    }
                }
                if is_max {
                    cand.push((x, y, v));
                }
            }
        }
        let mut ranked: Vec<(i64, i64, f32)> = cand
            .iter()
            .map(|&(x, y, _)| (x, y, harris(&g, x, y)))
            .collect();
        ranked.sort_by(|a, b| b.2.total_cmp(&a.2).then((a.1, a.0).cmp(&(b.1, b.0))));
        ranked.truncate(want);
        let blurred = g.blur();
        for (x, y, response) in ranked {
            let (mut m01, mut m10) = (0f32, 0f32);
            for dy in -half..=half {
                let span = ((half * half - dy * dy) as f32).sqrt() as i64;
                for dx in -span..=span {
                    let v = g.at(x + dx, y + dy) as f32;
                    m10 += dx as f32 * v;
                    m01 += dy as f32 * v;
                }
            }
            let angle = m01.atan2(m10);
            let (sa, ca) = angle.sin_cos();
            let mut d = [0u8; 32];
            for (i, [p, q]) in tests.iter().enumerate() {
                let sample = |(px, py): (f32, f32)| {
                    let rx = (ca * px - sa * py).round() as i64;
                    let ry = (sa * px + ca * py).round() as i64;
                    let (sx, sy) = (
                        (x + rx).clamp(0, w as i64 - 1),
                        (y + ry).clamp(0, h as i64 - 1),
                    );
                    blurred.at(sx, sy)
                };
                if sample(*p) < sample(*q) {
                    d[i / 8] |= 1 << (i % 8);
                }
            }
            kps.push(Keypoint {
                x: x as f32,
                y: y as f32,
                level,
                angle,
                response,
            });
            descs.push(d);
        }
    }
    (kps, descs)
}

fn hamming(a: &Descriptor, b: &Descriptor) -> u32 {
    a.iter().zip(b).map(|(x, y)| (x ^ y).count_ones()).sum()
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

//! Image similarity: MSE and SSIM exactly as scikit-image computes them
//! (`structural_similarity(..., data_range=1, gaussian_weights=True, sigma=1.5,
//! use_sample_covariance=False)`), on images scaled to [0, 1].

use reinbot_core::Image;

/// Mean squared difference over all H·W·3 values of the [0, 1] images.
/// Mean squared difference of two normalised states (r1's proprio term; reaching a keyframe).
pub(crate) fn state_mse(a: &[f32], b: &[f32]) -> f32 {
    let sum: f32 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    sum / a.len().max(1) as f32
}

pub fn mse(a: &Image, b: &Image) -> f64 {
    assert_same_size(a, b);
    let n = a.data.len().max(1) as f64;
    a.data
        .iter()
        .zip(&b.data)
        .map(|(x, y)| {
            let d = (*x as f64 - *y as f64) / 255.0;
            d * d
        })
        .sum::<f64>()
        / n
}

fn assert_same_size(a: &Image, b: &Image) {
    assert!(
        a.width == b.width && a.height == b.height,
        "images differ in size: {}x{} vs {}x{}",
        a.width,
        a.height,
        b.width,
        b.height
    );
}

const SIGMA: f64 = 1.5;
const TRUNCATE: f64 = 3.5;
const K1: f64 = 0.01;
const K2: f64 = 0.03;

/// scipy.ndimage's Gaussian kernel: radius `int(truncate * sigma + 0.5)`, normalised.
fn gaussian_kernel() -> Vec<f64> {
    let radius = (TRUNCATE * SIGMA + 0.5) as i64;
    let w: Vec<f64> = (-radius..=radius)
        .map(|x| (-0.5 * (x * x) as f64 / (SIGMA * SIGMA)).exp())
        .collect();
    let s: f64 = w.iter().sum();
    w.into_iter().map(|v| v / s).collect()
}

/// The Gaussian filter's output at the pixels SSIM averages: the `(w - 2r)`×`(h - 2r)`
/// interior, where `r` is the kernel's radius. scikit-image filters the whole plane (scipy's
/// `reflect` border) and then crops `r` pixels from each side, so the border's outputs are never
/// read, and the interior's inputs all lie inside the plane: no border rule is needed. Rows, then
/// columns; each output accumulates its taps in kernel order, as `sum(k * v)` does, one tap at a
/// time across a whole row so the loops vectorise.
fn filter_interior(
    plane: &[f64],
    w: usize,
    h: usize,
    kernel: &[f64],
    tmp: &mut Vec<f64>,
    out: &mut Vec<f64>,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { filter_interior_avx2(plane, w, h, kernel, tmp, out) };
    }
    filter_interior_portable(plane, w, h, kernel, tmp, out)
}

/// [`filter_interior_portable`] compiled for AVX2: wider vectors, the same operations in the
/// same order (Rust never fuses a multiply and an add), so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn filter_interior_avx2(
    plane: &[f64],
    w: usize,
    h: usize,
    kernel: &[f64],
    tmp: &mut Vec<f64>,
    out: &mut Vec<f64>,
) {
    filter_interior_portable(plane, w, h, kernel, tmp, out)
}

#[inline(always)]
fn filter_interior_portable(
    plane: &[f64],
    w: usize,
    h: usize,
    kernel: &[f64],
    tmp: &mut Vec<f64>,
    out: &mut Vec<f64>,
) {
    let r = kernel.len() / 2;
    let (iw, ih) = (w - 2 * r, h - 2 * r);
    tmp.clear();
    tmp.resize(iw * h, 0.0);
    for (row, acc) in plane.chunks_exact(w).zip(tmp.chunks_exact_mut(iw)) {
        accumulate_taps(kernel, |j| &row[j..j + iw], acc);
    }
    out.clear();
    out.resize(iw * ih, 0.0);
    for (y, acc) in out.chunks_exact_mut(iw).enumerate() {
        accumulate_taps(kernel, |j| &tmp[(y + j) * iw..(y + j + 1) * iw], acc);
    }
}

/// `acc[x] = Σ_j kernel[j] · line(j)[x]`, summed in the order of `j`.
#[inline(always)]
fn accumulate_taps<'a>(kernel: &[f64], line: impl Fn(usize) -> &'a [f64], acc: &mut [f64]) {
    for (a, v) in acc.iter_mut().zip(line(0)) {
        *a = kernel[0] * v;
    }
    for (j, k) in kernel.iter().enumerate().skip(1) {
        for (a, v) in acc.iter_mut().zip(line(j)) {
            *a += k * v;
        }
    }
}

/// One image's side of SSIM, computed once: its planes and their local means and second
/// moments. A sub-goal frame is compared with every frame of its segment.
pub struct SsimReference {
    w: usize,
    h: usize,
    /// Per channel: plane, filtered plane, filtered squared plane (interiors).
    channels: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)>,
}

fn planes(img: &Image) -> Vec<Vec<f64>> {
    (0..3)
        .map(|c| {
            img.data
                .iter()
                .skip(c)
                .step_by(3)
                .map(|v| *v as f64 / 255.0)
                .collect()
        })
        .collect()
}

impl SsimReference {
    pub fn new(img: &Image) -> Self {
        let (w, h) = (img.width as usize, img.height as usize);
        let kernel = gaussian_kernel();
        let channels = if has_interior(w, h, &kernel) {
            let (mut tmp, mut u, mut uu) = (Vec::new(), Vec::new(), Vec::new());
            planes(img)
                .into_iter()
                .map(|p| {
                    filter_interior(&p, w, h, &kernel, &mut tmp, &mut u);
                    let sq: Vec<f64> = p.iter().map(|v| v * v).collect();
                    filter_interior(&sq, w, h, &kernel, &mut tmp, &mut uu);
                    (p, u.clone(), uu.clone())
                })
                .collect()
        } else {
            Vec::new()
        };
        Self { w, h, channels }
    }

    /// SSIM of `a` against this reference (the mean over channels).
    pub fn ssim(&self, a: &Image) -> f64 {
        assert!(
            a.width as usize == self.w && a.height as usize == self.h,
            "images differ in size"
        );
        let kernel = gaussian_kernel();
        if !has_interior(self.w, self.h, &kernel) {
            // No pixel lies a kernel radius inside the border: nothing to compare.
            return 1.0;
        }
        let (c1, c2) = ((K1 * 1.0).powi(2), (K2 * 1.0).powi(2));
        let (w, h) = (self.w, self.h);
        let (mut tmp, mut ux, mut uxx, mut uxy) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut product = vec![0.0; w * h];
        let mut total = 0.0;
        for (pa, (pb, uy, uyy)) in planes(a).iter().zip(&self.channels) {
            filter_interior(pa, w, h, &kernel, &mut tmp, &mut ux);
            for (p, x) in product.iter_mut().zip(pa) {
                *p = x * x;
            }
            filter_interior(&product, w, h, &kernel, &mut tmp, &mut uxx);
            for ((p, x), y) in product.iter_mut().zip(pa).zip(pb) {
                *p = x * y;
            }
            filter_interior(&product, w, h, &kernel, &mut tmp, &mut uxy);
            let mut sum = 0.0;
            for i in 0..ux.len() {
                let vx = uxx[i] - ux[i] * ux[i];
                let vy = uyy[i] - uy[i] * uy[i];
                let vxy = uxy[i] - ux[i] * uy[i];
                sum += ((2.0 * ux[i] * uy[i] + c1) * (2.0 * vxy + c2))
                    / ((ux[i] * ux[i] + uy[i] * uy[i] + c1) * (vx + vy + c2));
            }
            total += sum / ux.len() as f64;
        }
        total / 3.0
    }
}

fn has_interior(w: usize, h: usize, kernel: &[f64]) -> bool {
    w > kernel.len() / 2 * 2 && h > kernel.len() / 2 * 2
}

/// SSIM of RGB images: the mean of the per-channel SSIMs (scikit-image's `channel_axis=-1`).
pub fn ssim(a: &Image, b: &Image) -> f64 {
    assert_same_size(a, b);
    SsimReference::new(b).ssim(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The filter as scipy defines it: a 2-D sum over the whole plane with the `reflect` border.
    fn filter_reference(plane: &[f64], w: usize, h: usize, k: &[f64]) -> Vec<f64> {
        let r = (k.len() / 2) as i64;
        let reflect = |i: i64, n: i64| {
            let m = i.rem_euclid(2 * n);
            (if m >= n { 2 * n - 1 - m } else { m }) as usize
        };
        let mut out = vec![0.0; w * h];
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let mut acc = 0.0;
                for (j, kj) in k.iter().enumerate() {
                    for (i, ki) in k.iter().enumerate() {
                        let (sx, sy) = (
                            reflect(x + i as i64 - r, w as i64),
                            reflect(y + j as i64 - r, h as i64),
                        );
                        acc += kj * ki * plane[sy * w + sx];
                    }
                }
                out[y as usize * w + x as usize] = acc;
            }
        }
        out
    }

    #[test]
    fn the_interior_filter_is_scipys_filter_cropped() {
        let (w, h) = (23, 17);
        let plane: Vec<f64> = (0..w * h)
            .map(|i| ((i * 37 % 101) as f64) / 100.0)
            .collect();
        let k = gaussian_kernel();
        let (mut tmp, mut got) = (Vec::new(), Vec::new());
        filter_interior(&plane, w, h, &k, &mut tmp, &mut got);
        let full = filter_reference(&plane, w, h, &k);
        let r = k.len() / 2;
        assert_eq!(got.len(), (w - 2 * r) * (h - 2 * r));
        for y in r..h - r {
            for x in r..w - r {
                let (a, b) = (got[(y - r) * (w - 2 * r) + x - r], full[y * w + x]);
                assert!((a - b).abs() < 1e-12, "({x}, {y}): {a} vs {b}");
            }
        }
    }

    #[test]
    fn the_kernel_is_scipys_11_taps() {
        let k = gaussian_kernel();
        assert_eq!(k.len(), 11);
        assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(k[5] > k[4] && (k[4] - k[6]).abs() < 1e-15);
    }

    #[test]
    fn identical_images_score_one_and_zero() {
        let img = Image {
            width: 16,
            height: 16,
            data: (0..768).map(|i| (i * 7 % 256) as u8).collect(),
        };
        assert!((ssim(&img, &img) - 1.0).abs() < 1e-12);
        assert_eq!(mse(&img, &img), 0.0);
    }
}

//! Image similarity: MSE and SSIM exactly as scikit-image computes them
//! (`structural_similarity(..., data_range=1, gaussian_weights=True, sigma=1.5,
//! use_sample_covariance=False)`), on images scaled to [0, 1].

use reinbot_core::Image;

/// Mean squared difference over all H·W·3 values of the [0, 1] images.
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

/// scipy's `reflect` boundary (half-sample symmetric: d c b a | a b c d | d c b a).
fn reflect(i: i64, n: i64) -> usize {
    if n == 1 {
        return 0;
    }
    let period = 2 * n;
    let mut m = i.rem_euclid(period);
    if m >= n {
        m = period - 1 - m;
    }
    m as usize
}

/// Separable Gaussian filter of a `w`×`h` plane (rows, then columns, each through a padded
/// line so the boundary rule costs nothing inside the loop).
fn filter(
    plane: &[f64],
    w: usize,
    h: usize,
    kernel: &[f64],
    tmp: &mut Vec<f64>,
    out: &mut Vec<f64>,
) {
    let r = kernel.len() / 2;
    let mut line = vec![0.0; w.max(h) + 2 * r];
    tmp.clear();
    tmp.resize(w * h, 0.0);
    for y in 0..h {
        for (i, v) in line.iter_mut().take(w + 2 * r).enumerate() {
            *v = plane[y * w + reflect(i as i64 - r as i64, w as i64)];
        }
        for x in 0..w {
            tmp[y * w + x] = kernel
                .iter()
                .zip(&line[x..x + kernel.len()])
                .map(|(k, v)| k * v)
                .sum();
        }
    }
    out.clear();
    out.resize(w * h, 0.0);
    for x in 0..w {
        for (i, v) in line.iter_mut().take(h + 2 * r).enumerate() {
            *v = tmp[reflect(i as i64 - r as i64, h as i64) * w + x];
        }
        for y in 0..h {
            out[y * w + x] = kernel
                .iter()
                .zip(&line[y..y + kernel.len()])
                .map(|(k, v)| k * v)
                .sum();
        }
    }
}

/// One image's side of SSIM, computed once: its planes and their local means and second
/// moments. A sub-goal frame is compared with every frame of its segment.
pub struct SsimReference {
    w: usize,
    h: usize,
    /// Per channel: plane, filtered plane, filtered squared plane.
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
        let (mut tmp, mut u, mut uu) = (Vec::new(), Vec::new(), Vec::new());
        let channels = planes(img)
            .into_iter()
            .map(|p| {
                filter(&p, w, h, &kernel, &mut tmp, &mut u);
                let sq: Vec<f64> = p.iter().map(|v| v * v).collect();
                filter(&sq, w, h, &kernel, &mut tmp, &mut uu);
                (p, u.clone(), uu.clone())
            })
            .collect();
        Self { w, h, channels }
    }

    /// SSIM of `a` against this reference (the mean over channels).
    pub fn ssim(&self, a: &Image) -> f64 {
        assert!(
            a.width as usize == self.w && a.height as usize == self.h,
            "images differ in size"
        );
        let kernel = gaussian_kernel();
        let (c1, c2) = ((K1 * 1.0).powi(2), (K2 * 1.0).powi(2));
        let (w, h) = (self.w, self.h);
        let (mut tmp, mut ux, mut uxx, mut uxy) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let pad = kernel.len() / 2;
        let mut total = 0.0;
        for (pa, (pb, uy, uyy)) in planes(a).iter().zip(&self.channels) {
            filter(pa, w, h, &kernel, &mut tmp, &mut ux);
            filter(
                &pa.iter().map(|v| v * v).collect::<Vec<_>>(),
                w,
                h,
                &kernel,
                &mut tmp,
                &mut uxx,
            );
            filter(
                &pa.iter().zip(pb).map(|(x, y)| x * y).collect::<Vec<_>>(),
                w,
                h,
                &kernel,
                &mut tmp,
                &mut uxy,
            );
            let (mut sum, mut n) = (0.0, 0usize);
            for y in pad..h.saturating_sub(pad) {
                for x in pad..w.saturating_sub(pad) {
                    let i = y * w + x;
                    let vx = uxx[i] - ux[i] * ux[i];
                    let vy = uyy[i] - uy[i] * uy[i];
                    let vxy = uxy[i] - ux[i] * uy[i];
                    sum += ((2.0 * ux[i] * uy[i] + c1) * (2.0 * vxy + c2))
                        / ((ux[i] * ux[i] + uy[i] * uy[i] + c1) * (vx + vy + c2));
                    n += 1;
                }
            }
            total += if n == 0 { 1.0 } else { sum / n as f64 };
        }
        total / 3.0
    }
}

/// SSIM of RGB images: the mean of the per-channel SSIMs (scikit-image's `channel_axis=-1`).
pub fn ssim(a: &Image, b: &Image) -> f64 {
    assert_same_size(a, b);
    SsimReference::new(b).ssim(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect_is_half_sample_symmetric() {
        let idx: Vec<usize> = (-3..7).map(|i| reflect(i, 4)).collect();
        assert_eq!(idx, vec![2, 1, 0, 0, 1, 2, 3, 3, 2, 1]);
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

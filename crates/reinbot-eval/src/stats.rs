//! Comparing two policies trained and evaluated under the same seeds.
//!
//! A study's seed fixes the data, the training runs and the evaluation chains, so two rows of
//! one seed form a pair. A row's chain-pooled bootstrap interval counts only how the chains
//! vary, while which policy a training run produces varies more from seed to seed: a different
//! play chain or two in the data can move a row's average length by more than a whole chain
//! interval. The paired difference over seeds counts both. Each seed's difference of average
//! lengths carries its chains' noise, and a Student-t interval over the seeds adds the runs'.

use serde::{Deserialize, Serialize};

/// How a row compares with a baseline row over the seeds they share.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SeedDifference {
    /// Mean over the seeds of (row − baseline) average length.
    pub mean: f64,
    /// 95% Student-t interval of that mean over the seeds; `None` with fewer than two.
    pub interval: Option<[f64; 2]>,
    /// Seeds on which the row scored above the baseline.
    pub ahead: usize,
    /// Seeds on which it scored below.
    pub behind: usize,
    pub seeds: usize,
}

impl SeedDifference {
    /// Whether the interval lies wholly above zero.
    pub fn clearly_ahead(&self) -> bool {
        self.interval.is_some_and(|[lo, _]| lo > 0.0)
    }
}

/// The paired difference of `row` over `baseline`, one value per seed each, in the same seed
/// order; `None` when they are empty or of different lengths.
pub fn paired_seed_difference(row: &[f64], baseline: &[f64]) -> Option<SeedDifference> {
    if row.is_empty() || row.len() != baseline.len() {
        return None;
    }
    let d: Vec<f64> = row.iter().zip(baseline).map(|(r, b)| r - b).collect();
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n as f64;
    let interval = (n >= 2).then(|| {
        let variance = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let half = t_quantile_975(n - 1) * (variance / n as f64).sqrt();
        [mean - half, mean + half]
    });
    Some(SeedDifference {
        mean,
        interval,
        ahead: d.iter().filter(|x| **x > 0.0).count(),
        behind: d.iter().filter(|x| **x < 0.0).count(),
        seeds: n,
    })
}

/// The 0.975 quantile of Student's t with `dof` ≥ 1 degrees of freedom (exact to three
/// decimals; above 30 an approximation good to 0.002).
fn t_quantile_975(dof: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => f64::INFINITY,
        1..=30 => TABLE[dof - 1],
        _ => 1.96 + 2.5 / dof as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paired_difference_is_a_t_interval_over_the_seeds() {
        // Differences 0.5, 0.1, 0.3: mean 0.3, sd 0.2, se 0.2/√3, t(2) = 4.303.
        let d = paired_seed_difference(&[2.5, 2.1, 1.3], &[2.0, 2.0, 1.0]).unwrap();
        assert!((d.mean - 0.3).abs() < 1e-12);
        let half = 4.303 * 0.2 / 3f64.sqrt();
        let [lo, hi] = d.interval.unwrap();
        assert!((lo - (0.3 - half)).abs() < 1e-9 && (hi - (0.3 + half)).abs() < 1e-9);
        assert_eq!((d.ahead, d.behind, d.seeds), (3, 0, 3));
        assert!(
            !d.clearly_ahead(),
            "three seeds this spread do not settle it: {d:?}"
        );
    }

    #[test]
    fn consistent_gains_are_clearly_ahead_and_mixed_ones_are_not() {
        let base = [2.07, 2.89, 1.97, 1.71, 1.82];
        let consistent = paired_seed_difference(&[2.65, 2.92, 2.35, 2.01, 1.99], &base).unwrap();
        assert!(consistent.clearly_ahead(), "{consistent:?}");
        assert_eq!(consistent.ahead, 5);
        let mixed = paired_seed_difference(&[2.14, 2.99, 2.23, 1.35, 1.51], &base).unwrap();
        assert!(!mixed.clearly_ahead(), "{mixed:?}");
        assert_eq!((mixed.ahead, mixed.behind), (3, 2));
    }

    #[test]
    fn one_seed_has_no_interval_and_mismatched_rows_no_difference() {
        let one = paired_seed_difference(&[1.5], &[1.0]).unwrap();
        assert_eq!(one.interval, None);
        assert!(!one.clearly_ahead());
        assert!(paired_seed_difference(&[1.0, 2.0], &[1.0]).is_none());
        assert!(paired_seed_difference(&[], &[]).is_none());
    }
}

//! Feature statistics as LeRobot stores them: min, max, mean, std, count and the quantiles
//! q01, q10, q50, q90, q99, per dimension (per channel for images, values in [0, 1]).

use serde_json::{Value, json};

pub const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];

/// Statistics of one feature, one entry per dimension (or channel).
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureStats {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    pub count: usize,
    /// q01, q10, q50, q90, q99, each per dimension.
    pub quantiles: [Vec<f64>; 5],
    /// Images keep LeRobot's [C, 1, 1] nesting.
    pub image: bool,
}

/// Linear-interpolation quantile of sorted values (numpy's default).
fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// Quantile from a 256-bin histogram of u8 values, linear between neighbouring values.
fn quantile_hist(hist: &[u64; 256], total: u64, q: f64) -> f64 {
    if total == 0 {
        return 0.0;
    }
    let pos = q * (total - 1) as f64;
    let value_at = |rank: u64| {
        let mut seen = 0;
        for (v, c) in hist.iter().enumerate() {
            seen += c;
            if seen > rank {
                return v as f64;
            }
        }
        255.0
    };
    let lo = pos.floor() as u64;
    let hi = pos.ceil() as u64;
    let (a, b) = (value_at(lo), value_at(hi));
    a + (b - a) * (pos - lo as f64)
}

/// Per-channel histograms of RGB frames, so image statistics (quantiles included) are exact
/// without keeping the pixels.
#[derive(Debug, Clone)]
pub struct ImageStatsAcc {
    hist: [[u64; 256]; 3],
    frames: usize,
}

impl Default for ImageStatsAcc {
    fn default() -> Self {
        Self {
            hist: [[0; 256]; 3],
            frames: 0,
        }
    }
}

impl ImageStatsAcc {
    pub fn add(&mut self, rgb: &[u8]) {
        self.frames += 1;
        for px in rgb.chunks_exact(3) {
            for (h, &v) in self.hist.iter_mut().zip(px) {
                h[v as usize] += 1;
            }
        }
    }

    pub fn stats(&self) -> FeatureStats {
        let hist = &self.hist;
        let mut out = FeatureStats::empty(3, self.frames, true);
        for (c, h) in hist.iter().enumerate() {
            let total: u64 = h.iter().sum();
            let n = total.max(1) as f64;
            let mean = h
                .iter()
                .enumerate()
                .map(|(v, k)| v as f64 * *k as f64)
                .sum::<f64>()
                / n;
            let var = h
                .iter()
                .enumerate()
                .map(|(v, k)| (v as f64 - mean).powi(2) * *k as f64)
                .sum::<f64>()
                / n;
            out.min[c] = h.iter().position(|k| *k > 0).unwrap_or(0) as f64 / 255.0;
            out.max[c] = h.iter().rposition(|k| *k > 0).unwrap_or(0) as f64 / 255.0;
            out.mean[c] = mean / 255.0;
            out.std[c] = var.sqrt() / 255.0;
            for (i, (_, q)) in QUANTILES.iter().enumerate() {
                out.quantiles[i][c] = quantile_hist(h, total, *q) / 255.0;
            }
        }
        out
    }
}

impl FeatureStats {
    /// Statistics of `values` laid out as rows of `dim`.
    pub fn numeric(values: &[f64], dim: usize) -> Self {
        let dim = dim.max(1);
        let count = values.len() / dim;
        let mut out = Self::empty(dim, count, false);
        for d in 0..dim {
            let mut col: Vec<f64> = values.iter().skip(d).step_by(dim).copied().collect();
            col.sort_by(|a, b| a.total_cmp(b));
            let n = col.len().max(1) as f64;
            let mean = col.iter().sum::<f64>() / n;
            let var = col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
            out.min[d] = col.first().copied().unwrap_or(0.0);
            out.max[d] = col.last().copied().unwrap_or(0.0);
            out.mean[d] = mean;
            out.std[d] = var.sqrt();
            for (i, (_, q)) in QUANTILES.iter().enumerate() {
                out.quantiles[i][d] = quantile_sorted(&col, *q);
            }
        }
        out
    }

    /// Statistics of RGB frames per channel, scaled to [0, 1].
    pub fn images<'a>(frames: impl Iterator<Item = &'a [u8]>) -> Self {
        let mut acc = ImageStatsAcc::default();
        frames.for_each(|f| acc.add(f));
        acc.stats()
    }

    fn empty(dim: usize, count: usize, image: bool) -> Self {
        let z = vec![0.0; dim];
        Self {
            min: z.clone(),
            max: z.clone(),
            mean: z.clone(),
            std: z.clone(),
            count,
            quantiles: [z.clone(), z.clone(), z.clone(), z.clone(), z],
            image,
        }
    }

    fn shaped(&self, v: &[f64]) -> Value {
        if self.image {
            json!(v.iter().map(|x| vec![vec![*x]]).collect::<Vec<_>>())
        } else {
            json!(v)
        }
    }

    /// The `stats.json` entry: `{min, max, mean, std, count, q01, ...}`.
    pub fn to_json(&self) -> Value {
        let mut m = serde_json::Map::new();
        m.insert("min".into(), self.shaped(&self.min));
        m.insert("max".into(), self.shaped(&self.max));
        m.insert("mean".into(), self.shaped(&self.mean));
        m.insert("std".into(), self.shaped(&self.std));
        m.insert("count".into(), json!([self.count]));
        for (i, (name, _)) in QUANTILES.iter().enumerate() {
            m.insert((*name).into(), self.shaped(&self.quantiles[i]));
        }
        Value::Object(m)
    }

    /// Reads a `stats.json` entry back (for normalisation).
    pub fn from_json(v: &Value) -> Option<Self> {
        let flat = |key: &str| -> Option<Vec<f64>> {
            fn walk(v: &Value, out: &mut Vec<f64>) {
                match v {
                    Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
                    Value::Number(n) => out.push(n.as_f64().unwrap_or(0.0)),
                    _ => {}
                }
            }
            let mut out = Vec::new();
            walk(v.get(key)?, &mut out);
            Some(out)
        };
        let image = matches!(v.get("mean"), Some(Value::Array(a)) if matches!(a.first(), Some(Value::Array(_))));
        Some(Self {
            min: flat("min")?,
            max: flat("max")?,
            mean: flat("mean")?,
            std: flat("std")?,
            count: flat("count")
                .and_then(|c| c.first().copied())
                .unwrap_or(0.0) as usize,
            quantiles: QUANTILES.map(|(name, _)| flat(name).unwrap_or_default()),
            image,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numeric_stats_match_hand_computed_values() {
        // Two dimensions: [0, 1, 2, 3] and [10, 10, 10, 10].
        let v = [0.0, 10.0, 1.0, 10.0, 2.0, 10.0, 3.0, 10.0];
        let s = FeatureStats::numeric(&v, 2);
        assert_eq!(s.count, 4);
        assert_eq!(
            (s.min.clone(), s.max.clone()),
            (vec![0.0, 10.0], vec![3.0, 10.0])
        );
        assert_eq!(s.mean, vec![1.5, 10.0]);
        assert!((s.std[0] - 1.25f64.sqrt()).abs() < 1e-12 && s.std[1] == 0.0);
        assert!((s.quantiles[2][0] - 1.5).abs() < 1e-12, "median");
        assert!((s.quantiles[0][0] - 0.03).abs() < 1e-12, "q01 interpolates");
    }

    #[test]
    fn image_stats_are_per_channel_in_unit_range_and_nested() {
        let frame = [255u8, 0, 51, 255, 0, 102];
        let s = FeatureStats::images([&frame[..]].into_iter());
        assert_eq!(s.count, 1);
        assert_eq!(s.max, vec![1.0, 0.0, 0.4]);
        assert!((s.mean[2] - 0.3).abs() < 1e-12);
        let j = s.to_json();
        assert_eq!(j["max"], json!([[[1.0]], [[0.0]], [[0.4]]]));
        assert_eq!(FeatureStats::from_json(&j).unwrap().max, s.max);
    }
}

//! What the RTG head and RWR learn from: the return-to-go of the chosen reward mode (with the
//! ablated components removed), and RWR's discounted returns and batch-normalised weights.

use reinbot_core::vocab::{PerComponent, RewardComponent, RewardMode, RwrWeighting};
use reinbot_data::episode::Episode;

use crate::TrainError;

fn column<'a>(ep: &'a Episode, key: &str) -> Result<(usize, &'a [f32]), TrainError> {
    ep.f32(key).ok_or_else(|| {
        TrainError::Data(format!(
            "the episode has no `{key}` column; run `reinbot reward DATASET` first"
        ))
    })
}

/// RTG per step for `mode`, `[len × mode.rtg_dim()]`, with dropped components taken out of
/// the total (dense modes only; sparse modes have no components).
pub fn episode_rtg(
    ep: &Episode,
    mode: RewardMode,
    keep: PerComponent<bool>,
) -> Result<Vec<f32>, TrainError> {
    let key = mode.rtg_column();
    let (dim, v) = column(ep, key)?;
    if !mode.is_dense() {
        return Ok(v.to_vec());
    }
    let full = RewardMode::DenseFull.rtg_dim();
    if dim != full {
        return Err(TrainError::Data(format!(
            "`{key}` has {dim} values per step, expected {full}"
        )));
    }
    let mut out = Vec::with_capacity(v.len() / full * mode.rtg_dim());
    for row in v.chunks_exact(full) {
        let mut total = row[0];
        let mut parts: PerComponent<f32> = std::array::from_fn(|i| row[1 + i]);
        for c in RewardComponent::ALL {
            if !keep[c.index()] {
                total -= parts[c.index()];
                parts[c.index()] = 0.0;
            }
        }
        out.push(total);
        if mode == RewardMode::DenseFull {
            out.extend(parts);
        }
    }
    Ok(out)
}

/// Per-step reward of `mode` (RWR's r_i).
pub fn episode_rewards(ep: &Episode, mode: RewardMode) -> Result<Vec<f32>, TrainError> {
    Ok(column(ep, mode.reward_column())?.1.to_vec())
}

/// RWR weights over the batch, normalised to mean 1 over the valid entries (0 elsewhere):
/// the discounted return itself (clipped at 0), or exp of its batch-standardised value.
pub fn rwr_weights(returns: &[f32], valid: &[f32], weighting: RwrWeighting) -> Vec<f32> {
    match weighting {
        RwrWeighting::Return => return_weights(returns, valid),
        RwrWeighting::Exponential => exponential_weights(returns, valid),
    }
}

/// The paper's appendix: the action loss weighted by G_t itself. A batch whose returns are
/// all 0 (sparse rewards far from success) weighs every step alike.
fn return_weights(returns: &[f32], valid: &[f32]) -> Vec<f32> {
    let g: Vec<f64> = returns
        .iter()
        .zip(valid)
        .map(|(r, v)| if *v > 0.5 { (*r as f64).max(0.0) } else { 0.0 })
        .collect();
    let n = valid.iter().filter(|v| **v > 0.5).count();
    let sum: f64 = g.iter().sum();
    if n == 0 {
        return vec![0.0; returns.len()];
    }
    if sum <= 1e-12 {
        return valid.iter().map(|v| (*v > 0.5) as u8 as f32).collect();
    }
    g.iter().map(|x| (x / sum * n as f64) as f32).collect()
}

/// Exp of the batch-standardised return: higher return, larger weight, whatever the reward's
/// units.
fn exponential_weights(returns: &[f32], valid: &[f32]) -> Vec<f32> {
    let idx: Vec<usize> = (0..returns.len()).filter(|&i| valid[i] > 0.5).collect();
    if idx.is_empty() {
        return vec![0.0; returns.len()];
    }
    let n = idx.len() as f64;
    let mean = idx.iter().map(|&i| returns[i] as f64).sum::<f64>() / n;
    let var = idx
        .iter()
        .map(|&i| (returns[i] as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    let std = var.sqrt().max(1e-6);
    let z: Vec<f64> = idx
        .iter()
        .map(|&i| (returns[i] as f64 - mean) / std)
        .collect();
    let zmax = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = z.iter().map(|v| (v - zmax).exp()).collect();
    let sum: f64 = e.iter().sum();
    let mut out = vec![0.0f32; returns.len()];
    for (k, &i) in idx.iter().enumerate() {
        out[i] = (e[k] / sum * n) as f32;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rwr_weights_follow_the_returns_and_average_one() {
        let returns = [3.0, 1.0, 2.0, 100.0];
        let valid = [1.0, 1.0, 1.0, 0.0];
        let w = rwr_weights(&returns, &valid, RwrWeighting::Exponential);
        assert!(w[0] > w[2] && w[2] > w[1], "{w:?}");
        assert_eq!(w[3], 0.0);
        let mean = (w[0] + w[1] + w[2]) / 3.0;
        assert!((mean - 1.0).abs() < 1e-5);
        // The weight of G_t is exp(z_t) up to normalisation: check the ratio.
        let std = (2.0f64 / 3.0).sqrt();
        let ratio = (w[0] / w[1]) as f64;
        assert!((ratio - (2.0 / std).exp()).abs() < 1e-3, "{ratio}");
        // Equal returns give equal weights.
        assert_eq!(
            rwr_weights(&[5.0, 5.0], &[1.0, 1.0], RwrWeighting::Exponential),
            vec![1.0, 1.0]
        );
    }

    #[test]
    fn return_weights_are_proportional_to_the_return_and_average_one() {
        let w = rwr_weights(
            &[3.0, 1.0, -2.0, 100.0],
            &[1.0, 1.0, 1.0, 0.0],
            RwrWeighting::Return,
        );
        // G = 3, 1, 0 (clipped) over 3 valid entries: weights 3·3/4, 1·3/4, 0; padding 0.
        assert_eq!(w, vec![2.25, 0.75, 0.0, 0.0]);
        // All-zero returns (sparse, far from success) weigh the valid steps alike.
        assert_eq!(
            rwr_weights(&[0.0, 0.0, 0.0], &[1.0, 1.0, 0.0], RwrWeighting::Return),
            vec![1.0, 1.0, 0.0]
        );
    }
}

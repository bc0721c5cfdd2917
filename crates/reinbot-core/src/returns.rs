//! Returns from per-step rewards: the reward pass's returns-to-go and RWR's weights.

/// g_t = Σ_{i ≥ t} γ^{i−t} r_i (γ = 1: the paper's plain sum).
pub fn discounted_return(rewards: &[f32], gamma: f32) -> Vec<f32> {
    let mut out = vec![0.0; rewards.len()];
    let mut acc = 0.0;
    for t in (0..rewards.len()).rev() {
        acc = rewards[t] + gamma * acc;
        out[t] = acc;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_return_sums_the_discounted_future() {
        assert_eq!(
            discounted_return(&[1.0, 2.0, 3.0], 1.0),
            vec![6.0, 5.0, 3.0]
        );
        let g = discounted_return(&[1.0, 0.0, 2.0], 0.9);
        let want = [1.0 + 0.81 * 2.0, 0.9 * 2.0, 2.0];
        for (a, b) in g.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{g:?}");
        }
    }
}

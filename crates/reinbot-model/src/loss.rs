//! ReinboT's training loss (paper Eq. 11, docs/DESIGN.md §3):
//! L = λ·L_RTG + L_arm + w_g·L_gripper + w_i·L_image + β·KL, each term a mean over the steps
//! (and chunk entries) that exist; with `outcome` conditioning also w_o·L_outcome.

use burn::prelude::*;

use crate::config::{LossConfig, ModelConfig, RtgConditioning};
use crate::model::TrainOutput;
use crate::vision::patchify;
use reinbot_core::{AdvantageEstimate, AdvantageSignal, ValueComponent};

/// The targets of a batch of windows [b, t, …].
#[derive(Debug, Clone)]
pub struct Targets {
    /// [b, t], 1 for real steps.
    pub valid: Tensor<2>,
    /// [b, t, rtg dim], already divided by `rtg_scale`.
    pub rtg: Option<Tensor<3>>,
    /// What the RTG targets were divided by (1: raw returns). L_RTG is reported on the raw
    /// scale (the expectile loss times `rtg_scale²`), so that λ means what it means in the
    /// paper whatever the network's output scale.
    pub rtg_scale: f64,
    /// [b, t, 1]: 1 where the step's episode succeeds (`outcome` conditioning only).
    pub outcome: Option<Tensor<3>>,
    /// [b, t, k, arm] normalised.
    pub arm: Tensor<4>,
    /// [b, t, k] in {0, 1}: gripper open.
    pub gripper_open: Tensor<3>,
    /// [b, t, k], 1 where the chunk entry lies inside the episode.
    pub chunk_present: Tensor<3>,
    /// Per camera, the frame Δ ahead [b, t, 3, h, w].
    pub future: Vec<Tensor<5>>,
    /// [b, t], 1 where the frame Δ ahead exists.
    pub future_present: Tensor<2>,
    /// [b, t] per-step weight of the action terms (RWR); None = 1.
    pub action_weight: Option<Tensor<2>>,
    /// Whether the action terms of this batch are advantage-weighted where the loss asks for
    /// it (`loss.advantage_beta`); false during `loss.advantage_warmup_steps`.
    pub advantage: bool,
}

impl Targets {
    /// The true value that `conditioning` feeds the action decoder in training.
    pub fn value(&self, conditioning: RtgConditioning) -> Option<&Tensor<3>> {
        match conditioning {
            RtgConditioning::Hidden => None,
            RtgConditioning::Value => self.rtg.as_ref(),
            RtgConditioning::Outcome | RtgConditioning::Success => self.outcome.as_ref(),
        }
    }
}

/// What each loss term is divided by: the counts of the entries it averages over, in the
/// whole batch. A data-parallel shard divides its sums by the whole batch's counts, so that the
/// shards' losses (and gradients) add up to the whole batch's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Denominators {
    /// Valid steps (KL, outcome; ×rtg dim for L_RTG).
    pub steps: f64,
    /// Chunk entries inside the episode at valid steps (arm, gripper).
    pub chunk_entries: f64,
    /// Valid steps whose future frame exists (image).
    pub future_frames: f64,
}

impl Denominators {
    pub fn of(y: &Targets) -> Self {
        let [b, t] = y.valid.dims();
        let count = |x: Tensor<1>| x.into_scalar::<f32>() as f64;
        let valid = y.valid.clone();
        Self {
            steps: count(valid.clone().sum()),
            chunk_entries: count(
                (y.chunk_present.clone() * valid.clone().reshape([b, t, 1])).sum(),
            ),
            future_frames: count((y.future_present.clone() * valid).sum()),
        }
    }
}

/// The total and each term, as scalars `[1]`.
#[derive(Debug, Clone)]
pub struct Losses {
    pub total: Tensor<1>,
    /// L_RTG on the raw return scale.
    pub rtg: Option<Tensor<1>>,
    /// λ, to log λ·L_RTG beside the action loss.
    pub rtg_weight: f64,
    /// The outcome's expectile loss (`outcome` conditioning).
    pub outcome: Option<Tensor<1>>,
    pub arm: Tensor<1>,
    pub gripper: Tensor<1>,
    pub image: Option<Tensor<1>>,
    pub kl: Tensor<1>,
    /// The advantage weights' effective sample size as a fraction of the valid steps,
    /// 1 / mean(w²) with mean(w) = 1 (1: uniform weights), where they apply.
    pub advantage_ess: Option<Tensor<1>>,
}

impl Losses {
    /// (name, value) of every term, for logging.
    pub fn values(&self) -> Vec<(&'static str, f32)> {
        let v = |t: &Tensor<1>| t.clone().into_scalar::<f32>();
        let mut out = vec![("total", v(&self.total))];
        if let Some(r) = &self.rtg {
            let r = v(r);
            out.push(("rtg", r));
            out.push(("rtg_weighted", r * self.rtg_weight as f32));
        }
        if let Some(o) = &self.outcome {
            out.push(("outcome", v(o)));
        }
        out.push(("arm", v(&self.arm)));
        out.push(("gripper", v(&self.gripper)));
        if let Some(i) = &self.image {
            out.push(("image", v(i)));
        }
        out.push(("kl", v(&self.kl)));
        if let Some(e) = &self.advantage_ess {
            out.push(("advantage_ess", v(e)));
        }
        out
    }
}

/// Σ x·mask / max(Σ mask, 1): a mean over the entries that exist.
pub fn masked_mean<const D: usize>(x: Tensor<D>, mask: Tensor<D>) -> Tensor<1> {
    let n = mask.clone().sum().clamp_min(1.0);
    (x * mask).sum() / n
}

/// Expectile regression: |m − 1(Δ<0)|·Δ² with Δ = target − prediction, per entry. m = 0.5 is
/// half the squared error; m > 0.5 penalises predicting below the target more, which pushes
/// the prediction towards the upper expectile (the best return the data shows).
pub fn expectile<const D: usize>(prediction: Tensor<D>, target: Tensor<D>, m: f64) -> Tensor<D> {
    let diff = target - prediction;
    let below = diff.clone().lower_elem(0.0).float();
    let weight = below * (1.0 - 2.0 * m) + m;
    weight * diff.powi_scalar(2)
}

/// How advantage weights are made from an advantage: exp(β·Â), at most `clip`, scaled to mean 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeightRule {
    pub beta: f64,
    /// The largest weight before scaling (AWR's clip).
    pub clip: f64,
    /// What a return advantage is divided by (`None`: standardised over the batch).
    pub scale: Option<f64>,
}

/// Per-step advantage weights [b, t] (no gradient): exp(β·Â) with Â = g − ĝ of the `value`
/// entry of the RTG vector (or summed over it) divided by `rule.scale`, else standardised over
/// the valid steps, clipped, scaled to mean 1 over the valid steps (0 at padding).
pub fn advantage_weights(
    predicted: Tensor<3>,
    target: Tensor<3>,
    valid: &Tensor<2>,
    value: ValueComponent,
    estimate: AdvantageEstimate,
    rule: WeightRule,
) -> Tensor<2> {
    let [b, t, d] = target.dims();
    let gap = target - predicted.detach();
    let residual = match value.index() {
        Some(i) => gap.slice([0..b, 0..t, i.min(d - 1)..i.min(d - 1) + 1]),
        None => gap.sum_dim(2),
    }
    .reshape([b, t]);
    let (advantage, counted) = match estimate {
        AdvantageEstimate::ReturnToGo => (residual, valid.clone()),
        AdvantageEstimate::OneStep => one_step(residual, valid),
    };
    let mean = masked_mean(advantage.clone(), counted.clone());
    let centred = advantage - mean.reshape([1, 1]).expand([b, t]);
    let scaled = match rule.scale {
        Some(scale) => centred / scale,
        None => {
            let var = masked_mean(centred.clone().powi_scalar(2), counted.clone());
            centred / (var.sqrt() + 1e-6).reshape([1, 1]).expand([b, t])
        }
    };
    // Steps without an estimate (the window's last, for one-step) weigh as an average one.
    exp_weights(scaled * counted, valid, rule)
}

/// The one-step advantage r_t + ĝ_{t+1} − ĝ_t from the residuals e = g − ĝ (r_t = g_t − g_{t+1},
/// so it is e_t − e_{t+1}) [b, t], and where it exists: both steps valid. 0 elsewhere.
fn one_step(residual: Tensor<2>, valid: &Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    let [b, t] = residual.dims();
    if t < 2 {
        return (residual.zeros_like(), valid.zeros_like());
    }
    let now = residual.clone().slice([0..b, 0..t - 1]);
    let next = residual.slice([0..b, 1..t]);
    let both = valid.clone().slice([0..b, 0..t - 1]) * valid.clone().slice([0..b, 1..t]);
    let pad = Tensor::<2>::zeros([b, 1], &valid.device());
    (
        Tensor::cat(vec![(now - next) * both.clone(), pad.clone()], 1),
        Tensor::cat(vec![both, pad], 1),
    )
}

/// Per-step weights [b, t] (no gradient) from the episode's outcome o ∈ {0, 1} against the
/// head's predicted outcome ô: exp(β·(o − ô)), scaled to mean 1 over the valid steps. A
/// failure from a state the head expects to succeed from counts e^{−β·ô} as much.
pub fn outcome_advantage_weights(
    predicted: Tensor<3>,
    outcome: Tensor<3>,
    valid: &Tensor<2>,
    rule: WeightRule,
) -> Tensor<2> {
    let [b, t, _] = outcome.dims();
    let advantage = (outcome - predicted.detach()).reshape([b, t]);
    exp_weights(advantage, valid, rule)
}

/// exp(β·advantage) [b, t], clipped at `rule.clip`, 0 at padding, scaled to mean 1 over the
/// valid steps, without gradient.
fn exp_weights(advantage: Tensor<2>, valid: &Tensor<2>, rule: WeightRule) -> Tensor<2> {
    let [b, t] = advantage.dims();
    let w = (advantage * rule.beta).clamp_max(rule.clip.ln()).exp() * valid.clone();
    let norm = masked_mean(w.clone(), valid.clone()).clamp_min(1e-6);
    (w / norm.reshape([1, 1]).expand([b, t])).detach()
}

/// Smooth L1 (Huber / β), per entry.
pub fn smooth_l1<const D: usize>(prediction: Tensor<D>, target: Tensor<D>, beta: f64) -> Tensor<D> {
    let d = (prediction - target).abs();
    let quad = d.clone().clamp_max(beta);
    quad.clone().powi_scalar(2) * (0.5 / beta) + (d - quad)
}

/// Binary cross-entropy on logits, per entry, in the overflow-free form.
pub fn bce_with_logits<const D: usize>(logits: Tensor<D>, target: Tensor<D>) -> Tensor<D> {
    logits.clone().clamp_min(0.0) - logits.clone() * target + logits.abs().neg().exp().log1p()
}

/// KL(N(μ, σ²) ‖ N(0, 1)) summed over the latent: [n, latent] → [n].
pub fn kl_standard_normal(mu: Tensor<2>, logvar: Tensor<2>) -> Tensor<1> {
    let n = mu.dims()[0];
    let per = (logvar.clone() + 1.0 - mu.powi_scalar(2) - logvar.exp()) * -0.5;
    per.sum_dim(1).reshape([n])
}

/// MAE's per-patch normalisation of target pixels: [n, patches, pixels].
pub fn normalise_patches(patches: Tensor<3>) -> Tensor<3> {
    let mean = patches.clone().mean_dim(2);
    let var = (patches.clone() - mean.clone()).powi_scalar(2).mean_dim(2);
    (patches - mean) / (var + 1e-6).sqrt()
}

/// Σ x·mask / max(count, 1): `masked_mean` with the count given.
fn masked_sum_over<const D: usize>(x: Tensor<D>, mask: Tensor<D>, count: f64) -> Tensor<1> {
    (x * mask).sum() / count.max(1.0)
}

/// The advantage weights [b, t] of this batch's steps, where the loss asks for them, the batch
/// is past the warm-up and the network predicts what the signal needs.
fn step_weights(loss: &LossConfig, out: &TrainOutput, y: &Targets) -> Option<Tensor<2>> {
    if loss.advantage_beta <= 0.0 || !y.advantage {
        return None;
    }
    let rule = WeightRule {
        beta: loss.advantage_beta,
        clip: loss.advantage_clip,
        scale: loss.advantage_scale,
    };
    let pred = out.rtg.as_ref()?;
    match loss.advantage_signal {
        AdvantageSignal::Return => y.rtg.as_ref().map(|target| {
            advantage_weights(
                pred.rtg.clone(),
                target.clone(),
                &y.valid,
                loss.advantage_value,
                loss.advantage_estimate,
                rule,
            )
        }),
        AdvantageSignal::Outcome => {
            pred.outcome
                .as_ref()
                .zip(y.outcome.as_ref())
                .map(|(p, target)| {
                    outcome_advantage_weights(p.clone(), target.clone(), &y.valid, rule)
                })
        }
    }
}

/// The total loss and its terms, each sum divided by `den` (the whole batch's counts when `y`
/// is one shard of it).
pub fn reinbot_loss_over(
    cfg: &ModelConfig,
    loss: &LossConfig,
    out: &TrainOutput,
    y: &Targets,
    den: &Denominators,
) -> Losses {
    let [b, t, k, arm_dim] = y.arm.dims();
    let n = b * t;
    let valid = y.valid.clone();
    let present = y.chunk_present.clone() * valid.clone().reshape([b, t, 1]);
    let mut weight = y
        .action_weight
        .clone()
        .map(|w| w.reshape([b, t, 1]))
        .unwrap_or_else(|| valid.clone().reshape([b, t, 1]).ones_like());
    let advantage = step_weights(loss, out, y);
    if let Some(w) = &advantage {
        weight = weight * w.clone().reshape([b, t, 1]);
    }
    let weighted = present * weight;

    let arm_pred = out.actions.arm.clone().reshape([b, t, k, arm_dim]);
    let arm_err = smooth_l1(arm_pred, y.arm.clone(), loss.smooth_l1_beta).mean_dim(3);
    let arm = masked_sum_over(
        arm_err.reshape([b, t, k]),
        weighted.clone(),
        den.chunk_entries,
    );

    let grip_logits = out.actions.gripper_logits.clone().reshape([b, t, k]);
    let gripper = masked_sum_over(
        bce_with_logits(grip_logits, y.gripper_open.clone()),
        weighted,
        den.chunk_entries,
    );

    let kl = match &out.actions.posterior {
        Some((mu, logvar)) => masked_sum_over(
            kl_standard_normal(mu.clone(), logvar.clone()),
            valid.clone().reshape([n]),
            den.steps,
        ),
        None => Tensor::<1>::zeros([1], &valid.device()),
    };

    let rtg = match (&out.rtg, &y.rtg) {
        (Some(pred), Some(target)) => {
            let d = target.dims()[2];
            let e = expectile(pred.rtg.clone(), target.clone(), loss.expectile);
            let mask = valid.clone().reshape([b, t, 1]).expand([b, t, d]);
            let mean = masked_sum_over(e, mask, den.steps * d as f64);
            Some(mean * y.rtg_scale.powi(2))
        }
        _ => None,
    };

    let outcome = match (
        out.rtg.as_ref().and_then(|r| r.outcome.as_ref()),
        &y.outcome,
    ) {
        (Some(pred), Some(target)) => Some(masked_sum_over(
            expectile(pred.clone(), target.clone(), loss.expectile),
            valid.clone().reshape([b, t, 1]),
            den.steps,
        )),
        _ => None,
    };

    let image = cfg.image_decoder.as_ref().and_then(|dec| {
        if out.images.is_empty() {
            return None;
        }
        let mut present = y.future_present.clone() * valid.clone();
        if loss.advantage_on_image
            && let Some(w) = &advantage
        {
            present = present * w.clone();
        }
        let mut sum = Tensor::<1>::zeros([1], &valid.device());
        for (pred, future) in out.images.iter().zip(&y.future) {
            let [_, _, c, hh, ww] = future.dims();
            let target =
                normalise_patches(patchify(future.clone().reshape([n, c, hh, ww]), dec.patch));
            let [_, np, pix] = target.dims();
            let err = (pred.clone().reshape([n, np, pix]) - target)
                .powi_scalar(2)
                .mean_dim(2)
                .mean_dim(1)
                .reshape([b, t]);
            sum = sum + masked_sum_over(err, present.clone(), den.future_frames);
        }
        Some(sum / out.images.len() as f64)
    });

    let mut total = arm.clone() + gripper.clone() * loss.gripper + kl.clone() * loss.kl;
    if let Some(r) = &rtg {
        total = total + r.clone() * loss.rtg;
    }
    if let Some(o) = &outcome {
        total = total + o.clone() * loss.outcome;
    }
    if let Some(i) = &image {
        total = total + i.clone() * loss.image;
    }
    let advantage_ess = advantage.map(|w| {
        masked_mean(w.powi_scalar(2), valid.clone())
            .clamp_min(1e-12)
            .recip()
    });
    Losses {
        total,
        rtg,
        rtg_weight: loss.rtg,
        outcome,
        arm,
        gripper,
        image,
        kl,
        advantage_ess,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t1(v: &[f32]) -> Tensor<1> {
        Tensor::from_floats(v, &Device::flex())
    }
    fn vals(t: Tensor<1>) -> Vec<f32> {
        t.into_data().try_to_vec::<f32>().unwrap()
    }
    fn close(a: &[f32], b: &[f32]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-6 + 1e-5 * y.abs(), "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn expectile_at_one_half_is_half_the_squared_error() {
        let pred = t1(&[0.0, 1.0, -2.0, 3.0]);
        let target = t1(&[1.0, -1.0, 0.5, 3.0]);
        close(&vals(expectile(pred, target, 0.5)), &[0.5, 2.0, 3.125, 0.0]);
    }

    #[test]
    fn expectile_above_one_half_punishes_underestimates_more() {
        // Δ = target − prediction: +1 (prediction too low) weighs m, −1 weighs 1 − m.
        let e = vals(expectile(t1(&[0.0, 2.0]), t1(&[1.0, 1.0]), 0.9));
        close(&e, &[0.9, 0.1]);
        // Δ = ±2: 0.9·4 and 0.1·4.
        close(
            &vals(expectile(t1(&[-1.0, 3.0]), t1(&[1.0, 1.0]), 0.9)),
            &[3.6, 0.4],
        );
    }

    #[test]
    fn smooth_l1_bce_and_kl_match_their_formulas() {
        close(
            &vals(smooth_l1(t1(&[0.0, 0.0, 0.0]), t1(&[0.5, -2.0, 1.0]), 1.0)),
            &[0.125, 1.5, 0.5],
        );
        let bce = vals(bce_with_logits(t1(&[0.0, 2.0, -3.0]), t1(&[1.0, 0.0, 0.0])));
        let want: Vec<f32> = [(0.0f64, 1.0f64), (2.0, 0.0), (-3.0, 0.0)]
            .iter()
            .map(|&(x, y)| {
                let p = 1.0 / (1.0 + (-x).exp());
                (-(y * p.ln() + (1.0 - y) * (1.0 - p).ln())) as f32
            })
            .collect();
        close(&bce, &want);
        // Large logits do not overflow.
        assert!(vals(bce_with_logits(t1(&[200.0]), t1(&[0.0])))[0].is_finite());
        let device = Device::flex();
        let mu = Tensor::<2>::from_floats([[0.0, 1.0], [0.0, 0.0]], &device);
        let logvar = Tensor::<2>::from_floats([[0.0, 0.0], [2f32.ln(), 0.0]], &device);
        // KL = ½ Σ (σ² + μ² − 1 − ln σ²).
        close(
            &vals(kl_standard_normal(mu, logvar)),
            &[0.5, 0.5 * (2.0 - 1.0 - 2f32.ln())],
        );
    }

    #[test]
    fn advantage_weights_favour_returns_above_the_prediction_and_ignore_padding() {
        let device = Device::flex();
        let rule = |beta: f64, clip: f64| WeightRule {
            beta,
            clip,
            scale: None,
        };
        // One window of four steps, a 2-wide RTG vector [total, r1]; the last step is padding.
        // The totals' advantages are 4, 0, −4; r1's run the other way.
        let predicted =
            Tensor::<3>::from_floats([[[5.0, 5.0], [5.0, 5.0], [5.0, 5.0], [0.0, 0.0]]], &device);
        let target = Tensor::<3>::from_floats(
            [[[9.0, 4.0], [5.0, 5.0], [1.0, 6.0], [100.0, 100.0]]],
            &device,
        );
        let valid = Tensor::<2>::from_floats([[1.0, 1.0, 1.0, 0.0]], &device);
        let weights = |value: ValueComponent, r: WeightRule| {
            vals(
                advantage_weights(
                    predicted.clone(),
                    target.clone(),
                    &valid,
                    value,
                    AdvantageEstimate::ReturnToGo,
                    r,
                )
                .reshape([4]),
            )
        };
        let w = weights(ValueComponent::Total, rule(1.0, 20.0));
        assert!(w[0] > w[1] && w[1] > w[2], "{w:?}");
        assert_eq!(w[3], 0.0);
        close(&[(w[0] + w[1] + w[2]) / 3.0], &[1.0]);
        // Advantages 4, 0, −4 over the valid steps: standardised ±√1.5, weights ∝ e^{±√1.5}.
        let e = 1.5f32.sqrt().exp();
        let z = (e + 1.0 + 1.0 / e) / 3.0;
        close(&w[..3], &[e / z, 1.0 / z, 1.0 / e / z]);
        // The value entry decides which steps are favoured: r1's advantages are −1, 0, 1.
        let r1 = weights(ValueComponent::R1, rule(1.0, 20.0));
        close(&r1[..3], &[w[2], w[1], w[0]]);
        // Summed over the vector, the advantages are 3, 0, −3: standardised as the totals.
        close(&weights(ValueComponent::Sum, rule(1.0, 20.0)), &w);
        // A larger β sharpens them; a clip at 1 caps the two above-average steps alike.
        let sharp = weights(ValueComponent::Total, rule(3.0, 20.0));
        assert!(sharp[0] > w[0] && sharp[2] < w[2], "{sharp:?}");
        let capped = weights(ValueComponent::Total, rule(3.0, 1.0));
        assert!(
            capped[0] == capped[1] && capped[2] < capped[1],
            "{capped:?}"
        );
        // A fixed scale keeps the advantages' own size: 4 / 8 = 0.5, where standardising made
        // them ±1.22; a batch of small residuals keeps small weights.
        let fixed = WeightRule {
            scale: Some(8.0),
            ..rule(1.0, 20.0)
        };
        let e = 0.5f32.exp();
        let z = (e + 1.0 + 1.0 / e) / 3.0;
        close(
            &weights(ValueComponent::Total, fixed)[..3],
            &[e / z, 1.0 / z, 1.0 / e / z],
        );
    }

    #[test]
    fn one_step_advantages_favour_the_step_after_which_the_value_rises() {
        let device = Device::flex();
        // Returns-to-go 3, 2, 2, 0 (rewards 1, 0, 2) against values 3, 1, 2, 0: the one-step
        // advantages r + ĝ' − ĝ are 1 + 1 − 3 = −1, 0 + 2 − 1 = 1, 2 + 0 − 2 = 0; the last step
        // has no next one.
        let predicted = Tensor::<3>::from_floats([[[3.0], [1.0], [2.0], [0.0]]], &device);
        let target = Tensor::<3>::from_floats([[[3.0], [2.0], [2.0], [0.0]]], &device);
        let valid = Tensor::<2>::from_floats([[1.0, 1.0, 1.0, 1.0]], &device);
        let w = vals(
            advantage_weights(
                predicted,
                target,
                &valid,
                ValueComponent::Total,
                AdvantageEstimate::OneStep,
                WeightRule {
                    beta: 1.0,
                    clip: 20.0,
                    scale: None,
                },
            )
            .reshape([4]),
        );
        // Standardised over the three steps that have one: −√1.5, √1.5, 0; the last weighs as
        // the mean does.
        let e = 1.5f32.sqrt().exp();
        let z = (1.0 / e + e + 1.0 + 1.0) / 4.0;
        close(&w, &[1.0 / e / z, e / z, 1.0 / z, 1.0 / z]);
    }

    #[test]
    fn outcome_weights_discount_failures_from_states_expected_to_succeed() {
        let device = Device::flex();
        let predicted = Tensor::<3>::from_floats([[[0.9], [0.9], [0.2], [0.5]]], &device);
        let outcome = Tensor::<3>::from_floats([[[1.0], [0.0], [1.0], [1.0]]], &device);
        let valid = Tensor::<2>::from_floats([[1.0, 1.0, 1.0, 0.0]], &device);
        let w = vals(
            outcome_advantage_weights(
                predicted,
                outcome,
                &valid,
                WeightRule {
                    beta: 2.0,
                    clip: 20.0,
                    scale: None,
                },
            )
            .reshape([4]),
        );
        let raw = [
            (2.0f32 * 0.1).exp(),
            (2.0f32 * -0.9).exp(),
            (2.0f32 * 0.8).exp(),
        ];
        let mean = raw.iter().sum::<f32>() / 3.0;
        close(&w, &[raw[0] / mean, raw[1] / mean, raw[2] / mean, 0.0]);
    }

    #[test]
    fn masked_mean_ignores_masked_entries_and_patches_are_normalised() {
        let m = masked_mean(t1(&[1.0, 100.0, 3.0]), t1(&[1.0, 0.0, 1.0]));
        close(&vals(m), &[2.0]);
        let device = Device::flex();
        let p = Tensor::<3>::from_floats([[[1.0, 2.0, 3.0, 4.0]]], &device);
        let n = normalise_patches(p).reshape([4]);
        let v = vals(n);
        let mean: f32 = v.iter().sum::<f32>() / 4.0;
        let var: f32 = v.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / 4.0;
        assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-4, "{v:?}");
    }
}

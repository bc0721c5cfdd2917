//! Changes to a run config, written once: `reinbot train`'s flags (with the `clap` feature),
//! a study row's settings (TOML) and the study pipeline's per-stage budget all are a
//! [`TrainOverrides`], applied by [`TrainOverrides::apply`], which refuses what the chosen
//! variant cannot use instead of dropping it.

use std::path::PathBuf;

use reinbot_core::{
    AdvantageEstimate, AdvantageSignal, RewardComponent, RewardMode, RtgConditioning, RtgScale,
    RwrWeighting, Source, Stage, ValueComponent, Variant,
};
use serde::{Deserialize, Serialize};

use crate::{TrainConfig, TrainError};

/// What to change in a [`TrainConfig`]; every field left out keeps the config's value.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
#[serde(default, deny_unknown_fields)]
pub struct TrainOverrides {
    /// What is trained [default: reinbot].
    #[cfg_attr(feature = "clap", arg(long, value_enum))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub variant: Option<Variant>,
    /// Which episodes [default: pretrain].
    #[cfg_attr(feature = "clap", arg(long, value_enum))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stage: Option<Stage>,
    /// Start from this run or model directory (fine-tuning).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub init_from: Option<PathBuf>,
    /// Which return the RTG head learns (and RWR weights by) [default: dense_full].
    #[cfg_attr(feature = "clap", arg(long, value_enum))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reward_mode: Option<RewardMode>,
    /// Drop reward component r_i (i = 1..4) from the RTG ("w/o r_i"); repeatable.
    #[cfg_attr(feature = "clap", arg(long, value_name = "I"))]
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub without: Vec<usize>,
    /// Expectile m of the RTG loss.
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expectile: Option<f64>,
    /// λ, the weight of the RTG loss (L_RTG is on the raw return scale whatever --rtg-scale).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rtg_weight: Option<f64>,
    /// Weight each step's action loss by exp(β·advantage), the advantage being the true minus
    /// the RTG head's predicted return-to-go, standardised per batch unless --advantage-scale
    /// is given (ours; 0: the paper's).
    #[cfg_attr(feature = "clap", arg(long, value_name = "BETA"))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub advantage_beta: Option<f64>,
    /// What that advantage measures: `return` (the RTG vector) or `outcome` (the episode's
    /// success; the RTG head then also predicts it).
    #[cfg_attr(feature = "clap", arg(long, value_enum, requires = "advantage_beta"))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub advantage_signal: Option<AdvantageSignal>,
    /// Which entry of the RTG vector the return advantage measures [default: total].
    #[cfg_attr(feature = "clap", arg(long, value_enum, requires = "advantage_beta"))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub advantage_value: Option<ValueComponent>,
    /// How the return advantage is estimated: `return_to_go` (g − ĝ) or `one_step`
    /// (r + ĝ' − ĝ within the window) [default: return_to_go].
    #[cfg_attr(feature = "clap", arg(long, value_enum, requires = "advantage_beta"))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub advantage_estimate: Option<AdvantageEstimate>,
    /// The largest advantage weight before the weights are scaled to mean 1 [default: 20].
    #[cfg_attr(feature = "clap", arg(long, requires = "advantage_beta"))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub advantage_clip: Option<f64>,
    /// Divide the return advantage by this, in the return's units, instead of standardising
    /// it over the batch [default: standardised].
    #[cfg_attr(feature = "clap", arg(long, requires = "advantage_beta"))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub advantage_scale: Option<f64>,
    /// Optimiser steps of plain imitation before the weights start (the head learns a value
    /// first) [default: 0].
    #[cfg_attr(
        feature = "clap",
        arg(long, value_name = "STEPS", requires = "advantage_beta")
    )]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub advantage_warmup: Option<usize>,
    /// Weight the future-image loss by the advantage too.
    #[cfg_attr(feature = "clap", arg(long, requires = "advantage_beta"))]
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub advantage_on_image: bool,
    /// What the RTG head's targets are divided by [default: raw, the paper's scale].
    #[cfg_attr(feature = "clap", arg(long, value_enum))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rtg_scale: Option<RtgScale>,
    /// What conditions the action decoder besides the action token [default: hidden].
    #[cfg_attr(feature = "clap", arg(long, value_enum))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rtg_conditioning: Option<RtgConditioning>,
    /// With value conditioning: probability of zeroing a training window's return.
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub value_dropout: Option<f64>,
    /// The action decoder does not read ĝ_hidden (the RTG head becomes auxiliary; with value,
    /// outcome or success conditioning the value is all it reads of the return).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub no_hidden_to_actions: bool,
    /// The RTG decoder's gradient stops at the backbone: the return is estimated from features
    /// the action loss alone shapes (ours; the paper lets it through).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub detach_rtg: bool,
    /// Weight of the outcome loss with outcome or success conditioning [default: 1].
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outcome_weight: Option<f64>,
    /// How RWR weighs the action loss by the discounted return [default: return].
    #[cfg_attr(feature = "clap", arg(long, value_enum))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rwr_weighting: Option<RwrWeighting>,
    /// Pre-train on these data sources only (comma-separated) [default: all].
    #[cfg_attr(feature = "clap", arg(long, value_enum, value_delimiter = ','))]
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub sources: Vec<Source>,
    /// Pre-train on the episodes whose task succeeded only (filtered behaviour cloning).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub successful_only: bool,
    /// Pre-train on the episodes whose return at t = 0 (under --reward-mode) is in this top
    /// fraction of their task's, e.g. 0.25 (filtered behaviour cloning by return).
    #[cfg_attr(feature = "clap", arg(long, value_name = "FRACTION"))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub top_fraction: Option<f64>,
    /// Seed of every random choice (init, order, augmentation, noise).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Stop after this many optimiser steps (overrides --epochs).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps: Option<usize>,
    /// Passes over the training windows.
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epochs: Option<f64>,
    /// Windows per step.
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batch: Option<usize>,
    /// Threads each step's batch is split over (data-parallel shards; default 2).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shards: Option<usize>,
    /// Windows per forward pass within a shard (gradients summed; bounds memory).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub micro_batch: Option<usize>,
    /// Peak learning rate (after warm-up, before the cosine decay).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lr: Option<f64>,
    /// Epochs of linear learning-rate warm-up.
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warmup_epochs: Option<f64>,
    /// Write a checkpoint every N steps (the last few are kept).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint_every: Option<usize>,
    /// Validation loss every N steps (and at the end).
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub val_every: Option<usize>,
    /// Windows used per validation pass.
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub val_windows: Option<usize>,
}

/// Refusal of an option `variant` cannot use.
fn unused(option: &str, variant: Variant, reads: &str) -> TrainError {
    TrainError::Config {
        path: option.into(),
        message: format!(
            "the {variant} variant has no use for it ({reads}); drop it or choose --variant {}",
            if reads.contains("RWR") {
                Variant::Rwr
            } else {
                Variant::Reinbot
            }
        ),
    }
}

impl TrainOverrides {
    /// The options given that only an RTG branch reads, by their flag names.
    fn rtg_options(&self) -> Vec<&'static str> {
        [
            ("--without", !self.without.is_empty()),
            ("--expectile", self.expectile.is_some()),
            ("--rtg-weight", self.rtg_weight.is_some()),
            ("--advantage-beta", self.advantage_beta.is_some()),
            ("--advantage-value", self.advantage_value.is_some()),
            ("--advantage-estimate", self.advantage_estimate.is_some()),
            ("--advantage-clip", self.advantage_clip.is_some()),
            ("--advantage-scale", self.advantage_scale.is_some()),
            ("--advantage-warmup", self.advantage_warmup.is_some()),
            ("--advantage-on-image", self.advantage_on_image),
            ("--rtg-scale", self.rtg_scale.is_some()),
            ("--rtg-conditioning", self.rtg_conditioning.is_some()),
            ("--value-dropout", self.value_dropout.is_some()),
            ("--no-hidden-to-actions", self.no_hidden_to_actions),
            ("--detach-rtg", self.detach_rtg),
            ("--outcome-weight", self.outcome_weight.is_some()),
        ]
        .into_iter()
        .filter_map(|(flag, given)| given.then_some(flag))
        .collect()
    }

    /// The variant these overrides train when applied to a config of `variant`.
    pub fn variant_over(&self, variant: Variant) -> Variant {
        self.variant.unwrap_or(variant)
    }

    /// Writes every given field into `cfg`. An option the resulting variant cannot use (an
    /// RTG-branch option without the RTG branch, a return for GR-1, RWR's weighting for
    /// another variant) or a component number outside 1..4 is an error naming the option.
    pub fn apply(&self, cfg: &mut TrainConfig) -> Result<(), TrainError> {
        let variant = self.variant_over(cfg.variant);
        if variant != Variant::Reinbot
            && let Some(flag) = self.rtg_options().first()
        {
            return Err(unused(flag, variant, "only the RTG branch reads it"));
        }
        let weighting = [
            ("--advantage-signal", self.advantage_signal.is_some()),
            ("--advantage-value", self.advantage_value.is_some()),
            ("--advantage-estimate", self.advantage_estimate.is_some()),
            ("--advantage-clip", self.advantage_clip.is_some()),
            ("--advantage-scale", self.advantage_scale.is_some()),
            ("--advantage-warmup", self.advantage_warmup.is_some()),
            ("--advantage-on-image", self.advantage_on_image),
        ];
        if self.advantage_beta.is_none()
            && let Some((flag, _)) = weighting.iter().find(|(_, given)| *given)
        {
            return Err(TrainError::Config {
                path: (*flag).into(),
                message: "weights nothing without --advantage-beta; give both".into(),
            });
        }
        // Filtered imitation by return ranks episodes by a return, which GR-1 does not read.
        if variant == Variant::Gr1 && self.reward_mode.is_some() && self.top_fraction.is_none() {
            return Err(unused("--reward-mode", variant, "GR-1 reads no return"));
        }
        if variant != Variant::Rwr && self.rwr_weighting.is_some() {
            return Err(unused(
                "--rwr-weighting",
                variant,
                "only RWR weighs by return",
            ));
        }
        cfg.variant = variant;
        set(&mut cfg.stage, self.stage);
        if let Some(p) = &self.init_from {
            cfg.init_from = Some(p.clone());
        }
        set(&mut cfg.reward_mode, self.reward_mode);
        for &i in &self.without {
            let c = RewardComponent::from_number(i).ok_or_else(|| TrainError::Config {
                path: "--without".into(),
                message: format!(
                    "takes a reward component 1..{}, got {i}",
                    RewardComponent::COUNT
                ),
            })?;
            cfg.components[c.index()] = false;
        }
        set(&mut cfg.model.loss.expectile, self.expectile);
        set(&mut cfg.model.loss.rtg, self.rtg_weight);
        set(&mut cfg.model.loss.outcome, self.outcome_weight);
        if let Some(beta) = self.advantage_beta {
            let signal = self
                .advantage_signal
                .unwrap_or(cfg.model.loss.advantage_signal);
            cfg.model.weight_actions_by_advantage(beta, signal);
        }
        let loss = &mut cfg.model.loss;
        set(&mut loss.advantage_value, self.advantage_value);
        set(&mut loss.advantage_estimate, self.advantage_estimate);
        set(&mut loss.advantage_clip, self.advantage_clip);
        if self.advantage_scale.is_some() {
            loss.advantage_scale = self.advantage_scale;
        }
        set(&mut loss.advantage_warmup_steps, self.advantage_warmup);
        loss.advantage_on_image |= self.advantage_on_image;
        set(&mut cfg.data.rtg_scale, self.rtg_scale);
        set(&mut cfg.rwr_weighting, self.rwr_weighting);
        let branch_options = self.rtg_conditioning.is_some()
            || self.value_dropout.is_some()
            || self.no_hidden_to_actions
            || self.detach_rtg;
        match cfg.model.rtg.as_mut() {
            Some(r) => {
                set(&mut r.conditioning, self.rtg_conditioning);
                set(&mut r.value_dropout, self.value_dropout);
                r.hidden_to_actions &= !self.no_hidden_to_actions;
                r.detach_backbone |= self.detach_rtg;
            }
            None if branch_options => {
                return Err(TrainError::Config {
                    path: "model.rtg".into(),
                    message: "the config has no RTG branch for the RTG options given".into(),
                });
            }
            None => {}
        }
        if !self.sources.is_empty() {
            cfg.data.sources = self.sources.clone();
        }
        cfg.data.successful_only |= self.successful_only;
        if self.top_fraction.is_some() {
            cfg.data.top_fraction = self.top_fraction;
        }
        set(&mut cfg.seed, self.seed);
        if let Some(e) = self.epochs {
            cfg.optim.epochs = e;
            cfg.optim.max_steps = None;
        }
        if let Some(s) = self.steps {
            cfg.optim.max_steps = Some(s);
        }
        set(&mut cfg.optim.batch, self.batch);
        if let Some(s) = self.shards {
            cfg.optim.shards = s.max(1);
        }
        if self.micro_batch.is_some() {
            cfg.optim.micro_batch = self.micro_batch;
        }
        set(&mut cfg.optim.lr, self.lr);
        set(&mut cfg.optim.warmup_epochs, self.warmup_epochs);
        set(&mut cfg.checkpoint_every, self.checkpoint_every);
        set(&mut cfg.val_every, self.val_every);
        set(&mut cfg.val_windows, self.val_windows);
        Ok(())
    }
}

fn set<T>(field: &mut T, value: Option<T>) {
    if let Some(v) = value {
        *field = v;
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use reinbot_core::Preset;

    use super::*;

    fn config() -> TrainConfig {
        TrainConfig::for_preset(Preset::Tiny, Path::new("data"), Path::new("out"))
    }

    #[test]
    fn given_fields_are_written_and_the_rest_kept() {
        let mut cfg = config();
        let before = config();
        TrainOverrides {
            rtg_conditioning: Some(RtgConditioning::Value),
            no_hidden_to_actions: true,
            without: vec![3],
            steps: Some(7),
            seed: Some(9),
            ..Default::default()
        }
        .apply(&mut cfg)
        .unwrap();
        let rtg = cfg.model.rtg.as_ref().unwrap();
        assert_eq!(rtg.conditioning, RtgConditioning::Value);
        assert!(!rtg.hidden_to_actions);
        assert!(!cfg.components[RewardComponent::Smoothness.index()]);
        assert_eq!((cfg.optim.max_steps, cfg.seed), (Some(7), 9));
        assert_eq!(cfg.optim.lr, before.optim.lr);
        assert_eq!(cfg.variant, before.variant);
        // Nothing given changes nothing.
        let mut same = config();
        TrainOverrides::default().apply(&mut same).unwrap();
        assert_eq!(same.to_toml(), before.to_toml());
    }

    #[test]
    fn an_option_the_variant_cannot_use_is_refused_by_name() {
        let refused = |o: TrainOverrides| o.apply(&mut config()).unwrap_err().to_string();
        let gr1 = |o: TrainOverrides| TrainOverrides {
            variant: Some(Variant::Gr1),
            ..o
        };
        let e = refused(gr1(TrainOverrides {
            rtg_conditioning: Some(RtgConditioning::Value),
            ..Default::default()
        }));
        assert!(e.contains("--rtg-conditioning") && e.contains("gr1"), "{e}");
        let e = refused(gr1(TrainOverrides {
            reward_mode: Some(RewardMode::Sparse),
            ..Default::default()
        }));
        assert!(e.contains("--reward-mode"), "{e}");
        let e = refused(TrainOverrides {
            rwr_weighting: Some(RwrWeighting::Return),
            ..Default::default()
        });
        assert!(e.contains("--rwr-weighting") && e.contains("rwr"), "{e}");
        // A study row's TOML is not checked by clap's `requires`: apply refuses it itself.
        let e = refused(TrainOverrides {
            advantage_signal: Some(AdvantageSignal::Outcome),
            ..Default::default()
        });
        assert!(
            e.contains("--advantage-signal") && e.contains("--advantage-beta"),
            "{e}"
        );
        let e = refused(TrainOverrides {
            without: vec![5],
            ..Default::default()
        });
        assert!(e.contains("--without") && e.contains("got 5"), "{e}");
        // A config already of the GR-1 variant refuses them as well.
        let mut cfg = config();
        cfg.variant = Variant::Gr1;
        let e = TrainOverrides {
            detach_rtg: true,
            ..Default::default()
        }
        .apply(&mut cfg)
        .unwrap_err()
        .to_string();
        assert!(e.contains("--detach-rtg"), "{e}");
    }

    #[test]
    fn overrides_read_from_toml_refuse_unknown_fields() {
        let o: TrainOverrides =
            toml::from_str("variant = \"rwr\"\nreward_mode = \"sparse\"\nsteps = 10").unwrap();
        assert_eq!(o.variant, Some(Variant::Rwr));
        assert_eq!(o.reward_mode, Some(RewardMode::Sparse));
        let text = toml::to_string(&o).unwrap();
        assert_eq!(toml::from_str::<TrainOverrides>(&text).unwrap(), o);
        let e = toml::from_str::<TrainOverrides>("rtg_condition = \"value\"").unwrap_err();
        assert!(e.to_string().contains("rtg_condition"), "{e}");
    }
}

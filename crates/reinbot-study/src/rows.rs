//! A study's rows (read from `studies/*.toml`): which variant, return and ablation each trains.

use reinbot_core::{RewardMode, Variant};
use reinbot_train::TrainOverrides;
use serde::{Deserialize, Serialize};

/// One row of a study: a name and what it changes in the preset's run config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Row {
    pub name: String,
    /// GR-1 trained on the annotated episodes only (no pre-training).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub annotated_only: bool,
    /// The row's changes to the run config, as `reinbot train`'s flags make them; the study
    /// adds its stage, seed and budget.
    #[serde(default)]
    pub train: TrainOverrides,
}

impl Row {
    /// Pre-trained on all data, fine-tuned on the annotated episodes, every reward component.
    /// GR-1 reads no return, so its row does not set one.
    pub fn new(name: impl Into<String>, variant: Variant, reward_mode: RewardMode) -> Self {
        Self {
            name: name.into(),
            annotated_only: false,
            train: TrainOverrides {
                variant: Some(variant),
                reward_mode: (variant != Variant::Gr1).then_some(reward_mode),
                ..Default::default()
            },
        }
    }

    /// The row with `change` made to its overrides.
    pub fn with(mut self, change: impl FnOnce(&mut TrainOverrides)) -> Self {
        change(&mut self.train);
        self
    }

    /// The return the row's RTG head learns (the preset's, dense_full, when it sets none).
    pub fn reward_mode(&self) -> RewardMode {
        self.train.reward_mode.unwrap_or(RewardMode::DenseFull)
    }
}

/// Imitation on every episode, the row the seeded tables compare the others with.
pub const BASELINE_ROW: &str = "GR-1 (all data)";

/// The λ of Fig. 3's m sweep (the preset's).
pub const FIG3_LAMBDA: f64 = 1e-3;
/// The m of Fig. 3's λ sweep (the preset's).
pub const FIG3_EXPECTILE: f64 = 0.9;

/// The rows whose name contains one of `patterns` (case-insensitive; all rows when there are
/// no patterns). `None` when the patterns select nothing.
pub fn select(rows: Vec<Row>, patterns: &[String]) -> Option<Vec<Row>> {
    if patterns.is_empty() {
        return Some(rows);
    }
    let picked: Vec<Row> = rows
        .into_iter()
        .filter(|r| {
            patterns
                .iter()
                .any(|p| r.name.to_lowercase().contains(&p.to_lowercase()))
        })
        .collect();
    (!picked.is_empty()).then_some(picked)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_patterns_select_by_name_and_an_empty_selection_is_none() {
        let rows = crate::Study::load("table1").unwrap().rows;
        let picked = select(rows.clone(), &["gr-1 (all".into(), "FULL".into()]).unwrap();
        let names: Vec<&str> = picked.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "GR-1 (all data)",
                "ReinboT (dense, full)",
                "ReinboT (dense, full, no hidden)",
                "ReinboT (dense, full, detached)",
                "ReinboT (dense, full, no hidden, λ = 0)",
                "ReinboT (dense, full, value)",
                "ReinboT (dense, full, outcome)",
                "ReinboT (dense, full, success)",
                "ReinboT (dense, full, success, no hidden)",
                "ReinboT (dense, full, success, no hidden, no outcome loss)",
                "ReinboT (dense, full, advantage-weighted)",
                "ReinboT (dense, full, advantage after warm-up)",
                "ReinboT (dense, full, outcome-weighted)",
                "ReinboT (dense, full, outcome-weighted, no hidden, detached)",
                "ReinboT (dense, full, successful episodes)",
                "ReinboT (dense, full, success, no hidden, λ = 0)",
                "ReinboT (dense, full, success, no hidden, detached)"
            ]
        );
        let table2: Vec<String> = crate::Study::load("table2")
            .unwrap()
            .rows
            .into_iter()
            .map(|r| r.name)
            .collect();
        assert_eq!(
            table2,
            [
                "ReinboT (full)",
                "w/o r1 (sub-goal achievement)",
                "w/o r2 (task progress)",
                "w/o r3 (behaviour smoothness)",
                "w/o r4 (task completion)",
                "w/o ReturnToGo (GR-1)"
            ]
        );
        assert_eq!(select(rows.clone(), &[]).unwrap().len(), rows.len());
        assert!(select(rows, &["nothing like it".into()]).is_none());
    }

    #[test]
    fn fig3_sweeps_lambda_at_the_default_m_and_m_at_the_default_lambda() {
        let rows = crate::Study::load("fig3").unwrap().rows;
        let point = |r: &Row| (r.train.rtg_weight.unwrap(), r.train.expectile.unwrap());
        let lambdas: Vec<f64> = rows
            .iter()
            .map(point)
            .filter(|p| p.1 == FIG3_EXPECTILE)
            .map(|p| p.0)
            .collect();
        let ms: Vec<f64> = rows
            .iter()
            .map(point)
            .filter(|p| p.0 == FIG3_LAMBDA)
            .map(|p| p.1)
            .collect();
        assert_eq!(lambdas, [1e-4, 1e-3, 1e-2, 1e-1]);
        assert_eq!(ms, [0.9, 0.5, 0.7, 0.99]);
        assert_eq!(rows[1].name, "ReinboT (λ = 1e-3, m = 0.9)");
        // The shared point trains exactly as Table 1's ReinboT (dense, full).
        for preset in reinbot_core::Preset::ALL {
            let t = reinbot_train::TrainConfig::for_preset(
                *preset,
                std::path::Path::new("data"),
                std::path::Path::new("out"),
            );
            let loss = &t.model.loss;
            assert_eq!((loss.rtg, loss.expectile), (FIG3_LAMBDA, FIG3_EXPECTILE));
        }
    }
}

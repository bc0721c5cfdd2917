//! The rows of the studies: which variant, return and ablation each trains.

use reinbot_core::{RewardComponent, RewardMode, RtgConditioning, Source, Variant};
use reinbot_train::TrainOverrides;

/// One row of a study: a name and what it changes in the preset's run config.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub name: String,
    /// GR-1 trained on the annotated episodes only (no pre-training).
    pub annotated_only: bool,
    /// The row's changes to the run config, as `reinbot train`'s flags make them; the study
    /// adds its stage, seed and budget.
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

    /// The row trained on the annotated episodes only.
    pub fn annotated_only(mut self) -> Self {
        self.annotated_only = true;
        self
    }

    /// The return the row's RTG head learns (the preset's, dense_full, when it sets none).
    pub fn reward_mode(&self) -> RewardMode {
        self.train.reward_mode.unwrap_or(RewardMode::DenseFull)
    }
}

/// Imitation on every episode, the row the seeded tables compare the others with.
pub const BASELINE_ROW: &str = "GR-1 (all data)";

/// `reinbot demo`: ReinboT against GR-1 on the same data.
pub fn demo_rows() -> Vec<Row> {
    vec![
        Row::new(
            "ReinboT (dense, full)",
            Variant::Reinbot,
            RewardMode::DenseFull,
        ),
        Row::new(BASELINE_ROW, Variant::Gr1, RewardMode::DenseFull),
    ]
}

/// The paper's Table 1.
pub fn table1_rows() -> Vec<Row> {
    use RewardMode::*;
    // The decoder reads the episode's outcome (success when acting), not ĝ_hidden, and no
    // outcome loss shapes the backbone.
    let success_only = |name: &str| {
        Row::new(name, Variant::Reinbot, DenseFull).with(|t| {
            t.rtg_conditioning = Some(RtgConditioning::Success);
            t.no_hidden_to_actions = true;
            t.outcome_weight = Some(0.0);
        })
    };
    vec![
        Row::new("GR-1 (annotated data)", Variant::Gr1, DenseFull).annotated_only(),
        Row::new(BASELINE_ROW, Variant::Gr1, DenseFull),
        Row::new("GR-1 (oracle: expert + play data)", Variant::Gr1, DenseFull)
            .with(|t| t.sources = vec![Source::Expert, Source::Play]),
        Row::new("GR-1 (successful episodes)", Variant::Gr1, DenseFull)
            .with(|t| t.successful_only = true),
        Row::new("RWR (sparse)", Variant::Rwr, Sparse),
        Row::new("RWR (sub-goal sparse)", Variant::Rwr, SubgoalSparse),
        Row::new("RWR (dense)", Variant::Rwr, DenseSingle),
        Row::new("ReinboT (sparse)", Variant::Reinbot, Sparse),
        Row::new("ReinboT (sub-goal sparse)", Variant::Reinbot, SubgoalSparse),
        Row::new("ReinboT (dense, single)", Variant::Reinbot, DenseSingle),
        Row::new("ReinboT (dense, full)", Variant::Reinbot, DenseFull),
        // The RTG head as an auxiliary loss only: the action decoder reads nothing of it.
        Row::new(
            "ReinboT (dense, full, no hidden)",
            Variant::Reinbot,
            DenseFull,
        )
        .with(|t| t.no_hidden_to_actions = true),
        // The return estimated from what the action loss alone shapes.
        Row::new(
            "ReinboT (dense, full, detached)",
            Variant::Reinbot,
            DenseFull,
        )
        .with(|t| t.detach_rtg = true),
        // Nothing of the RTG branch but its [RTG] query token: GR-1 plus one idle token.
        Row::new(
            "ReinboT (dense, full, no hidden, λ = 0)",
            Variant::Reinbot,
            DenseFull,
        )
        .with(|t| {
            t.no_hidden_to_actions = true;
            t.rtg_weight = Some(0.0);
        }),
        // ReinboT's network with the RTG loss off: the RTG decoder still feeds ĝ_hidden to the
        // action decoder, shaped by the action loss alone. What the network adds to GR-1
        // without any return (the sparse rows' returns are small enough that λ·L_RTG nearly
        // vanishes beside the dense one's).
        Row::new("ReinboT (λ = 0: no return)", Variant::Reinbot, Sparse)
            .with(|t| t.rtg_weight = Some(0.0)),
        Row::new("ReinboT (dense, full, value)", Variant::Reinbot, DenseFull)
            .with(|t| t.rtg_conditioning = Some(RtgConditioning::Value)),
        Row::new("ReinboT (sparse, value)", Variant::Reinbot, Sparse)
            .with(|t| t.rtg_conditioning = Some(RtgConditioning::Value)),
        Row::new(
            "ReinboT (dense, full, outcome)",
            Variant::Reinbot,
            DenseFull,
        )
        .with(|t| t.rtg_conditioning = Some(RtgConditioning::Outcome)),
        Row::new(
            "ReinboT (dense, full, success)",
            Variant::Reinbot,
            DenseFull,
        )
        .with(|t| t.rtg_conditioning = Some(RtgConditioning::Success)),
        Row::new("ReinboT (sparse, success)", Variant::Reinbot, Sparse)
            .with(|t| t.rtg_conditioning = Some(RtgConditioning::Success)),
        Row::new(
            "ReinboT (dense, full, success, no hidden)",
            Variant::Reinbot,
            DenseFull,
        )
        .with(|t| {
            t.rtg_conditioning = Some(RtgConditioning::Success);
            t.no_hidden_to_actions = true;
        }),
        success_only("ReinboT (dense, full, success, no hidden, no outcome loss)"),
        // The paper's network and test-time pass; the action loss weighted by how much each
        // step's return beats what the RTG head expects from its observation.
        Row::new(
            "ReinboT (dense, full, advantage-weighted)",
            Variant::Reinbot,
            DenseFull,
        )
        .with(|t| t.advantage_beta = Some(1.0)),
        // The same from the episode's outcome, which does not shrink along the episode as a
        // return-to-go does (so late steps are not weighted by a smaller spread).
        Row::new(
            "ReinboT (dense, full, outcome-weighted)",
            Variant::Reinbot,
            DenseFull,
        )
        .with(|t| {
            t.advantage_beta = Some(3.0);
            t.advantage_signal = Some(reinbot_core::AdvantageSignal::Outcome);
        }),
        // The same weights from a head that shapes nothing: actions as GR-1's, the RTG and
        // outcome head on the backbone's [RTG] output without sending gradient back.
        Row::new(
            "ReinboT (dense, full, outcome-weighted, no hidden, detached)",
            Variant::Reinbot,
            DenseFull,
        )
        .with(|t| {
            t.advantage_beta = Some(3.0);
            t.advantage_signal = Some(reinbot_core::AdvantageSignal::Outcome);
            t.no_hidden_to_actions = true;
            t.detach_rtg = true;
        }),
        Row::new(
            "ReinboT (sparse, advantage-weighted)",
            Variant::Reinbot,
            Sparse,
        )
        .with(|t| t.advantage_beta = Some(1.0)),
        // The paper's ReinboT on the filtered data of "GR-1 (successful episodes)".
        Row::new(
            "ReinboT (dense, full, successful episodes)",
            Variant::Reinbot,
            DenseFull,
        )
        .with(|t| t.successful_only = true),
        // Conditioning alone: no return-prediction loss shapes the backbone either.
        success_only("ReinboT (dense, full, success, no hidden, λ = 0)")
            .with(|t| t.rtg_weight = Some(0.0)),
        // The same, with the RTG head trained on the backbone's [RTG] output without shaping it.
        success_only("ReinboT (dense, full, success, no hidden, detached)")
            .with(|t| t.detach_rtg = true),
    ]
}

/// The paper's Table 2: ReinboT without each reward component, and without the RTG branch.
pub fn table2_rows() -> Vec<Row> {
    let without = RewardComponent::ALL.iter().map(|&c| {
        Row::new(
            format!("w/o {} ({})", c.name(), c.title()),
            Variant::Reinbot,
            RewardMode::DenseFull,
        )
        .with(|t| t.without = vec![c.number()])
    });
    std::iter::once(Row::new(
        "ReinboT (full)",
        Variant::Reinbot,
        RewardMode::DenseFull,
    ))
    .chain(without)
    .chain([Row::new(
        "w/o ReturnToGo (GR-1)",
        Variant::Gr1,
        RewardMode::DenseFull,
    )])
    .collect()
}

/// Return conditioning on data where, from the same start and instruction, 12 demonstrations
/// succeed and 20 fail the same way (the `two_mode` recipe): imitation
/// against ReinboT's two ways of conditioning actions, under the sparse and the dense return.
pub fn two_mode_rows() -> Vec<Row> {
    use RewardMode::*;
    let value = |name: &str, mode| {
        Row::new(name, Variant::Reinbot, mode)
            .with(|t| t.rtg_conditioning = Some(RtgConditioning::Value))
    };
    let success = |name: &str, mode| {
        Row::new(name, Variant::Reinbot, mode)
            .with(|t| t.rtg_conditioning = Some(RtgConditioning::Success))
    };
    vec![
        Row::new(BASELINE_ROW, Variant::Gr1, Sparse),
        Row::new("ReinboT (sparse, hidden)", Variant::Reinbot, Sparse),
        value("ReinboT (sparse, value)", Sparse),
        Row::new("ReinboT (dense, full, hidden)", Variant::Reinbot, DenseFull),
        value("ReinboT (dense, full, value)", DenseFull),
        value("ReinboT (dense, single, value)", DenseSingle),
        success("ReinboT (sparse, success)", Sparse),
        success("ReinboT (dense, full, success)", DenseFull),
    ]
}

/// Fig. 5: ReinboT trained with several expectiles m; the figure overlays each one's predicted
/// RTG on the dataset's.
pub fn fig5_rows() -> Vec<Row> {
    let m = |name: &str, m| {
        Row::new(name, Variant::Reinbot, RewardMode::DenseFull).with(|t| t.expectile = Some(m))
    };
    vec![
        m("ReinboT m = 0.5", 0.5),
        m("ReinboT m = 0.7", 0.7),
        m("ReinboT m = 0.9", 0.9),
        m("ReinboT m = 0.99", 0.99),
    ]
}

/// The λ of Fig. 3's m sweep (the preset's).
pub const FIG3_LAMBDA: f64 = 1e-3;
/// The m of Fig. 3's λ sweep (the preset's).
pub const FIG3_EXPECTILE: f64 = 0.9;

/// The paper's Fig. 3: ReinboT (dense, full) under λ ∈ {1e-4 … 1e-1} at m = 0.9, and under
/// m ∈ {0.5, 0.7, 0.9, 0.99} at λ = 1e-3 (one row is in both sweeps).
pub fn fig3_rows() -> Vec<Row> {
    let point = |lambda: f64, m: f64| {
        Row::new(
            format!("ReinboT (λ = {lambda:e}, m = {m})"),
            Variant::Reinbot,
            RewardMode::DenseFull,
        )
        .with(|t| {
            t.rtg_weight = Some(lambda);
            t.expectile = Some(m);
        })
    };
    let lambdas = [1e-4, 1e-3, 1e-2, 1e-1].map(|l| point(l, FIG3_EXPECTILE));
    let ms = [0.5, 0.7, 0.99].map(|m| point(FIG3_LAMBDA, m));
    lambdas.into_iter().chain(ms).collect()
}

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
        let rows = table1_rows();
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
                "ReinboT (dense, full, outcome-weighted)",
                "ReinboT (dense, full, outcome-weighted, no hidden, detached)",
                "ReinboT (dense, full, successful episodes)",
                "ReinboT (dense, full, success, no hidden, λ = 0)",
                "ReinboT (dense, full, success, no hidden, detached)"
            ]
        );
        let table2: Vec<String> = table2_rows().into_iter().map(|r| r.name).collect();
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
        let rows = fig3_rows();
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

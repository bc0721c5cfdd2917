//! # reinbot-eval
//!
//! CALVIN-protocol evaluation of policies in the built-in simulator (docs/DESIGN.md §5): the
//! harness, the scripted-expert and network policies, result tables, paired comparisons over
//! seeds, and rollouts of a policy recorded as a dataset.

pub mod harness;
pub mod policy;
pub mod rollouts;
pub mod stats;

pub use harness::{
    CALVIN_CHAIN_LEN, EvalConfig, EvalResults, StepRecorder, chain_lengths, evaluate,
    evaluate_recorded, pool_seeds, table,
};
pub use policy::{ExpertPolicy, NetworkPolicy, Plan, Policy};
pub use reinbot_core::{ChunkExecution, Suite};
pub use rollouts::{RolloutConfig, RolloutSummary, collect_rollouts};
pub use stats::{SeedDifference, paired_seed_difference};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("eval config: {0}")]
    Config(String),
    #[error("policy: {0}")]
    Policy(String),
    #[error(transparent)]
    Data(#[from] reinbot_data::DataError),
    #[error(transparent)]
    Sim(#[from] reinbot_sim::SimError),
    #[error(transparent)]
    Model(#[from] reinbot_model::ModelError),
}

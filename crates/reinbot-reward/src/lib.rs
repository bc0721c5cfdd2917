//! # reinbot-reward
//!
//! ReinboT's reward densification (paper §4.1, docs/DESIGN.md §2).

pub mod dataset;
pub mod metrics;
pub mod orb;
pub mod plot;
pub mod rank;
pub mod reference;
pub mod reward;
pub mod subgoal;

/// Errors of the reward pass and its config.
#[derive(Debug, thiserror::Error)]
pub enum RewardError {
    #[error(transparent)]
    Data(#[from] reinbot_data::DataError),
    #[error("{file}: the reward pass needs {what}")]
    Missing { file: String, what: String },
    #[error("reward config {file}: {message}")]
    Config { file: String, message: String },
}

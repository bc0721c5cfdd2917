//! # reinbot-eval
//!
//! CALVIN-protocol evaluation of policies in the built-in simulator (DESIGN.md §5): the
//! harness, the scripted-expert and network policies, and result tables.

pub mod harness;
pub mod policy;

pub use harness::{EvalConfig, EvalResults, evaluate, table};
pub use policy::{ChunkExecution, ExpertPolicy, NetworkPolicy, Policy};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("eval config: {0}")]
    Config(String),
    #[error("policy: {0}")]
    Policy(String),
    #[error(transparent)]
    Sim(#[from] reinbot_sim::SimError),
    #[error(transparent)]
    Model(#[from] reinbot_model::ModelError),
}

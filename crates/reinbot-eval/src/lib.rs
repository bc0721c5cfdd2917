//! # reinbot-eval
//!
//! CALVIN-protocol evaluation of policies in the built-in simulator (docs/DESIGN.md §5): the
//! harness, the scripted-expert and network policies, and result tables.

pub mod harness;
pub mod policy;

pub use harness::{
    CALVIN_CHAIN_LEN, EvalConfig, EvalResults, chain_lengths, evaluate, pool_seeds, table,
};
pub use policy::{ExpertPolicy, NetworkPolicy, Policy};
pub use reinbot_core::{ChunkExecution, Suite};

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

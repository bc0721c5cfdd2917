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

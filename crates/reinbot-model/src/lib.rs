//! # reinbot-model
//!
//! The ReinboT network in Burn 0.22 (paper §4.2, DESIGN.md §3). This crate so far holds the
//! configuration presets, GR-1's token layout with its attention mask, and the GPT backbone;
//! the encoders, the RTG / CVAE / image heads, the losses and checkpoints come next.

pub mod backbone;
pub mod block;
pub mod config;
pub mod layout;

pub use backbone::Backbone;
pub use config::{BackboneConfig, ModelConfig};
pub use layout::{Slot, TokenLayout};

//! # reinbot-model
//!
//! The ReinboT network in Burn 0.22 (paper §4.2, docs/DESIGN.md §3): configuration presets, GR-1's
//! token layout and attention mask, the encoders (learned or pretrained text, ViT + perceiver
//! resampler, GR-1's state encoder), the GPT backbone, the RTG decoder, the CVAE action
//! decoder, the future-image decoder, the loss, checkpoints, and MiniLM for real pretrained
//! text features, and the network at test time ([`policy`]).

pub mod allocator;
pub mod attention;
pub mod attention_kernel;
pub mod backbone;
pub mod batch;
pub mod bench;
pub mod block;
pub mod checkpoint;
pub mod config;
pub mod cvae;
pub mod image_decoder;
pub mod layout;
pub mod loss;
pub mod minilm;
pub mod model;
pub mod parallel;
pub mod policy;
pub mod presets;
pub mod proprio;
pub mod random;
pub mod rtg_decoder;
pub mod summary;
pub mod text;
pub mod vision;

pub use backbone::Backbone;
pub use batch::{FrameInput, TrainBatch, synthetic_batch};
pub use config::{BackboneConfig, ModelConfig};
pub use layout::{Slot, TokenLayout};
pub use model::{Act, Observations, ReinboT, TrainOutput};
pub use policy::{NetworkPolicy, Plan};
pub use presets::{PresetSpec, TrainingDefaults};
pub use reinbot_core::Preset;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("model config: `{field}`: {message}")]
    Config { field: String, message: String },
    #[error("model input: {0}")]
    Input(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
}

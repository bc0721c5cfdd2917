//! # reinbot-model
//!
//! The ReinboT network in Burn 0.22 (paper §4.2, docs/DESIGN.md §3): configuration presets, GR-1's
//! token layout and attention mask, the encoders (learned or pretrained text, ViT + perceiver
//! resampler, GR-1's state encoder), the GPT backbone, the RTG decoder, the CVAE action
//! decoder, the future-image decoder, the loss, checkpoints, and MiniLM for real pretrained
//! text features, and the network at test time ([`NetworkPolicy`]).
//!
//! Layers (`attention`, `block`, `rows`, `random`) sit below the parts of the network (`vision`,
//! `text`, `backbone`, heads), which sit below [`ReinboT`] (`model`), below the loss, the batch
//! and the data-parallel step (`parallel`). The modules are private: what a user needs is
//! re-exported here; [`config`], [`checkpoint`], [`device`], [`encoders`], [`minilm`] and [`bench`](mod@bench) are public as a whole.

mod allocator;
mod attention;
mod attention_kernel;
mod backbone;
mod batch;
pub mod bench;
mod block;
pub mod checkpoint;
mod clip;
pub mod config;
mod cvae;
pub mod device;
pub mod encoders;
mod hf_weights;
mod image_decoder;
mod layout;
mod loss;
mod mae;
pub mod minilm;
mod model;
mod parallel;
mod policy;
mod presets;
mod proprio;
mod random;
mod rows;
mod rtg_decoder;
mod summary;
mod text;
mod vision;

pub use allocator::keep_tensor_buffers;
pub use attention::{Attention, AttentionConfig};
pub use backbone::Backbone;
pub use batch::{FrameInput, TrainBatch, synthetic_batch};
pub use block::{Block, BlockConfig};
pub use clip::bpe::ClipTokenizer;
pub use clip::{ClipText, ClipTextConfig, TextFeatures};
pub use config::{BackboneConfig, ModelConfig};
pub use cvae::ActionChunk;
pub use layout::{Slot, TokenLayout};
pub use loss::{Losses, Targets};
pub use mae::{MaeConfig, MaeEncoder, Preprocess};
pub use model::{Act, Observations, ReinboT, TrainOutput};
pub use parallel::{StepGradients, StepPlan, act_in_shards, loss_and_gradients, move_to};
pub use policy::{NetworkPolicy, Plan};
pub use presets::{PresetSpec, TrainingDefaults};
pub use reinbot_core::Preset;
pub use text::{LanguageInput, PAD as PAD_WORD, START as START_WORD, hash_words, words_batch};
pub use vision::Vit;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("model config: `{field}`: {message}")]
    Config { field: String, message: String },
    #[error("model input: {0}")]
    Input(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("device `{device}`: {message}")]
    Device { device: String, message: String },
}

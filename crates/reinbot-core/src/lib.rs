//! # reinbot-core
//!
//! What every reinbot crate shares, with no physics engine and no neural network behind it:
//! - [`vocab`]: the closed sets of choices (reward modes and components, chunk execution,
//!   variants, stages, suites, data sources, camera roles, presets), each defined once.
//! - [`columns`]: dataset column names.
//! - [`device`]: where the network runs (`--device cpu | wgpu[:N] | vulkan[:N] | cuda[:N]`).
//! - [`embodiment`]: a robot's state, action, gripper and camera conventions.
//! - [`image`]: RGB images, PNG bytes, PNG and GIF files.
//! - [`plot`]: the figure canvas.
//! - [`processor`]: raw robot values ↔ the network's normalised inputs and outputs.
//! - [`returns`]: discounted returns of per-step rewards.
//! - [`shard`]: one part of a job that is parallel by episode (`--shard I/N`).

pub mod cameras;
pub mod columns;
pub mod device;
pub mod embodiment;
pub mod image;
pub mod plot;
pub mod processor;
pub mod returns;
pub mod shard;
pub mod vocab;

pub use cameras::CameraChoice;
pub use device::{Backend, DeviceSpec, Devices};
pub use embodiment::{CameraInput, Embodiment, EmbodimentError, Gripper};
pub use image::Image;
pub use processor::Processor;
pub use shard::Shard;
pub use vocab::{
    AdvantageEstimate, AdvantageSignal, CameraFit, CameraRole, ChunkExecution, FailureMode,
    GripperKind, PerComponent, Preset, ReferencePool, RewardComponent, RewardMode, RewardPreset,
    RtgConditioning, RtgScale, RwrWeighting, SceneName, Source, Stage, SubgoalSource, SuccessRule,
    Suite, UnknownName, ValueComponent, Variant, VideoCodec,
};

/// Errors from writing images.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    #[error("writing {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("encoding {path}: {message}")]
    Encode { path: String, message: String },
}

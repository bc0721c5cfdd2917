//! # reinbot-data
//!
//! Robot episode datasets for reinbot:
//! - [`Episode`]: per-step state, scene state, action, camera frames and instruction, with
//!   per-episode metadata (task, source, noise level, success).
//! - [`lerobot`]: the LeRobot v3.0 layout, read and written (images embedded in the data
//!   parquet; MP4-backed cameras decoded with `ffmpeg`). reinbot's own per-episode metadata
//!   goes to `meta/reinbot.json`, which LeRobot ignores.
//! - `collect` (feature `collect`, which links the simulator): mixed-quality datasets from
//!   the built-in simulator, from a recipe.
//! - [`calvin`]: CALVIN's npz format imported.
//! - [`merge`]: several datasets written as one.
//! - [`window`]: training windows (history, action chunks, future frame) over a bounded
//!   episode cache, sized by [`cache_budget`].

pub mod cache_budget;
pub mod calvin;
#[cfg(feature = "collect")]
pub mod collect;
pub mod embodiment;
pub mod episode;
pub mod lerobot;
pub mod merge;
pub mod npy;
pub mod pickle;
pub mod summary;
pub mod video;
pub mod window;

pub use episode::{Column, Episode, EpisodeMeta, Source};
pub use lerobot::{DatasetWriter, LeRobotDataset, WriterOptions};

/// reinbot's per-episode metadata file, next to LeRobot's `meta/info.json`.
pub const REINBOT_META: &str = "reinbot.json";

/// Errors from reading, writing and collecting datasets. Each names the file and what was
/// expected there.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{file}: missing {what}")]
    Missing { file: String, what: String },
    #[error("{file}: not a readable parquet file: {message}")]
    Parquet { file: String, message: String },
    #[error("{file}: invalid JSON: {message}")]
    Json { file: String, message: String },
    #[error("{file}: feature `{feature}`: expected {expected}, found {found}")]
    Shape {
        file: String,
        feature: String,
        expected: String,
        found: String,
    },
    #[error("{file}: codebase_version is `{found}`; this reader supports LeRobot v3.0 (`v3.0`)")]
    Version { file: String, found: String },
    #[error("{file}: {message}")]
    Video { file: String, message: String },
    #[error("{0} already exists (pass --force / overwrite to replace it)")]
    Exists(String),
    #[error("{0}")]
    Invalid(String),
    #[cfg(feature = "collect")]
    #[error(transparent)]
    Sim(#[from] reinbot_sim::SimError),
}

impl DataError {
    pub(crate) fn parquet(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        DataError::Parquet {
            file: path.display().to_string(),
            message: e.to_string(),
        }
    }
}

/// Like [`io_error`], but a file that is not there is reported as missing.
pub(crate) fn open_error(path: &std::path::Path) -> impl Fn(std::io::Error) -> DataError + '_ {
    move |source| match source.kind() {
        std::io::ErrorKind::NotFound => DataError::Missing {
            file: path.display().to_string(),
            what: "the file".into(),
        },
        _ => DataError::Io {
            path: path.display().to_string(),
            source,
        },
    }
}

pub(crate) fn io_error(path: &std::path::Path) -> impl Fn(std::io::Error) -> DataError + '_ {
    move |source| DataError::Io {
        path: path.display().to_string(),
        source,
    }
}

//! # reinbot-train
//!
//! Training on mixed-quality LeRobot datasets (paper §5, Table 4): pre-training on everything,
//! fine-tuning on the annotated part, the ReinboT / GR-1 / RWR variants, reward modes and
//! component ablations; seeded and exactly resumable on CPU; checkpoints written atomically.

pub mod bench;
pub mod config;
pub mod data;
pub mod feature_store;
mod features;
pub mod filter;
pub mod optim;
mod overrides;
pub mod plot;
pub mod processor;
pub mod run;
pub mod targets;

pub use config::{Stage, TrainConfig, Variant};
pub use overrides::TrainOverrides;
pub use processor::Processor;
pub use run::{RunSummary, TrainOptions, train};

use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("{path}: {message}")]
    Config { path: String, message: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("data: {0}")]
    Data(String),
    #[error(transparent)]
    Dataset(#[from] reinbot_data::DataError),
    #[error(transparent)]
    Model(#[from] reinbot_model::ModelError),
    #[error("{0}")]
    Diverged(String),
}

impl TrainError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.display().to_string(),
            source,
        }
    }
}

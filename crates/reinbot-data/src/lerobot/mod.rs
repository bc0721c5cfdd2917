//! LeRobot dataset format v3.0 (docs/DESIGN.md §6), read and written.

pub mod info;
pub mod read;
pub mod stats;
pub mod write;

pub use info::{Feature, Info};
pub use read::{EpisodeEntry, LeRobotDataset, VideoSpan};
pub use stats::FeatureStats;
pub use write::{DatasetWriter, WriteSummary, WriterOptions};

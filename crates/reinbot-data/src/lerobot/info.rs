//! `meta/info.json` of a LeRobot v3.0 dataset.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

pub const CODEBASE_VERSION: &str = "v3.0";
pub const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
pub const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
pub const EPISODES_PATH: &str =
    "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
/// Columns LeRobot adds to every frame.
pub const INDEX_COLUMNS: [&str; 5] = [
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
];

/// One feature: dtype (`float32`, `bool`, `int64`, `image`, `video`, ...), shape and names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Feature {
    pub dtype: String,
    pub shape: Vec<usize>,
    #[serde(default)]
    pub names: Value,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<Value>,
}

impl Feature {
    pub fn is_visual(&self) -> bool {
        self.dtype == "image" || self.dtype == "video"
    }
    /// Values per step for a numeric feature.
    pub fn numel(&self) -> usize {
        self.shape.iter().product::<usize>().max(1)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Info {
    pub codebase_version: String,
    pub fps: u32,
    /// Feature name → feature, in column order.
    pub features: Map<String, Value>,
    pub total_episodes: usize,
    pub total_frames: usize,
    pub total_tasks: usize,
    #[serde(default = "default_chunks")]
    pub chunks_size: usize,
    #[serde(default = "default_data_mb")]
    pub data_files_size_in_mb: u64,
    #[serde(default = "default_video_mb")]
    pub video_files_size_in_mb: u64,
    pub data_path: String,
    #[serde(default)]
    pub video_path: Option<String>,
    #[serde(default)]
    pub robot_type: Option<String>,
    #[serde(default)]
    pub splits: Map<String, Value>,
}

fn default_chunks() -> usize {
    1000
}
fn default_data_mb() -> u64 {
    100
}
fn default_video_mb() -> u64 {
    200
}

impl Info {
    /// The features in declaration order, parsed.
    pub fn feature_list(&self) -> Result<Vec<(String, Feature)>, String> {
        self.features
            .iter()
            .map(|(k, v)| {
                serde_json::from_value::<Feature>(v.clone())
                    .map(|f| (k.clone(), f))
                    .map_err(|e| format!("feature `{k}`: {e} (expected {{dtype, shape, names}})"))
            })
            .collect()
    }

    /// Path of a data file from the template.
    pub fn data_file(&self, chunk: i64, file: i64) -> String {
        fill(&self.data_path, None, chunk, file)
    }

    pub fn video_file(&self, key: &str, chunk: i64, file: i64) -> Option<String> {
        self.video_path
            .as_ref()
            .map(|p| fill(p, Some(key), chunk, file))
    }
}

/// Fills LeRobot's `{chunk_index:03d}`-style path templates.
pub fn fill(template: &str, video_key: Option<&str>, chunk: i64, file: i64) -> String {
    let mut s = template
        .replace("{chunk_index:03d}", &format!("{chunk:03}"))
        .replace("{file_index:03d}", &format!("{file:03}"));
    if let Some(k) = video_key {
        s = s.replace("{video_key}", k);
    }
    s
}

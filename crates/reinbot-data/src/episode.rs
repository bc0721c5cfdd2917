//! The in-memory episode: per-step columns, camera frames and per-episode metadata.

use std::collections::BTreeMap;

use reinbot_core::{Image, SceneName};
use serde::{Deserialize, Serialize};

use crate::DataError;

pub use reinbot_core::Source;
/// Standard feature keys (LeRobot's names).
pub use reinbot_core::columns::{ACTION, DONE, ENV_STATE, IMAGE_PREFIX, REWARD, STATE, SUCCESS};

/// Per-episode facts LeRobot has no field for (kept in `meta/reinbot.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMeta {
    pub source: Source,
    /// The simulator task id (e.g. `open_drawer`); empty for play and imported data.
    #[serde(default)]
    pub sim_task: String,
    /// Action-noise standard deviation the episode was recorded with.
    #[serde(default)]
    pub noise: f32,
    pub success: bool,
    /// Recorded sub-goal steps (ground truth for the sub-goal detector), when known.
    #[serde(default)]
    pub subgoals: Vec<u32>,
    /// The simulator's table layout the episode was recorded in (A for imported data).
    #[serde(default)]
    pub scene: SceneName,
}

impl Default for EpisodeMeta {
    fn default() -> Self {
        Self {
            source: Source::Imported,
            sim_task: String::new(),
            noise: 0.0,
            success: false,
            subgoals: Vec::new(),
            scene: SceneName::A,
        }
    }
}

/// One per-step column.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// `dim` floats per step (dim 1 is stored as a scalar column).
    F32 {
        dim: usize,
        values: Vec<f32>,
    },
    Bool(Vec<bool>),
    I64(Vec<i64>),
}

impl Column {
    pub fn len(&self) -> usize {
        match self {
            Column::F32 { dim, values } => values.len() / (*dim).max(1),
            Column::Bool(v) => v.len(),
            Column::I64(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn dim(&self) -> usize {
        match self {
            Column::F32 { dim, .. } => *dim,
            _ => 1,
        }
    }
    /// Step `t` as floats.
    pub fn row(&self, t: usize) -> Vec<f32> {
        match self {
            Column::F32 { dim, values } => values[t * dim..(t + 1) * dim].to_vec(),
            Column::Bool(v) => vec![v[t] as u8 as f32],
            Column::I64(v) => vec![v[t] as f32],
        }
    }
    /// Every value as f64, row-major (for statistics).
    pub fn as_f64(&self) -> Vec<f64> {
        match self {
            Column::F32 { values, .. } => values.iter().map(|v| *v as f64).collect(),
            Column::Bool(v) => v.iter().map(|b| *b as u8 as f64).collect(),
            Column::I64(v) => v.iter().map(|x| *x as f64).collect(),
        }
    }
    pub fn dtype(&self) -> &'static str {
        match self {
            Column::F32 { .. } => "float32",
            Column::Bool(_) => "bool",
            Column::I64(_) => "int64",
        }
    }
}

/// An episode: `len` steps of columns and camera frames, its instruction and metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// The language instruction (LeRobot's "task"); empty for unlabeled play.
    pub instruction: String,
    pub meta: EpisodeMeta,
    /// Per-step columns by feature key (`observation.state`, `action`, ...).
    pub columns: BTreeMap<String, Column>,
    /// Per-step frames by feature key (`observation.images.static`, ...).
    pub images: BTreeMap<String, Vec<Image>>,
}

impl Episode {
    pub fn new(instruction: impl Into<String>, meta: EpisodeMeta) -> Self {
        Self {
            instruction: instruction.into(),
            meta,
            columns: BTreeMap::new(),
            images: BTreeMap::new(),
        }
    }

    /// Number of steps (taken from the action column, or any column, or any camera).
    pub fn len(&self) -> usize {
        self.columns
            .get(ACTION)
            .or_else(|| self.columns.values().next())
            .map(|c| c.len())
            .or_else(|| self.images.values().next().map(|v| v.len()))
            .unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn f32(&self, key: &str) -> Option<(usize, &[f32])> {
        match self.columns.get(key)? {
            Column::F32 { dim, values } => Some((*dim, values)),
            _ => None,
        }
    }

    /// Checks that every column and camera has `len()` steps and frames share a size.
    pub fn validate(&self) -> Result<(), DataError> {
        let n = self.len();
        for (key, c) in &self.columns {
            if c.len() != n {
                return Err(DataError::Shape {
                    file: "<episode>".into(),
                    feature: key.clone(),
                    expected: format!("{n} steps"),
                    found: format!("{} steps", c.len()),
                });
            }
            if let Column::F32 { dim, values } = c
                && (*dim == 0 || values.len() % dim != 0)
            {
                return Err(DataError::Shape {
                    file: "<episode>".into(),
                    feature: key.clone(),
                    expected: format!("a multiple of {dim} values"),
                    found: format!("{} values", values.len()),
                });
            }
        }
        for (key, frames) in &self.images {
            if frames.len() != n {
                return Err(DataError::Shape {
                    file: "<episode>".into(),
                    feature: key.clone(),
                    expected: format!("{n} frames"),
                    found: format!("{} frames", frames.len()),
                });
            }
            if let Some(first) = frames.first()
                && let Some(bad) = frames
                    .iter()
                    .find(|f| f.width != first.width || f.height != first.height)
            {
                return Err(DataError::Shape {
                    file: "<episode>".into(),
                    feature: key.clone(),
                    expected: format!("{}x{} frames", first.width, first.height),
                    found: format!("a {}x{} frame", bad.width, bad.height),
                });
            }
        }
        Ok(())
    }
}

//! # reinbot-viz
//!
//! An episode as a [rerun](https://rerun.io) recording, the way `lerobot-dataset-viz` shows a
//! LeRobot episode, with what reinbot adds: every camera as an image stream, every per-step
//! column (state, action, r1–r4, the ReturnToGo vectors, success) as scalar plots named by
//! dimension, the sub-goals the reward pass found and the ones the simulator recorded as
//! markers, and the instruction and metadata as text. Everything is on two timelines:
//! `frame` (the step) and `time` (seconds at the dataset's frame rate).
//!
//! Entity paths are the dataset's feature keys with `.` as `/`: `observation/state`,
//! `action`, `reward/components`, `rtg/dense_full`; cameras under `cameras/<name>`
//! (`cameras/static`, `cameras/gripper`); markers under `subgoals/detected` and
//! `subgoals/recorded`; the instruction at `instruction`.
//!
//! Recordings are written for the rerun 0.36 viewer ([`RERUN_SDK_VERSION`]).

use std::path::PathBuf;

use reinbot_core::columns;
use reinbot_core::{Image, RewardComponent};
use reinbot_data::{Column, Episode, LeRobotDataset};

/// The rerun SDK these recordings are made with (for callers that log more to a stream).
pub use rerun;

/// The rerun release whose viewer reads these recordings: `pip install rerun-sdk==0.36.3`.
pub const RERUN_SDK_VERSION: &str = "0.36.3";

/// The recording's application id (what the viewer groups recordings by).
pub const APPLICATION_ID: &str = "reinbot";

/// The step timeline.
pub const FRAME_TIMELINE: &str = "frame";
/// Seconds since the episode started.
pub const TIME_TIMELINE: &str = "time";

#[derive(Debug, thiserror::Error)]
pub enum VizError {
    #[error(transparent)]
    Data(#[from] reinbot_data::DataError),
    #[error("episode {index} does not exist: {path} has {count} episodes (0..{count})")]
    NoSuchEpisode {
        path: String,
        index: usize,
        count: usize,
    },
    #[error("rerun: {0}")]
    Rerun(String),
}

fn rerun_error(e: impl std::fmt::Display) -> VizError {
    VizError::Rerun(e.to_string())
}

/// Where a recording goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Sink {
    /// An `.rrd` file (`rerun FILE` opens it).
    File(PathBuf),
    /// A rerun viewer started from the PATH (`rerun`, from `pip install rerun-sdk`) and fed
    /// live.
    Spawn,
}

/// What a recording holds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RecordingSummary {
    pub frames: usize,
    /// Every entity path logged, sorted.
    pub entities: Vec<String>,
}

/// Opens a recording stream named `name` on `sink`.
pub fn open(name: &str, sink: &Sink) -> Result<rerun::RecordingStream, VizError> {
    let builder = rerun::RecordingStreamBuilder::new(APPLICATION_ID).recording_name(name);
    match sink {
        Sink::File(path) => builder.save(path),
        Sink::Spawn => builder.spawn(),
    }
    .map_err(rerun_error)
}

/// Records episode `index` of `ds` to `sink`.
pub fn record_dataset_episode(
    ds: &LeRobotDataset,
    index: usize,
    sink: &Sink,
) -> Result<RecordingSummary, VizError> {
    if index >= ds.num_episodes() {
        return Err(VizError::NoSuchEpisode {
            path: ds.root().display().to_string(),
            index,
            count: ds.num_episodes(),
        });
    }
    let ep = ds.read_episode(index)?;
    let names = |key: &str| -> Vec<String> {
        ds.features()
            .iter()
            .find(|(k, _)| k == key)
            .and_then(|(_, f)| f.names.as_array().cloned())
            .map(|a| {
                a.iter()
                    .map(|v| v.as_str().unwrap_or_default().to_string())
                    .collect()
            })
            .unwrap_or_default()
    };
    let rec = open(&format!("{} episode {index}", ds.root().display()), sink)?;
    let summary = record_episode(&rec, "", &ep, ds.fps(), &names)?;
    rec.flush_blocking().map_err(rerun_error)?;
    Ok(summary)
}

/// The entity path of a dataset feature key under `prefix`.
pub fn entity_of(prefix: &str, key: &str) -> String {
    let path = match key.strip_prefix(columns::IMAGE_PREFIX) {
        Some(camera) => format!("cameras/{camera}"),
        None => key.replace('.', "/"),
    };
    if prefix.is_empty() {
        path
    } else {
        format!("{prefix}/{path}")
    }
}

/// What each dimension of a column is called: the dataset's feature names where it has them,
/// the reward components and RTG vectors by their meaning, else the index.
fn dimension_names(key: &str, dim: usize, given: &[String]) -> Vec<String> {
    if given.len() == dim && given.iter().all(|n| !n.is_empty()) {
        return given.to_vec();
    }
    let components: Vec<String> = RewardComponent::ALL
        .iter()
        .map(|c| format!("{} {}", c.name(), c.title()))
        .collect();
    if key == columns::COMPONENTS && dim == components.len() {
        return components;
    }
    if key.starts_with("rtg.") && dim == 1 + components.len() {
        return std::iter::once("total".to_string())
            .chain(components)
            .collect();
    }
    if dim == 1 {
        return vec![key.rsplit('.').next().unwrap_or(key).to_string()];
    }
    (0..dim).map(|i| i.to_string()).collect()
}

/// Puts the recording at step `t` on both timelines (frames, and seconds at `fps`).
pub fn set_time(rec: &rerun::RecordingStream, t: usize, fps: u32) {
    rec.set_time_sequence(FRAME_TIMELINE, t as i64);
    rec.set_duration_secs(TIME_TIMELINE, t as f64 / fps.max(1) as f64);
}

/// Logs an RGB frame as an image at `entity`.
pub fn log_image(
    rec: &rerun::RecordingStream,
    entity: &str,
    image: &Image,
) -> Result<(), VizError> {
    rec.log(
        entity,
        &rerun::Image::from_rgb24(image.data.clone(), [image.width, image.height]),
    )
    .map_err(rerun_error)
}

/// Records `ep` under `prefix` (empty: at the root) on the current recording: cameras, every
/// per-step column, sub-goal markers and the instruction. `names(key)` gives a feature's
/// dimension names where known.
pub fn record_episode(
    rec: &rerun::RecordingStream,
    prefix: &str,
    ep: &Episode,
    fps: u32,
    names: &dyn Fn(&str) -> Vec<String>,
) -> Result<RecordingSummary, VizError> {
    let mut entities = Vec::new();
    let at = |path: &str| {
        if prefix.is_empty() {
            path.to_string()
        } else {
            format!("{prefix}/{path}")
        }
    };
    let instruction = at("instruction");
    let meta = &ep.meta;
    let text = format!(
        "{}\n\nsource: {} · task: {} · scene: {} · noise: {} · success: {}",
        if ep.instruction.is_empty() {
            "(no instruction: unannotated)"
        } else {
            &ep.instruction
        },
        meta.source,
        if meta.sim_task.is_empty() {
            "-"
        } else {
            &meta.sim_task
        },
        meta.scene,
        meta.noise,
        meta.success
    );
    rec.log_static(instruction.as_str(), &rerun::TextDocument::new(text))
        .map_err(rerun_error)?;
    entities.push(instruction);
    for (key, col) in &ep.columns {
        let entity = entity_of(prefix, key);
        let dims = dimension_names(key, col.dim(), &names(key));
        rec.log_static(entity.as_str(), &rerun::SeriesLines::new().with_names(dims))
            .map_err(rerun_error)?;
        entities.push(entity);
    }
    let cameras: Vec<(String, &Vec<Image>)> = ep
        .images
        .iter()
        .map(|(k, frames)| (entity_of(prefix, k), frames))
        .collect();
    entities.extend(cameras.iter().map(|(e, _)| e.clone()));
    let columns: Vec<(String, usize, Vec<f64>)> = ep
        .columns
        .iter()
        .map(|(k, c)| (entity_of(prefix, k), c.dim(), c.as_f64()))
        .collect();
    let detected: Vec<bool> = match ep.columns.get(columns::IS_SUBGOAL) {
        Some(Column::Bool(v)) => v.clone(),
        _ => Vec::new(),
    };
    let (detected_entity, recorded_entity) = (at("subgoals/detected"), at("subgoals/recorded"));
    let len = ep.len();
    for t in 0..len {
        set_time(rec, t, fps);
        for (entity, frames) in &cameras {
            if let Some(image) = frames.get(t) {
                log_image(rec, entity, image)?;
            }
        }
        for (entity, dim, values) in &columns {
            let row = &values[t * dim..(t + 1) * dim];
            rec.log(entity.as_str(), &rerun::Scalars::new(row.iter().copied()))
                .map_err(rerun_error)?;
        }
        if detected.get(t).copied().unwrap_or(false) {
            let k = detected[..=t].iter().filter(|d| **d).count();
            rec.log(
                detected_entity.as_str(),
                &rerun::TextLog::new(format!("sub-goal {k} (reward pass)")),
            )
            .map_err(rerun_error)?;
        }
        if let Some(k) = meta.subgoals.iter().position(|&s| s as usize == t) {
            rec.log(
                recorded_entity.as_str(),
                &rerun::TextLog::new(format!("sub-goal {} (simulator)", k + 1)),
            )
            .map_err(rerun_error)?;
        }
    }
    if detected.iter().any(|d| *d) {
        entities.push(detected_entity);
    }
    if meta.subgoals.iter().any(|&s| (s as usize) < len) {
        entities.push(recorded_entity);
    }
    entities.sort();
    Ok(RecordingSummary {
        frames: len,
        entities,
    })
}

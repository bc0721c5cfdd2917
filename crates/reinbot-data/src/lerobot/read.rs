//! Reading LeRobot v3.0 datasets: ours and anyone's (images in parquet or in MP4 videos).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int32Type, Int64Type};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::DataType;
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{ParquetRecordBatchReaderBuilder, RowSelection, RowSelector};
use reinbot_core::Image;
use serde_json::Value;

use super::info::{CODEBASE_VERSION, EPISODES_PATH, Feature, INDEX_COLUMNS, Info, fill};
use super::stats::FeatureStats;
use crate::episode::{Column, Episode, EpisodeMeta, SUCCESS, Source};
use crate::{DataError, io_error};

/// Where one episode lives.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeEntry {
    pub index: usize,
    pub length: usize,
    pub tasks: Vec<String>,
    pub data_chunk: i64,
    pub data_file: i64,
    pub from: usize,
    /// Where each video feature's frames of this episode are.
    pub videos: BTreeMap<String, VideoSpan>,
}

/// An episode's stretch of one camera's MP4 file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VideoSpan {
    pub chunk: i64,
    pub file: i64,
    /// Seconds into the file where the episode starts and ends.
    pub from_timestamp: f64,
    pub to_timestamp: f64,
}

/// An episode's (first row, row count) inside one data file, by episode index.
type RowOffsets = HashMap<i64, (usize, usize)>;

/// An opened dataset. Episodes are read on demand.
pub struct LeRobotDataset {
    root: PathBuf,
    info: Info,
    features: Vec<(String, Feature)>,
    tasks: Vec<String>,
    episodes: Vec<EpisodeEntry>,
    metas: Option<Vec<EpisodeMeta>>,
    stats: serde_json::Map<String, Value>,
    /// Row offset of each episode inside its data file, per file.
    row_index: Mutex<HashMap<PathBuf, Arc<RowOffsets>>>,
    videos: Mutex<HashMap<PathBuf, Arc<Vec<Image>>>>,
}

fn read_json(path: &Path) -> Result<Value, DataError> {
    let text = std::fs::read_to_string(path).map_err(crate::open_error(path))?;
    serde_json::from_str(&text).map_err(|e| DataError::Json {
        file: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Runs a parquet read, turning a panic inside the `parquet` crate into an error naming the file.
///
/// Some malformed files (a column chunk with a negative offset, a data page before its
/// dictionary) make parquet 60 panic instead of returning an error; found by fuzzing
/// (`fuzz/run.sh lerobot`). A user's corrupted dataset must get an error, not a crash.
fn guarded<T>(path: &Path, read: impl FnOnce() -> Result<T, DataError>) -> Result<T, DataError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(read)).unwrap_or_else(|payload| {
        let why = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "the parquet reader panicked".into());
        Err(DataError::parquet(path, format!("malformed file ({why})")))
    })
}

/// The projection that reads the top-level columns named in `columns` (absent names are
/// skipped; reading them later reports the missing column).
fn columns_mask(
    builder: &ParquetRecordBatchReaderBuilder<File>,
    columns: &[&str],
) -> ProjectionMask {
    let idx: Vec<usize> = builder
        .schema()
        .fields()
        .iter()
        .enumerate()
        .filter(|(_, f)| columns.contains(&f.name().as_str()))
        .map(|(i, _)| i)
        .collect();
    ProjectionMask::roots(builder.parquet_schema(), idx)
}

fn read_parquet(path: &Path, projection: Option<&[&str]>) -> Result<Vec<RecordBatch>, DataError> {
    let file = File::open(path).map_err(crate::open_error(path))?;
    guarded(path, || {
        let mut builder = ParquetRecordBatchReaderBuilder::try_new(file)
            .map_err(|e| DataError::parquet(path, e))?;
        if let Some(cols) = projection {
            let mask = columns_mask(&builder, cols);
            builder = builder.with_projection(mask);
        }
        let reader = builder.build().map_err(|e| DataError::parquet(path, e))?;
        reader
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| DataError::parquet(path, e))
    })
}

fn column<'a>(batch: &'a RecordBatch, name: &str, file: &Path) -> Result<&'a ArrayRef, DataError> {
    batch
        .column_by_name(name)
        .ok_or_else(|| DataError::Missing {
            file: file.display().to_string(),
            what: format!("column `{name}`"),
        })
}

fn ints(a: &ArrayRef, name: &str, file: &Path) -> Result<Vec<i64>, DataError> {
    match a.data_type() {
        DataType::Int64 => Ok(a.as_primitive::<Int64Type>().values().to_vec()),
        DataType::Int32 => Ok(a
            .as_primitive::<Int32Type>()
            .values()
            .iter()
            .map(|v| *v as i64)
            .collect()),
        other => Err(DataError::Shape {
            file: file.display().to_string(),
            feature: name.into(),
            expected: "int64".into(),
            found: format!("{other}"),
        }),
    }
}

fn floats64(a: &ArrayRef) -> Option<Vec<f64>> {
    match a.data_type() {
        DataType::Float64 => Some(a.as_primitive::<Float64Type>().values().to_vec()),
        DataType::Float32 => Some(
            a.as_primitive::<Float32Type>()
                .values()
                .iter()
                .map(|v| *v as f64)
                .collect(),
        ),
        _ => None,
    }
}

fn strings(a: &ArrayRef) -> Option<Vec<String>> {
    match a.data_type() {
        DataType::Utf8 => Some(
            a.as_string::<i32>()
                .iter()
                .map(|s| s.unwrap_or("").to_string())
                .collect(),
        ),
        DataType::LargeUtf8 => Some(
            a.as_string::<i64>()
                .iter()
                .map(|s| s.unwrap_or("").to_string())
                .collect(),
        ),
        _ => None,
    }
}

/// `meta/info.json`: the version check, the info and its feature list.
fn read_info(root: &Path) -> Result<(Info, Vec<(String, Feature)>), DataError> {
    let info_path = root.join("meta/info.json");
    let info_json = read_json(&info_path)?;
    let version = info_json
        .get("codebase_version")
        .and_then(|v| v.as_str())
        .unwrap_or("")
        .to_string();
    if version != CODEBASE_VERSION {
        return Err(DataError::Version {
            file: info_path.display().to_string(),
            found: version,
        });
    }
    let info: Info = serde_json::from_value(info_json).map_err(|e| DataError::Json {
        file: info_path.display().to_string(),
        message: e.to_string(),
    })?;
    let features = info.feature_list().map_err(|message| DataError::Json {
        file: info_path.display().to_string(),
        message,
    })?;

    Ok((info, features))
}

/// `meta/tasks.parquet`: the task strings in task-index order.
fn read_tasks(root: &Path) -> Result<Vec<String>, DataError> {
    let tasks_path = root.join("meta/tasks.parquet");
    let mut tasks: Vec<(i64, String)> = Vec::new();
    for b in read_parquet(&tasks_path, None)? {
        let idx = ints(
            column(&b, "task_index", &tasks_path)?,
            "task_index",
            &tasks_path,
        )?;
        let names = b
            .column_by_name("task")
            .or_else(|| b.column_by_name("__index_level_0__"))
            .and_then(strings)
            .ok_or_else(|| DataError::Missing {
                file: tasks_path.display().to_string(),
                what: "string column `task`".into(),
            })?;
        tasks.extend(idx.into_iter().zip(names));
    }
    tasks.sort();

    Ok(tasks.into_iter().map(|(_, t)| t).collect())
}

/// The episode index: every `meta/episodes/**.parquet` file, sorted by episode index.
fn read_episode_index(
    root: &Path,
    features: &[(String, Feature)],
) -> Result<Vec<EpisodeEntry>, DataError> {
    let mut episodes = Vec::new();
    let ep_dir = root.join("meta/episodes");
    let mut ep_files: Vec<PathBuf> = walk_parquet(&ep_dir)?;
    ep_files.sort();
    if ep_files.is_empty() {
        return Err(DataError::Missing {
            file: root
                .join(fill(EPISODES_PATH, None, 0, 0))
                .display()
                .to_string(),
            what: "the file".into(),
        });
    }
    let video_keys: Vec<String> = features
        .iter()
        .filter(|(_, f)| f.dtype == "video")
        .map(|(k, _)| k.clone())
        .collect();
    for path in ep_files {
        episodes.extend(read_episode_file(&path, &video_keys)?);
    }
    episodes.sort_by_key(|e| e.index);
    Ok(episodes)
}

/// One episodes parquet file's entries.
fn read_episode_file(path: &Path, video_keys: &[String]) -> Result<Vec<EpisodeEntry>, DataError> {
    let mut episodes = Vec::new();
    for b in read_parquet(path, None)? {
        let idx = ints(column(&b, "episode_index", path)?, "episode_index", path)?;
        let len = ints(column(&b, "length", path)?, "length", path)?;
        let chunk = ints(
            column(&b, "data/chunk_index", path)?,
            "data/chunk_index",
            path,
        )?;
        let file = ints(
            column(&b, "data/file_index", path)?,
            "data/file_index",
            path,
        )?;
        let from = ints(
            column(&b, "dataset_from_index", path)?,
            "dataset_from_index",
            path,
        )?;
        let task_lists = column(&b, "tasks", path)?;
        let task_lists = task_lists
            .as_list_opt::<i32>()
            .ok_or_else(|| DataError::Shape {
                file: path.display().to_string(),
                feature: "tasks".into(),
                expected: "list<string>".into(),
                found: format!("{}", task_lists.data_type()),
            })?;
        let mut videos: Vec<BTreeMap<String, VideoSpan>> = vec![BTreeMap::new(); b.num_rows()];
        for key in video_keys {
            let col = |s: &str| column(&b, &format!("videos/{key}/{s}"), path);
            let c = ints(col("chunk_index")?, key, path)?;
            let f = ints(col("file_index")?, key, path)?;
            let t0 = floats64(col("from_timestamp")?).unwrap_or_default();
            let t1 = floats64(col("to_timestamp")?).unwrap_or_default();
            for (r, v) in videos.iter_mut().enumerate() {
                v.insert(
                    key.clone(),
                    VideoSpan {
                        chunk: c[r],
                        file: f[r],
                        from_timestamp: t0[r],
                        to_timestamp: t1[r],
                    },
                );
            }
        }
        for r in 0..b.num_rows() {
            let list = task_lists.value(r);
            let names = strings(&list).unwrap_or_default();
            episodes.push(EpisodeEntry {
                index: idx[r] as usize,
                length: len[r] as usize,
                tasks: names,
                data_chunk: chunk[r],
                data_file: file[r],
                from: from[r] as usize,
                videos: std::mem::take(&mut videos[r]),
            });
        }
    }
    Ok(episodes)
}

/// reinbot's per-episode metadata (`meta/reinbot.json`), when the dataset has it.
fn read_metas(root: &Path) -> Result<Option<Vec<EpisodeMeta>>, DataError> {
    Ok(
        match read_json(&root.join("meta").join(crate::REINBOT_META)) {
            Ok(v) => {
                let list = v.get("episodes").cloned().unwrap_or(Value::Array(vec![]));
                Some(
                    serde_json::from_value::<Vec<EpisodeMeta>>(list).map_err(|e| {
                        DataError::Json {
                            file: root
                                .join("meta")
                                .join(crate::REINBOT_META)
                                .display()
                                .to_string(),
                            message: e.to_string(),
                        }
                    })?,
                )
            }
            Err(DataError::Missing { .. }) => None,
            Err(e) => return Err(e),
        },
    )
}

/// `meta/stats.json` (empty when absent).
fn read_stats(root: &Path) -> Result<serde_json::Map<String, Value>, DataError> {
    Ok(match read_json(&root.join("meta/stats.json")) {
        Ok(Value::Object(m)) => m,
        Ok(_) | Err(DataError::Missing { .. }) => serde_json::Map::new(),
        Err(e) => return Err(e),
    })
}

impl LeRobotDataset {
    /// Opens the dataset at `root` and reads its metadata.
    pub fn open(root: &Path) -> Result<Self, DataError> {
        let (info, features) = read_info(root)?;
        let tasks = read_tasks(root)?;
        let episodes = read_episode_index(root, &features)?;
        let metas = read_metas(root)?;
        let stats = read_stats(root)?;
        Ok(Self {
            root: root.to_path_buf(),
            info,
            features,
            tasks,
            episodes,
            metas,
            stats,
            row_index: Mutex::new(HashMap::new()),
            videos: Mutex::new(HashMap::new()),
        })
    }

    /// The robot's conventions stored beside the data (`meta/embodiment.toml`), if the dataset
    /// has that file; a file that does not parse is an error naming it.
    pub fn stored_embodiment(&self) -> Result<Option<reinbot_core::Embodiment>, DataError> {
        let path = self.root.join(reinbot_core::embodiment::EMBODIMENT_FILE);
        match std::fs::read_to_string(&path) {
            Ok(text) => reinbot_core::Embodiment::from_toml_str(&text)
                .map(Some)
                .map_err(|m| DataError::Invalid(format!("{}: {m}", path.display()))),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(io_error(&path)(source)),
        }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }
    pub fn info(&self) -> &Info {
        &self.info
    }
    pub fn features(&self) -> &[(String, Feature)] {
        &self.features
    }
    pub fn tasks(&self) -> &[String] {
        &self.tasks
    }
    pub fn episodes(&self) -> &[EpisodeEntry] {
        &self.episodes
    }
    pub fn num_episodes(&self) -> usize {
        self.episodes.len()
    }
    pub fn num_frames(&self) -> usize {
        self.episodes.iter().map(|e| e.length).sum()
    }
    pub fn fps(&self) -> u32 {
        self.info.fps
    }

    /// Statistics of a feature from `meta/stats.json`.
    pub fn stats(&self, key: &str) -> Option<FeatureStats> {
        FeatureStats::from_json(self.stats.get(key)?)
    }

    /// reinbot's per-episode metadata when the dataset has it; otherwise an `imported`
    /// record (its success read from `next.success` by [`Self::read_episode`]).
    pub fn episode_meta(&self, i: usize) -> EpisodeMeta {
        self.metas
            .as_ref()
            .and_then(|m| m.get(i).cloned())
            .unwrap_or_default()
    }

    /// Whether the dataset says which episodes succeeded: reinbot's metadata or a
    /// `next.success` column.
    pub fn records_success(&self) -> bool {
        self.metas.is_some() || self.features.iter().any(|(k, _)| k == SUCCESS)
    }

    /// Whether each episode succeeded: from reinbot's metadata, else the last `next.success`
    /// of each episode (read without touching the cameras); None where the data say neither.
    pub fn success_flags(&self) -> Result<Option<Vec<bool>>, DataError> {
        if let Some(m) = &self.metas {
            return Ok(Some(m.iter().map(|e| e.success).collect()));
        }
        if !self.features.iter().any(|(k, _)| k == SUCCESS) {
            return Ok(None);
        }
        let mut last: HashMap<i64, bool> = HashMap::new();
        let mut files: Vec<(i64, i64)> = self
            .episodes
            .iter()
            .map(|e| (e.data_chunk, e.data_file))
            .collect();
        files.dedup();
        for (c, f) in files {
            let path = self.root.join(self.info.data_file(c, f));
            for b in read_parquet(&path, Some(&["episode_index", SUCCESS]))? {
                let eps = ints(column(&b, "episode_index", &path)?, "episode_index", &path)?;
                let ok = column(&b, SUCCESS, &path)?;
                let ok = ok.as_boolean_opt().ok_or_else(|| {
                    shape_error(&path, SUCCESS, "bool", format!("{}", ok.data_type()))
                })?;
                for (r, e) in eps.iter().enumerate() {
                    last.insert(*e, ok.value(r));
                }
            }
        }
        Ok(Some(
            self.episodes
                .iter()
                .map(|e| last.get(&(e.index as i64)).copied().unwrap_or(false))
                .collect(),
        ))
    }

    /// Reads episode `i` (by position) with every feature.
    pub fn read_episode(&self, i: usize) -> Result<Episode, DataError> {
        self.read_episode_features(i, &|_| true)
    }

    /// Reads episode `i` (by position) with the features `keep` accepts: the others are neither
    /// read from the parquet nor decoded (a network without cameras need not decode them).
    pub fn read_episode_features(
        &self,
        i: usize,
        keep: &dyn Fn(&str) -> bool,
    ) -> Result<Episode, DataError> {
        let entry = self
            .episodes
            .get(i)
            .ok_or_else(|| {
                DataError::Invalid(format!(
                    "episode {i} out of range (dataset has {})",
                    self.episodes.len()
                ))
            })?
            .clone();
        let path = self
            .root
            .join(self.info.data_file(entry.data_chunk, entry.data_file));
        let (offset, rows) = self.rows_of(&path, entry.index as i64)?;
        if rows != entry.length {
            return Err(DataError::Shape {
                file: path.display().to_string(),
                feature: "episode_index".into(),
                expected: format!("{} rows for episode {}", entry.length, entry.index),
                found: format!("{rows} rows"),
            });
        }
        let wanted: Vec<&str> = self
            .features
            .iter()
            .map(|(k, f)| (k.as_str(), f))
            .filter(|(k, f)| f.dtype != "video" && !INDEX_COLUMNS.contains(k) && keep(k))
            .map(|(k, _)| k)
            .collect();
        let batches = self.read_rows(&path, offset, rows, &wanted)?;
        let instruction = entry.tasks.first().cloned().unwrap_or_default();
        let mut ep = Episode::new(instruction, self.episode_meta(i));
        for (key, feature) in &self.features {
            if INDEX_COLUMNS.contains(&key.as_str()) || !keep(key) {
                continue;
            }
            if feature.dtype == "video" {
                ep.images
                    .insert(key.clone(), self.video_frames(key, feature, &entry)?);
                continue;
            }
            let arrays: Vec<&ArrayRef> = batches
                .iter()
                .map(|b| column(b, key, &path))
                .collect::<Result<_, _>>()?;
            if feature.dtype == "image" {
                let mut frames = Vec::with_capacity(rows);
                for a in arrays {
                    frames.extend(decode_images(a, key, feature, &path)?);
                }
                ep.images.insert(key.clone(), frames);
            } else {
                let mut col: Option<Column> = None;
                for a in arrays {
                    let part = decode_column(a, key, feature, &path)?;
                    col = Some(match (col, part) {
                        (None, p) => p,
                        (Some(Column::F32 { dim, mut values }), Column::F32 { values: v, .. }) => {
                            values.extend(v);
                            Column::F32 { dim, values }
                        }
                        (Some(Column::Bool(mut a)), Column::Bool(b)) => {
                            a.extend(b);
                            Column::Bool(a)
                        }
                        (Some(Column::I64(mut a)), Column::I64(b)) => {
                            a.extend(b);
                            Column::I64(a)
                        }
                        (Some(c), _) => c,
                    });
                }
                if let Some(c) = col {
                    ep.columns.insert(key.clone(), c);
                }
            }
        }
        if self.metas.is_none() {
            ep.meta.source = Source::Imported;
            ep.meta.success = match ep.columns.get(SUCCESS) {
                Some(Column::Bool(v)) => v.last().copied().unwrap_or(false),
                _ => false,
            };
        }
        ep.validate().map_err(|e| match e {
            DataError::Shape {
                feature,
                expected,
                found,
                ..
            } => DataError::Shape {
                file: path.display().to_string(),
                feature,
                expected,
                found,
            },
            other => other,
        })?;
        Ok(ep)
    }

    /// Row offset and count of an episode in a data file (scanning `episode_index` once per file).
    fn rows_of(&self, path: &Path, episode: i64) -> Result<(usize, usize), DataError> {
        let index = {
            let cache = self.row_index.lock().expect("row index lock");
            cache.get(path).cloned()
        };
        let index = match index {
            Some(ix) => ix,
            None => {
                let mut map: HashMap<i64, (usize, usize)> = HashMap::new();
                let mut row = 0;
                for b in read_parquet(path, Some(&["episode_index"]))? {
                    for e in ints(column(&b, "episode_index", path)?, "episode_index", path)? {
                        let entry = map.entry(e).or_insert((row, 0));
                        entry.1 += 1;
                        row += 1;
                    }
                }
                let ix = Arc::new(map);
                self.row_index
                    .lock()
                    .expect("row index lock")
                    .insert(path.to_path_buf(), ix.clone());
                ix
            }
        };
        index
            .get(&episode)
            .copied()
            .ok_or_else(|| DataError::Missing {
                file: path.display().to_string(),
                what: format!("rows of episode {episode}"),
            })
    }

    /// Rows `offset..offset + rows` of a data file, the columns named in `columns` only.
    fn read_rows(
        &self,
        path: &Path,
        offset: usize,
        rows: usize,
        columns: &[&str],
    ) -> Result<Vec<RecordBatch>, DataError> {
        let file = File::open(path).map_err(io_error(path))?;
        guarded(path, || {
            let builder = ParquetRecordBatchReaderBuilder::try_new(file)
                .map_err(|e| DataError::parquet(path, e))?;
            let mask = columns_mask(&builder, columns);
            let builder = builder.with_projection(mask);
            let total = builder.metadata().file_metadata().num_rows().max(0) as usize;
            let mut selectors = vec![RowSelector::skip(offset), RowSelector::select(rows)];
            if offset + rows < total {
                selectors.push(RowSelector::skip(total - offset - rows));
            }
            let reader = builder
                .with_row_selection(RowSelection::from(selectors))
                .build()
                .map_err(|e| DataError::parquet(path, e))?;
            reader
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| DataError::parquet(path, e))
        })
    }

    fn video_frames(
        &self,
        key: &str,
        feature: &Feature,
        entry: &EpisodeEntry,
    ) -> Result<Vec<Image>, DataError> {
        let VideoSpan {
            chunk,
            file,
            from_timestamp: from_ts,
            ..
        } = *entry.videos.get(key).ok_or_else(|| DataError::Missing {
            file: self
                .root
                .join(fill(EPISODES_PATH, None, 0, 0))
                .display()
                .to_string(),
            what: format!("video columns of `{key}`"),
        })?;
        let rel = self
            .info
            .video_file(key, chunk, file)
            .ok_or_else(|| DataError::Missing {
                file: self.root.join("meta/info.json").display().to_string(),
                what: "`video_path`".into(),
            })?;
        let path = self.root.join(rel);
        let cached = self
            .videos
            .lock()
            .expect("video cache lock")
            .get(&path)
            .cloned();
        let frames = match cached {
            Some(f) => f,
            None => {
                let (h, w) = (
                    feature.shape.first().copied().unwrap_or(0),
                    feature.shape.get(1).copied().unwrap_or(0),
                );
                let f = Arc::new(crate::video::decode(&path, w as u32, h as u32)?);
                self.videos
                    .lock()
                    .expect("video cache lock")
                    .insert(path.clone(), f.clone());
                f
            }
        };
        let start = (from_ts * self.info.fps as f64).round() as usize;
        if start + entry.length > frames.len() {
            return Err(DataError::Shape {
                file: path.display().to_string(),
                feature: key.into(),
                expected: format!("frames {}..{}", start, start + entry.length),
                found: format!("{} frames in the video", frames.len()),
            });
        }
        Ok(frames[start..start + entry.length].to_vec())
    }
}

fn walk_parquet(dir: &Path) -> Result<Vec<PathBuf>, DataError> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(out);
    };
    for e in entries {
        let p = e.map_err(io_error(dir))?.path();
        if p.is_dir() {
            out.extend(walk_parquet(&p)?);
        } else if p.extension().is_some_and(|x| x == "parquet") {
            out.push(p);
        }
    }
    Ok(out)
}

fn shape_error(
    file: &Path,
    key: &str,
    expected: impl Into<String>,
    found: impl Into<String>,
) -> DataError {
    DataError::Shape {
        file: file.display().to_string(),
        feature: key.into(),
        expected: expected.into(),
        found: found.into(),
    }
}

fn decode_column(
    a: &ArrayRef,
    key: &str,
    feature: &Feature,
    file: &Path,
) -> Result<Column, DataError> {
    let n = feature.numel();
    let list_values = |values: &ArrayRef, size: usize| -> Result<Column, DataError> {
        if size != n {
            return Err(shape_error(
                file,
                key,
                format!("{n} values per frame ({:?})", feature.shape),
                format!("{size} values per frame"),
            ));
        }
        let v = floats64(values).ok_or_else(|| {
            shape_error(file, key, "float values", format!("{}", values.data_type()))
        })?;
        Ok(Column::F32 {
            dim: n,
            values: v.into_iter().map(|x| x as f32).collect(),
        })
    };
    match a.data_type() {
        DataType::FixedSizeList(_, size) => {
            let l = a.as_fixed_size_list();
            list_values(l.values(), *size as usize)
        }
        DataType::List(_) => {
            let l = a.as_list::<i32>();
            let offsets = l.value_offsets();
            if let Some(bad) = offsets.windows(2).find(|w| (w[1] - w[0]) as usize != n) {
                return Err(shape_error(
                    file,
                    key,
                    format!("{n} values per frame"),
                    format!("{} values in a frame", bad[1] - bad[0]),
                ));
            }
            let start = offsets[0] as usize;
            let values = l.values().slice(start, a.len() * n);
            list_values(&values, n)
        }
        DataType::Float32 | DataType::Float64 => {
            if n != 1 {
                return Err(shape_error(
                    file,
                    key,
                    format!("{n} values per frame ({:?})", feature.shape),
                    "a scalar column",
                ));
            }
            Ok(Column::F32 {
                dim: 1,
                values: floats64(a)
                    .expect("float column")
                    .into_iter()
                    .map(|x| x as f32)
                    .collect(),
            })
        }
        DataType::Boolean => Ok(Column::Bool(
            a.as_boolean().iter().map(|b| b.unwrap_or(false)).collect(),
        )),
        DataType::Int64 | DataType::Int32 => Ok(Column::I64(ints(a, key, file)?)),
        other => Err(shape_error(
            file,
            key,
            format!("a {} column", feature.dtype),
            format!("{other}"),
        )),
    }
}

fn decode_images(
    a: &ArrayRef,
    key: &str,
    feature: &Feature,
    file: &Path,
) -> Result<Vec<Image>, DataError> {
    let s = a.as_struct_opt().ok_or_else(|| {
        shape_error(
            file,
            key,
            "struct<bytes: binary, path: string>",
            format!("{}", a.data_type()),
        )
    })?;
    let bytes = s
        .column_by_name("bytes")
        .ok_or_else(|| DataError::Missing {
            file: file.display().to_string(),
            what: format!("field `bytes` of `{key}`"),
        })?;
    let bytes = bytes.as_binary_opt::<i32>().ok_or_else(|| {
        shape_error(
            file,
            key,
            "binary `bytes`",
            format!("{}", bytes.data_type()),
        )
    })?;
    let (h, w) = (
        feature.shape.first().copied().unwrap_or(0) as u32,
        feature.shape.get(1).copied().unwrap_or(0) as u32,
    );
    let mut out = Vec::with_capacity(bytes.len());
    for i in 0..bytes.len() {
        if bytes.is_null(i) {
            return Err(DataError::Missing {
                file: file.display().to_string(),
                what: format!("image bytes of `{key}` in row {i}"),
            });
        }
        let img = reinbot_core::image::decode_png(bytes.value(i))
            .map_err(|e| DataError::Invalid(format!("{}: `{key}` row {i}: {e}", file.display())))?;
        if img.width != w || img.height != h {
            return Err(shape_error(
                file,
                key,
                format!("{h}x{w} images"),
                format!("a {}x{} image", img.height, img.width),
            ));
        }
        out.push(img);
    }
    Ok(out)
}

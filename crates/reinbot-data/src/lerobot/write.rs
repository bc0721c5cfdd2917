//! Writing LeRobot v3.0 datasets: cameras embedded as PNG in the data parquet (LeRobot's
//! `use_videos=False`) or, with [`WriterOptions::video`], encoded as MP4 files under `videos/`
//! (the hub's default layout; one file per camera holds many episodes). Everything is written under a temporary directory that is
//! renamed into place by [`DatasetWriter::finish`], so a crash never leaves a dataset that
//! looks complete.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{Float64Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::{
    Array, ArrayRef, BinaryArray, BooleanArray, FixedSizeListArray, Float32Array, Int64Array,
    RecordBatch, StringArray, StructArray,
};
use arrow_schema::{DataType, Field, Fields, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_json::{Map, Value, json};

use super::VideoSpan;
use super::info::{
    CODEBASE_VERSION, DATA_PATH, EPISODES_PATH, Feature, INDEX_COLUMNS, Info, VIDEO_PATH, fill,
};
use super::stats::{FeatureStats, ImageStatsAcc, QUANTILES};
use crate::episode::{Column, Episode, EpisodeMeta};
use crate::video::{VideoEncoder, VideoOptions};
use crate::{DataError, io_error};

/// How a dataset is written.
#[derive(Debug, Clone)]
pub struct WriterOptions {
    pub fps: u32,
    pub robot_type: String,
    /// A data file is closed and the next one started past this size (LeRobot: 100 MB).
    pub data_file_mb: u64,
    /// Store cameras as MP4 videos encoded this way instead of PNG frames in the parquet.
    pub video: Option<VideoOptions>,
    /// A camera's video file is closed and the next one started past this size (LeRobot: 200 MB).
    pub video_file_mb: u64,
    /// Replace an existing dataset at the output path.
    pub overwrite: bool,
    /// `names` to record for features (e.g. carried over from a dataset being rewritten, so a
    /// pass that adds columns keeps what the dimensions are called).
    pub feature_names: BTreeMap<String, Value>,
    /// The robot's conventions, written as `meta/embodiment.toml` (reinbot's own data, and a
    /// dataset rewritten from one that has it).
    pub embodiment: Option<reinbot_core::Embodiment>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            fps: 20,
            robot_type: "reinbot_sim".into(),
            data_file_mb: 100,
            video: None,
            video_file_mb: 200,
            overwrite: false,
            feature_names: BTreeMap::new(),
            embodiment: None,
        }
    }
}

impl WriterOptions {
    /// Options that keep `ds`'s frame rate, robot type, feature names and camera storage (a pass
    /// that rewrites a dataset, or merges or splits it). A video-backed `ds` gives video options
    /// with its codec, CRF and keyframe interval where `meta/info.json` names them (others
    /// default to LeRobot's). A stored `meta/embodiment.toml` that does not parse is an error,
    /// not dropped from the copy.
    pub fn like(ds: &super::LeRobotDataset, overwrite: bool) -> Result<Self, DataError> {
        Ok(Self {
            fps: ds.fps(),
            video: ds
                .features()
                .iter()
                .find(|(_, f)| f.dtype == "video")
                .map(|(_, f)| video_options_of(f)),
            robot_type: ds.info().robot_type.clone().unwrap_or_default(),
            overwrite,
            feature_names: ds
                .features()
                .iter()
                .filter(|(_, f)| !f.names.is_null())
                .map(|(k, f)| (k.clone(), f.names.clone()))
                .collect(),
            embodiment: ds.stored_embodiment()?,
            ..Default::default()
        })
    }
}

/// What was written.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct WriteSummary {
    pub episodes: usize,
    pub frames: usize,
    pub tasks: usize,
    pub data_files: usize,
}

struct EpisodeRecord {
    index: usize,
    task: String,
    length: usize,
    chunk: i64,
    file: i64,
    from: usize,
    stats: Vec<(String, FeatureStats)>,
    /// Where each video-backed camera's frames of the episode are.
    videos: Vec<(String, VideoSpan)>,
}

/// One camera's MP4 file being written, and where it lies in the chunked layout.
struct CameraVideo {
    encoder: Option<VideoEncoder>,
    chunk: i64,
    file: i64,
    /// Source files already linked in, by identity: where each went.
    linked: BTreeMap<FileIdentity, (i64, i64)>,
}

impl CameraVideo {
    fn new() -> Self {
        Self {
            encoder: None,
            chunk: 0,
            file: 0,
            linked: BTreeMap::new(),
        }
    }

    /// Closes the file being encoded, if any, so the next frames or link start a new one.
    fn close(&mut self) -> Result<(), DataError> {
        if let Some(e) = self.encoder.take() {
            e.finish()?;
            self.advance();
        }
        Ok(())
    }

    fn advance(&mut self) {
        self.file += 1;
        if self.file >= CHUNKS_SIZE {
            self.file = 0;
            self.chunk += 1;
        }
    }
}

/// What makes two paths the same file: hard links of one source (parts of one dataset that a
/// sharded pass linked) count once.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
enum FileIdentity {
    #[cfg(unix)]
    Inode(u64, u64),
    #[cfg_attr(unix, allow(dead_code))]
    Path(PathBuf),
}

fn file_identity(path: &Path) -> Result<FileIdentity, DataError> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        let m = std::fs::metadata(path).map_err(crate::open_error(path))?;
        Ok(FileIdentity::Inode(m.dev(), m.ino()))
    }
    #[cfg(not(unix))]
    {
        Ok(FileIdentity::Path(
            path.canonicalize().map_err(crate::open_error(path))?,
        ))
    }
}

/// Global statistics accumulated over every frame.
enum Acc {
    Numeric { dim: usize, values: Vec<f64> },
    Image(Box<ImageStatsAcc>),
}

/// Streams episodes into a LeRobot v3.0 dataset.
pub struct DatasetWriter {
    final_root: PathBuf,
    tmp_root: PathBuf,
    opts: WriterOptions,
    features: Option<Vec<(String, Feature)>>,
    tasks: Vec<String>,
    writer: Option<ArrowWriter<File>>,
    chunk: i64,
    file: i64,
    data_files: usize,
    frames: usize,
    episodes: Vec<EpisodeRecord>,
    metas: Vec<EpisodeMeta>,
    acc: BTreeMap<String, Acc>,
    videos: BTreeMap<String, CameraVideo>,
    finished: bool,
}

const CHUNKS_SIZE: i64 = 1000;

impl DatasetWriter {
    pub fn create(out: &Path, opts: WriterOptions) -> Result<Self, DataError> {
        if out.exists() && !opts.overwrite {
            return Err(DataError::Exists(out.display().to_string()));
        }
        let name = out
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| "dataset".into());
        let parent = out
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(io_error(parent))?;
        let tmp_root = parent.join(format!(".{name}.tmp-{}", std::process::id()));
        if tmp_root.exists() {
            std::fs::remove_dir_all(&tmp_root).map_err(io_error(&tmp_root))?;
        }
        std::fs::create_dir_all(&tmp_root).map_err(io_error(&tmp_root))?;
        Ok(Self {
            final_root: out.to_path_buf(),
            tmp_root,
            opts,
            features: None,
            tasks: Vec::new(),
            writer: None,
            chunk: 0,
            file: 0,
            data_files: 0,
            frames: 0,
            episodes: Vec::new(),
            metas: Vec::new(),
            acc: BTreeMap::new(),
            videos: BTreeMap::new(),
            finished: false,
        })
    }

    /// Appends one episode. Its features must match the first episode's.
    pub fn add(&mut self, ep: &Episode) -> Result<(), DataError> {
        self.add_maybe_from(ep, None)
    }

    /// Appends `ep`, which is episode `index` of `source` with the same frames (a pass that
    /// adds columns, or a merge). Cameras that `source` stores as video in the same codec are
    /// not encoded again: the source's files are hard-linked (or copied) in whole and the
    /// episode points into them, so no generation of compression is lost.
    pub fn add_from(
        &mut self,
        ep: &Episode,
        source: &super::LeRobotDataset,
        index: usize,
    ) -> Result<(), DataError> {
        self.add_maybe_from(ep, Some((source, index)))
    }

    fn add_maybe_from(
        &mut self,
        ep: &Episode,
        source: Option<(&super::LeRobotDataset, usize)>,
    ) -> Result<(), DataError> {
        ep.validate()?;
        let len = ep.len();
        if len == 0 {
            return Err(DataError::Invalid(format!(
                "episode {} has no steps",
                self.episodes.len()
            )));
        }
        let features = episode_features(ep, self.opts.video.as_ref(), self.opts.fps);
        match &self.features {
            None => self.features = Some(features.clone()),
            Some(first) if *first != features => {
                return Err(DataError::Invalid(format!(
                    "episode {} has features {:?}, but the dataset has {:?}",
                    self.episodes.len(),
                    features
                        .iter()
                        .map(|(k, f)| format!("{k}{:?}", f.shape))
                        .collect::<Vec<_>>(),
                    first
                        .iter()
                        .map(|(k, f)| format!("{k}{:?}", f.shape))
                        .collect::<Vec<_>>()
                )));
            }
            _ => {}
        }
        let index = self.episodes.len();
        let task_index = match self.tasks.iter().position(|t| *t == ep.instruction) {
            Some(i) => i,
            None => {
                self.tasks.push(ep.instruction.clone());
                self.tasks.len() - 1
            }
        };
        let from = self.frames;
        let (batch, stats, videos) = self.episode_batch(ep, index, task_index, from, source)?;
        let path = self.current_data_path();
        if self.writer.is_none() {
            self.open_data_file(batch.schema())?;
        }
        let writer = self.writer.as_mut().expect("opened above");
        writer
            .write(&batch)
            .map_err(|e| DataError::parquet(&path, e))?;
        // One row group per episode, as LeRobot writes them.
        writer.flush().map_err(|e| DataError::parquet(&path, e))?;
        self.episodes.push(EpisodeRecord {
            index,
            task: ep.instruction.clone(),
            length: len,
            chunk: self.chunk,
            file: self.file,
            from,
            stats,
            videos,
        });
        self.metas.push(ep.meta.clone());
        self.frames += len;
        if self
            .writer
            .as_ref()
            .is_some_and(|w| w.bytes_written() as u64 > self.opts.data_file_mb * 1_000_000)
        {
            self.close_data_file()?;
            self.file += 1;
            if self.file >= CHUNKS_SIZE {
                self.file = 0;
                self.chunk += 1;
            }
        }
        Ok(())
    }

    fn current_data_path(&self) -> PathBuf {
        self.tmp_root
            .join(fill(DATA_PATH, None, self.chunk, self.file))
    }

    fn open_data_file(&mut self, schema: Arc<Schema>) -> Result<(), DataError> {
        let path = self.current_data_path();
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io_error(dir))?;
        }
        let file = File::create(&path).map_err(io_error(&path))?;
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .build();
        self.writer = Some(
            ArrowWriter::try_new(file, schema, Some(props))
                .map_err(|e| DataError::parquet(&path, e))?,
        );
        self.data_files += 1;
        Ok(())
    }

    fn close_data_file(&mut self) -> Result<(), DataError> {
        if let Some(w) = self.writer.take() {
            let path = self.current_data_path();
            w.close().map_err(|e| DataError::parquet(&path, e))?;
        }
        Ok(())
    }

    fn episode_batch(
        &mut self,
        ep: &Episode,
        index: usize,
        task_index: usize,
        from: usize,
        source: Option<(&super::LeRobotDataset, usize)>,
    ) -> Result<EpisodeBatch, DataError> {
        let len = ep.len();
        let features = self.features.clone().expect("set on the first episode");
        let mut fields = Vec::new();
        let mut arrays: Vec<ArrayRef> = Vec::new();
        let mut stats = Vec::new();
        let mut videos = Vec::new();
        let mut hf = Map::new();
        for (key, feature) in &features {
            if feature.is_visual() {
                let frames = &ep.images[key];
                stats.push((key.clone(), self.image_stats(key, frames)));
                if feature.dtype == "video" {
                    // Video-backed cameras have no column in the data parquet (as LeRobot's).
                    let fps = self.opts.fps;
                    let span = match source.and_then(|(ds, i)| linkable(ds, i, key, feature, fps)) {
                        Some((ds, span)) => self.link_video(ds, key, span)?,
                        None => self.encode_video(key, frames)?,
                    };
                    videos.push((key.clone(), span));
                    continue;
                }
                let bytes = frames
                    .iter()
                    .map(reinbot_core::image::encode_png)
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| DataError::Invalid(format!("{key}: {e}")))?;
                let paths: Vec<String> = (0..len).map(|t| format!("frame-{t:06}.png")).collect();
                let struct_fields = Fields::from(vec![
                    Field::new("bytes", DataType::Binary, true),
                    Field::new("path", DataType::Utf8, true),
                ]);
                let arr = StructArray::new(
                    struct_fields.clone(),
                    vec![
                        Arc::new(BinaryArray::from_iter_values(
                            bytes.iter().map(|b| b.as_slice()),
                        )) as ArrayRef,
                        Arc::new(StringArray::from(paths)) as ArrayRef,
                    ],
                    None,
                );
                fields.push(Field::new(key, DataType::Struct(struct_fields), true));
                arrays.push(Arc::new(arr));
                hf.insert(key.clone(), json!({"_type": "Image"}));
                continue;
            }
            let col = &ep.columns[key];
            let (field, array) = column_array(key, col);
            fields.push(field);
            arrays.push(array);
            let dim = col.dim();
            let values = col.as_f64();
            stats.push((key.clone(), FeatureStats::numeric(&values, dim)));
            self.add_numeric(key, dim, &values);
            hf.insert(key.clone(), hf_type(col));
        }
        let fps = self.opts.fps as f32;
        let timestamps: Vec<f32> = (0..len).map(|t| t as f32 / fps).collect();
        let index_cols: [(&str, Column); 5] = [
            (
                "timestamp",
                Column::F32 {
                    dim: 1,
                    values: timestamps,
                },
            ),
            ("frame_index", Column::I64((0..len as i64).collect())),
            ("episode_index", Column::I64(vec![index as i64; len])),
            (
                "index",
                Column::I64((from as i64..(from + len) as i64).collect()),
            ),
            ("task_index", Column::I64(vec![task_index as i64; len])),
        ];
        for (key, col) in index_cols {
            let (field, array) = column_array(key, &col);
            fields.push(field);
            arrays.push(array);
            let values = col.as_f64();
            stats.push((key.to_string(), FeatureStats::numeric(&values, 1)));
            self.add_numeric(key, 1, &values);
            hf.insert(key.into(), hf_type(&col));
        }
        let meta = [("huggingface", json!({"info": {"features": hf}}).to_string())];
        let schema = Arc::new(Schema::new_with_metadata(fields, meta));
        let batch = RecordBatch::try_new(schema, arrays)
            .map_err(|e| DataError::Invalid(format!("episode {index}: {e}")))?;
        Ok((batch, stats, videos))
    }

    /// The episode's statistics of one camera; the dataset's are accumulated on the way.
    fn image_stats(&mut self, key: &str, frames: &[reinbot_core::Image]) -> FeatureStats {
        let global = match self
            .acc
            .entry(key.to_string())
            .or_insert_with(|| Acc::Image(Box::default()))
        {
            Acc::Image(g) => g,
            Acc::Numeric { .. } => unreachable!("a feature keeps its kind"),
        };
        let mut acc = ImageStatsAcc::default();
        for f in frames {
            acc.add(&f.data);
            global.add(&f.data);
        }
        acc.stats()
    }

    /// Appends an episode's frames of one camera to its current video file, and starts the
    /// next file once this one has grown past `video_file_mb`.
    fn encode_video(
        &mut self,
        key: &str,
        frames: &[reinbot_core::Image],
    ) -> Result<VideoSpan, DataError> {
        let fps = self.opts.fps;
        let opts = self
            .opts
            .video
            .as_ref()
            .expect("video features exist only with video options");
        let camera = self
            .videos
            .entry(key.to_string())
            .or_insert_with(CameraVideo::new);
        let encoder = match &mut camera.encoder {
            Some(e) => e,
            slot @ None => {
                let first = frames.first().ok_or_else(|| {
                    DataError::Invalid(format!("{key}: an episode without frames"))
                })?;
                let path =
                    self.tmp_root
                        .join(fill(VIDEO_PATH, Some(key), camera.chunk, camera.file));
                slot.insert(VideoEncoder::start(
                    opts,
                    &path,
                    first.width,
                    first.height,
                    fps,
                )?)
            }
        };
        let start = encoder.frames();
        for f in frames {
            encoder.push(f)?;
        }
        let span = VideoSpan {
            chunk: camera.chunk,
            file: camera.file,
            from_timestamp: start as f64 / fps as f64,
            to_timestamp: (start + frames.len()) as f64 / fps as f64,
        };
        if encoder.bytes_on_disk() > self.opts.video_file_mb * 1_000_000 {
            camera.close()?;
        }
        Ok(span)
    }

    /// Points an episode into a source dataset's video file, bringing the file in (once) as
    /// the camera's next file.
    fn link_video(
        &mut self,
        source: &super::LeRobotDataset,
        key: &str,
        span: VideoSpan,
    ) -> Result<VideoSpan, DataError> {
        let rel = source
            .info()
            .video_file(key, span.chunk, span.file)
            .ok_or_else(|| DataError::Missing {
                file: source.root().join("meta/info.json").display().to_string(),
                what: "`video_path`".into(),
            })?;
        let from = source.root().join(rel);
        let identity = file_identity(&from)?;
        let camera = self
            .videos
            .entry(key.to_string())
            .or_insert_with(CameraVideo::new);
        let (chunk, file) = match camera.linked.get(&identity) {
            Some(at) => *at,
            None => {
                camera.close()?;
                let at = (camera.chunk, camera.file);
                let to = self.tmp_root.join(fill(VIDEO_PATH, Some(key), at.0, at.1));
                if let Some(dir) = to.parent() {
                    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
                }
                if std::fs::hard_link(&from, &to).is_err() {
                    std::fs::copy(&from, &to).map_err(io_error(&from))?;
                }
                camera.linked.insert(identity, at);
                camera.advance();
                at
            }
        };
        Ok(VideoSpan {
            chunk,
            file,
            ..span
        })
    }

    fn add_numeric(&mut self, key: &str, dim: usize, values: &[f64]) {
        match self.acc.entry(key.to_string()).or_insert(Acc::Numeric {
            dim,
            values: Vec::new(),
        }) {
            Acc::Numeric { values: v, .. } => v.extend_from_slice(values),
            Acc::Image(_) => {}
        }
    }

    /// Writes the metadata and moves the dataset into place.
    pub fn finish(mut self) -> Result<WriteSummary, DataError> {
        self.close_data_file()?;
        for camera in self.videos.values_mut() {
            camera.close()?;
        }
        let features = self
            .features
            .clone()
            .ok_or_else(|| DataError::Invalid("no episodes were written".into()))?;
        let root = self.tmp_root.clone();
        let meta_dir = root.join("meta");
        std::fs::create_dir_all(&meta_dir).map_err(io_error(&meta_dir))?;

        let mut feature_map = Map::new();
        for (k, f) in &features {
            let mut f = f.clone();
            if let Some(names) = self.opts.feature_names.get(k) {
                f.names = names.clone();
            }
            feature_map.insert(
                k.clone(),
                serde_json::to_value(&f).expect("features serialise"),
            );
        }
        for k in INDEX_COLUMNS {
            let dtype = if k == "timestamp" { "float32" } else { "int64" };
            feature_map.insert(
                k.into(),
                json!({"dtype": dtype, "shape": [1], "names": null}),
            );
        }
        let info = Info {
            codebase_version: CODEBASE_VERSION.into(),
            fps: self.opts.fps,
            features: feature_map,
            total_episodes: self.episodes.len(),
            total_frames: self.frames,
            total_tasks: self.tasks.len(),
            chunks_size: CHUNKS_SIZE as usize,
            data_files_size_in_mb: self.opts.data_file_mb,
            video_files_size_in_mb: self.opts.video_file_mb,
            data_path: DATA_PATH.into(),
            video_path: features
                .iter()
                .any(|(_, f)| f.dtype == "video")
                .then(|| VIDEO_PATH.to_string()),
            robot_type: Some(self.opts.robot_type.clone()),
            splits: [(
                "train".to_string(),
                json!(format!("0:{}", self.episodes.len())),
            )]
            .into_iter()
            .collect(),
        };
        write_json(
            &meta_dir.join("info.json"),
            &serde_json::to_value(&info).expect("info serialises"),
        )?;

        let mut stats = Map::new();
        for (k, acc) in &self.acc {
            let s = match acc {
                Acc::Numeric { dim, values } => FeatureStats::numeric(values, *dim),
                Acc::Image(a) => a.stats(),
            };
            stats.insert(k.clone(), s.to_json());
        }
        write_json(&meta_dir.join("stats.json"), &Value::Object(stats))?;
        write_tasks(&meta_dir.join("tasks.parquet"), &self.tasks)?;
        let episodes_path = root.join(fill(EPISODES_PATH, None, 0, 0));
        write_episodes(&episodes_path, &self.episodes, &features)?;
        let metas: Vec<Value> = self
            .metas
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let mut v = serde_json::to_value(m).expect("meta serialises");
                v["episode_index"] = json!(i);
                v
            })
            .collect();
        write_json(
            &meta_dir.join(crate::REINBOT_META),
            &json!({ "episodes": metas }),
        )?;

        if let Some(e) = &self.opts.embodiment {
            let path = root.join(reinbot_core::embodiment::EMBODIMENT_FILE);
            std::fs::write(&path, e.to_toml()).map_err(crate::io_error(&path))?;
        }
        publish(&root, &self.final_root, self.opts.overwrite)?;
        self.finished = true;
        Ok(WriteSummary {
            episodes: self.episodes.len(),
            frames: self.frames,
            tasks: self.tasks.len(),
            data_files: self.data_files,
        })
    }
}

impl Drop for DatasetWriter {
    fn drop(&mut self) {
        if !self.finished {
            // Encoders still running are stopped before their files are removed.
            self.videos.clear();
            // An unfinished dataset never appears under the final name.
            let _ = std::fs::remove_dir_all(&self.tmp_root);
        }
    }
}

/// Renames `tmp` to `out`, replacing an existing `out` only when asked.
pub(crate) fn publish(tmp: &Path, out: &Path, overwrite: bool) -> Result<(), DataError> {
    if out.exists() {
        if !overwrite {
            return Err(DataError::Exists(out.display().to_string()));
        }
        let old = tmp.with_extension("old");
        std::fs::rename(out, &old).map_err(io_error(out))?;
        std::fs::rename(tmp, out).map_err(io_error(out))?;
        std::fs::remove_dir_all(&old).map_err(io_error(&old))?;
    } else {
        std::fs::rename(tmp, out).map_err(io_error(out))?;
    }
    Ok(())
}

pub(crate) fn write_json(path: &Path, v: &Value) -> Result<(), DataError> {
    let text = serde_json::to_string_pretty(v).expect("JSON values serialise");
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text).map_err(io_error(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io_error(path))
}

/// Where episode `index`'s frames of camera `key` lie in `source`, when they can be linked
/// into a dataset at `fps` whose `feature` that is: `source` stores the camera as video of the
/// same frame rate, size, codec and pixel format.
fn linkable<'a>(
    source: &'a super::LeRobotDataset,
    index: usize,
    key: &str,
    feature: &Feature,
    fps: u32,
) -> Option<(&'a super::LeRobotDataset, VideoSpan)> {
    let (_, theirs) = source.features().iter().find(|(k, _)| k == key)?;
    if source.fps() != fps {
        return None;
    }
    let info = |f: &Feature, field: &str| f.info.as_ref().and_then(|i| i.get(field)).cloned();
    let same = theirs.dtype == "video"
        && theirs.shape == feature.shape
        && ["video.codec", "video.pix_fmt"]
            .iter()
            .all(|field| info(theirs, field) == info(feature, field));
    let span = *source.episodes().get(index)?.videos.get(key)?;
    same.then_some((source, span))
}

/// A video feature's codec, CRF and keyframe interval as `meta/info.json` records them.
fn video_options_of(feature: &Feature) -> VideoOptions {
    let info = feature.info.as_ref();
    let field = |name: &str| info.and_then(|i| i.get(name));
    let default = VideoOptions::default();
    VideoOptions {
        codec: field("video.codec")
            .and_then(|v| v.as_str())
            .and_then(|c| c.parse().ok())
            .unwrap_or(default.codec),
        crf: field("video.crf")
            .and_then(|v| v.as_u64())
            .map_or(default.crf, |v| v as u32),
        gop: field("video.g")
            .and_then(|v| v.as_u64())
            .map_or(default.gop, |v| v as u32),
        ..default
    }
}

/// An episode's data-parquet batch, its statistics and its video spans.
type EpisodeBatch = (
    RecordBatch,
    Vec<(String, FeatureStats)>,
    Vec<(String, VideoSpan)>,
);

fn episode_features(
    ep: &Episode,
    video: Option<&VideoOptions>,
    fps: u32,
) -> Vec<(String, Feature)> {
    let mut out = Vec::new();
    for (k, c) in &ep.columns {
        let names = Value::Null;
        out.push((
            k.clone(),
            Feature {
                dtype: c.dtype().into(),
                shape: vec![c.dim()],
                names,
                info: None,
            },
        ));
    }
    for (k, frames) in &ep.images {
        let (w, h) = frames
            .first()
            .map(|f| (f.width as usize, f.height as usize))
            .unwrap_or((0, 0));
        out.push((
            k.clone(),
            Feature {
                dtype: if video.is_some() { "video" } else { "image" }.into(),
                shape: vec![h, w, 3],
                names: json!(["height", "width", "channels"]),
                info: video.map(|v| v.feature_info(w as u32, h as u32, fps)),
            },
        ));
    }
    out
}

fn hf_type(col: &Column) -> Value {
    match col {
        Column::F32 { dim, .. } if *dim > 1 => {
            json!({"feature": {"dtype": "float32", "_type": "Value"}, "length": dim, "_type": "List"})
        }
        _ => json!({"dtype": col.dtype(), "_type": "Value"}),
    }
}

/// A parquet column the way LeRobot stores it: shape [1] as a scalar, vectors as
/// `fixed_size_list<float>[N]`.
fn column_array(key: &str, col: &Column) -> (Field, ArrayRef) {
    match col {
        Column::F32 { dim, values } if *dim > 1 => {
            let item = Arc::new(Field::new("element", DataType::Float32, true));
            let arr = FixedSizeListArray::new(
                item.clone(),
                *dim as i32,
                Arc::new(Float32Array::from(values.clone())),
                None,
            );
            (
                Field::new(key, DataType::FixedSizeList(item, *dim as i32), true),
                Arc::new(arr),
            )
        }
        Column::F32 { values, .. } => (
            Field::new(key, DataType::Float32, true),
            Arc::new(Float32Array::from(values.clone())),
        ),
        Column::Bool(v) => (
            Field::new(key, DataType::Boolean, true),
            Arc::new(BooleanArray::from(v.clone())),
        ),
        Column::I64(v) => (
            Field::new(key, DataType::Int64, true),
            Arc::new(Int64Array::from(v.clone())),
        ),
    }
}

fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<(), DataError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    }
    let file = File::create(path).map_err(io_error(path))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build();
    let mut w = ArrowWriter::try_new(file, batch.schema(), Some(props))
        .map_err(|e| DataError::parquet(path, e))?;
    w.write(batch).map_err(|e| DataError::parquet(path, e))?;
    w.close().map_err(|e| DataError::parquet(path, e))?;
    Ok(())
}

/// `meta/tasks.parquet`: `task_index` and the task string as pandas' index column `task`.
fn write_tasks(path: &Path, tasks: &[String]) -> Result<(), DataError> {
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
        ],
        "attributes": {},
        "creator": {"library": "reinbot", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.3.3"
    });
    let schema = Arc::new(Schema::new_with_metadata(
        vec![
            Field::new("task_index", DataType::Int64, true),
            Field::new("task", DataType::Utf8, true),
        ],
        [("pandas", pandas.to_string())],
    ));
    let batch = RecordBatch::try_new(
        schema,
        vec![
            Arc::new(Int64Array::from(
                (0..tasks.len() as i64).collect::<Vec<_>>(),
            )),
            Arc::new(StringArray::from(tasks.to_vec())),
        ],
    )
    .map_err(|e| DataError::Invalid(format!("tasks: {e}")))?;
    write_parquet(path, &batch)
}

fn list_f64(field: &str) -> ListBuilder<Float64Builder> {
    ListBuilder::new(Float64Builder::new()).with_field(Arc::new(Field::new(
        field,
        DataType::Float64,
        true,
    )))
}

/// `meta/episodes/chunk-000/file-000.parquet`: one row per episode with its location and
/// per-episode statistics.
fn write_episodes(
    path: &Path,
    episodes: &[EpisodeRecord],
    features: &[(String, Feature)],
) -> Result<(), DataError> {
    let n = episodes.len();
    let mut fields = Vec::new();
    let mut arrays: Vec<ArrayRef> = Vec::new();
    let int_col = |fields: &mut Vec<Field>, arrays: &mut Vec<ArrayRef>, name: &str, v: Vec<i64>| {
        fields.push(Field::new(name, DataType::Int64, true));
        arrays.push(Arc::new(Int64Array::from(v)));
    };
    int_col(
        &mut fields,
        &mut arrays,
        "episode_index",
        episodes.iter().map(|e| e.index as i64).collect(),
    );
    let mut tasks = ListBuilder::new(StringBuilder::new()).with_field(Arc::new(Field::new(
        "element",
        DataType::Utf8,
        true,
    )));
    for e in episodes {
        tasks.values().append_value(&e.task);
        tasks.append(true);
    }
    let tasks = tasks.finish();
    fields.push(Field::new("tasks", tasks.data_type().clone(), true));
    arrays.push(Arc::new(tasks));
    int_col(
        &mut fields,
        &mut arrays,
        "length",
        episodes.iter().map(|e| e.length as i64).collect(),
    );
    int_col(
        &mut fields,
        &mut arrays,
        "data/chunk_index",
        episodes.iter().map(|e| e.chunk).collect(),
    );
    int_col(
        &mut fields,
        &mut arrays,
        "data/file_index",
        episodes.iter().map(|e| e.file).collect(),
    );
    int_col(
        &mut fields,
        &mut arrays,
        "dataset_from_index",
        episodes.iter().map(|e| e.from as i64).collect(),
    );
    int_col(
        &mut fields,
        &mut arrays,
        "dataset_to_index",
        episodes
            .iter()
            .map(|e| (e.from + e.length) as i64)
            .collect(),
    );
    for (key, _) in features.iter().filter(|(_, f)| f.dtype == "video") {
        let span = |e: &EpisodeRecord| {
            e.videos
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, s)| *s)
                .expect("every episode has a span of every video feature")
        };
        for (name, values) in [
            (
                "chunk_index",
                episodes.iter().map(|e| span(e).chunk).collect(),
            ),
            (
                "file_index",
                episodes.iter().map(|e| span(e).file).collect(),
            ),
        ] {
            int_col(
                &mut fields,
                &mut arrays,
                &format!("videos/{key}/{name}"),
                values,
            );
        }
        for (name, values) in [
            (
                "from_timestamp",
                episodes
                    .iter()
                    .map(|e| span(e).from_timestamp)
                    .collect::<Vec<_>>(),
            ),
            (
                "to_timestamp",
                episodes.iter().map(|e| span(e).to_timestamp).collect(),
            ),
        ] {
            fields.push(Field::new(
                format!("videos/{key}/{name}"),
                DataType::Float64,
                true,
            ));
            arrays.push(Arc::new(arrow_array::Float64Array::from(values)));
        }
    }

    let keys: Vec<String> = features
        .iter()
        .map(|(k, _)| k.clone())
        .chain(INDEX_COLUMNS.iter().map(|s| s.to_string()))
        .collect();
    for key in &keys {
        let image = features.iter().any(|(k, f)| k == key && f.is_visual());
        let stat_of = |e: &EpisodeRecord| {
            e.stats
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, s)| s.clone())
        };
        let names: Vec<&str> = ["min", "max", "mean", "std"]
            .into_iter()
            .chain(std::iter::once("count"))
            .chain(QUANTILES.iter().map(|(q, _)| *q))
            .collect();
        for name in names {
            let col_name = format!("stats/{key}/{name}");
            if name == "count" {
                let mut b = ListBuilder::new(Int64Builder::new()).with_field(Arc::new(Field::new(
                    "element",
                    DataType::Int64,
                    true,
                )));
                for e in episodes {
                    b.values()
                        .append_value(stat_of(e).map_or(0, |s| s.count) as i64);
                    b.append(true);
                }
                let a = b.finish();
                fields.push(Field::new(col_name, a.data_type().clone(), true));
                arrays.push(Arc::new(a));
                continue;
            }
            let pick = |s: &FeatureStats| -> Vec<f64> {
                match name {
                    "min" => s.min.clone(),
                    "max" => s.max.clone(),
                    "mean" => s.mean.clone(),
                    "std" => s.std.clone(),
                    q => s.quantiles[QUANTILES
                        .iter()
                        .position(|(n, _)| *n == q)
                        .expect("known quantile")]
                    .clone(),
                }
            };
            if image {
                let mut b = ListBuilder::new(ListBuilder::new(list_f64("element")).with_field(
                    Arc::new(Field::new(
                        "element",
                        DataType::List(Arc::new(Field::new("element", DataType::Float64, true))),
                        true,
                    )),
                ))
                .with_field(Arc::new(Field::new(
                    "element",
                    DataType::List(Arc::new(Field::new(
                        "element",
                        DataType::List(Arc::new(Field::new("element", DataType::Float64, true))),
                        true,
                    ))),
                    true,
                )));
                for e in episodes {
                    for v in stat_of(e).map(|s| pick(&s)).unwrap_or_default() {
                        b.values().values().values().append_value(v);
                        b.values().values().append(true);
                        b.values().append(true);
                    }
                    b.append(true);
                }
                let a = b.finish();
                fields.push(Field::new(col_name, a.data_type().clone(), true));
                arrays.push(Arc::new(a));
            } else {
                let mut b = list_f64("element");
                for e in episodes {
                    for v in stat_of(e).map(|s| pick(&s)).unwrap_or_default() {
                        b.values().append_value(v);
                    }
                    b.append(true);
                }
                let a = b.finish();
                fields.push(Field::new(col_name, a.data_type().clone(), true));
                arrays.push(Arc::new(a));
            }
        }
    }
    int_col(
        &mut fields,
        &mut arrays,
        "meta/episodes/chunk_index",
        vec![0; n],
    );
    int_col(
        &mut fields,
        &mut arrays,
        "meta/episodes/file_index",
        vec![0; n],
    );
    let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), arrays)
        .map_err(|e| DataError::Invalid(format!("episodes table: {e}")))?;
    write_parquet(path, &batch)
}

//! Frozen-ViT features on disk (`reinbot features`): every frame's encoder output computed once
//! into one file per camera beside the dataset, which training maps into memory instead of
//! holding the features (a ViT-B/16 frame is 197 × 768 values). A store is keyed by the SHA-256
//! of the encoder's files and by how each camera's frames are fitted to its input, so features
//! of other weights or another camera set-up are refused, never used.

use std::io::Write;
use std::path::{Path, PathBuf};

use burn::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::TrainError;
use crate::config::TrainConfig;
use crate::data::TrainData;

/// The store's folder inside the dataset.
pub const STORE_DIR: &str = "features";
const META: &str = "meta.json";
/// Frames encoded per forward pass while writing.
const CHUNK: usize = 32;

/// How stored features are written: f16 halves the disk and the page cache at a rounding of
/// about 1e-3 relative; f32 keeps them exact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "snake_case")]
pub enum FeatureDtype {
    #[default]
    F16,
    F32,
}

impl FeatureDtype {
    /// Bytes per value.
    pub fn bytes(self) -> usize {
        match self {
            FeatureDtype::F16 => 2,
            FeatureDtype::F32 => 4,
        }
    }
}

/// What `meta.json` records.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StoreMeta {
    /// [`store_key`] of the encoder and cameras the features were computed with.
    pub key: String,
    /// The encoder folder they came from (for people; the key is what is checked).
    pub vision_weights: PathBuf,
    pub dtype: FeatureDtype,
    /// One line per camera: its key, input size and fit.
    pub cameras: Vec<String>,
    /// Tokens per frame (CLS + patches) and their width.
    pub tokens: usize,
    pub width: usize,
    /// Frames of each dataset episode, in episode order.
    pub frames: Vec<usize>,
}

/// A store opened for reading: one memory map per camera.
pub struct FeatureStore {
    pub meta: StoreMeta,
    /// The first row of each episode.
    offsets: Vec<usize>,
    maps: Vec<memmap2::Mmap>,
}

fn io(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Data(format!("{}: {e}", path.display()))
}

fn camera_file(dir: &Path, c: usize) -> PathBuf {
    dir.join(format!("camera-{c}.bin"))
}

/// SHA-256 over the encoder folder's config.json, preprocessor_config.json and
/// model.safetensors, and each camera's key, size and fit, in hex.
pub fn store_key(cfg: &TrainConfig, data: &TrainData) -> Result<String, TrainError> {
    let weights = vision_weights(cfg)?;
    let mut h = Sha256::new();
    for name in [
        "config.json",
        "preprocessor_config.json",
        "model.safetensors",
    ] {
        let path = weights.join(name);
        let mut file = std::fs::File::open(&path).map_err(|e| io(&path, e))?;
        std::io::copy(&mut file, &mut h).map_err(|e| io(&path, e))?;
    }
    for line in camera_lines(cfg, data) {
        h.update(line.as_bytes());
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

fn vision_weights(cfg: &TrainConfig) -> Result<&Path, TrainError> {
    cfg.model
        .vision
        .weights
        .as_deref()
        .ok_or_else(|| TrainError::Config {
            path: "model.vision.weights".into(),
            message: "a feature store holds a pretrained ViT's features: give --vision-weights"
                .into(),
        })
}

fn camera_lines(cfg: &TrainConfig, data: &TrainData) -> Vec<String> {
    cfg.model
        .cameras
        .iter()
        .enumerate()
        .map(|(c, cam)| {
            let [h, w] = cam.size;
            format!("{} {w}x{h} {}", cam.key, data.processor.camera_fit(c))
        })
        .collect()
}

/// Computes every frame's features with `cfg`'s frozen ViT and writes the store into
/// `dataset/features` (through a temporary folder renamed into place, so a crash leaves the
/// previous store whole), the ViT running on `device`. `progress` is called with (frames
/// done, frames in all).
pub fn write_store(
    cfg: &TrainConfig,
    dtype: FeatureDtype,
    device: reinbot_core::DeviceSpec,
    progress: &dyn Fn(usize, usize),
) -> Result<StoreMeta, TrainError> {
    let model_cfg = cfg.resolved_model()?;
    let device = reinbot_model::device::open(device)?;
    let data = TrainData::open(cfg, &model_cfg)?;
    let key = store_key(cfg, &data)?;
    let net = crate::run::initial_network(cfg, &device)?;
    let dataset = &cfg.data.dataset;
    let frames = episode_frames(&data);
    let total: usize = frames.iter().sum::<usize>() * model_cfg.cameras.len();
    let tmp = dataset.join(format!(".{STORE_DIR}.tmp"));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
    let (mut tokens, mut width, mut done) = (0, 0, 0);
    for (c, cam) in model_cfg.cameras.iter().enumerate() {
        let path = camera_file(&tmp, c);
        let file = std::fs::File::create(&path).map_err(|e| io(&path, e))?;
        let mut out = std::io::BufWriter::new(file);
        let [h, w] = cam.size;
        for (e, &n) in frames.iter().enumerate() {
            let ep = data.loader.episode(e)?;
            let images = ep.images.get(&cam.key).filter(|v| v.len() == n);
            let images = images.ok_or_else(|| {
                TrainError::Data(format!("episode {e} has not {n} frames of `{}`", cam.key))
            })?;
            for chunk in images.chunks(CHUNK) {
                let mut pixels = Vec::with_capacity(chunk.len() * 3 * h * w);
                for img in chunk {
                    let fit = data.processor.camera_fit(c);
                    reinbot_core::processor::image_chw(img, cam.size, fit, (0, 0), &mut pixels);
                }
                let batch = TensorData::new(pixels, [chunk.len(), 3, h, w]);
                let feats = net.vision.features(Tensor::from_data(batch, &device), c);
                [_, tokens, width] = feats.dims();
                let values = feats
                    .into_data()
                    .try_to_vec::<f32>()
                    .map_err(|e| TrainError::Data(format!("{e:?}")))?;
                write_values(&mut out, &values, dtype).map_err(|e| io(&path, e))?;
                done += chunk.len();
                progress(done, total);
            }
        }
        out.flush().map_err(|e| io(&path, e))?;
    }
    let meta = StoreMeta {
        key,
        vision_weights: vision_weights(cfg)?.to_path_buf(),
        dtype,
        cameras: camera_lines(cfg, &data),
        tokens,
        width,
        frames,
    };
    let meta_path = tmp.join(META);
    let json = serde_json::to_string_pretty(&meta).expect("meta serialises");
    std::fs::write(&meta_path, json).map_err(|e| io(&meta_path, e))?;
    let dest = dataset.join(STORE_DIR);
    let old = dataset.join(format!(".{STORE_DIR}.old"));
    let _ = std::fs::remove_dir_all(&old);
    if dest.exists() {
        std::fs::rename(&dest, &old).map_err(|e| io(&dest, e))?;
    }
    std::fs::rename(&tmp, &dest).map_err(|e| io(&dest, e))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(meta)
}

/// Frames of each dataset episode.
pub(crate) fn episode_frames(data: &TrainData) -> Vec<usize> {
    let episodes = data.loader.dataset().episodes();
    episodes.iter().map(|e| e.length).collect()
}

fn write_values(out: &mut impl Write, values: &[f32], dtype: FeatureDtype) -> std::io::Result<()> {
    match dtype {
        FeatureDtype::F32 => values
            .iter()
            .try_for_each(|v| out.write_all(&v.to_le_bytes())),
        FeatureDtype::F16 => values
            .iter()
            .try_for_each(|v| out.write_all(&half::f16::from_f32(*v).to_le_bytes())),
    }
}

impl FeatureStore {
    /// Opens `dataset/features`, refusing it when its key is not `key` (other weights, other
    /// cameras), its episodes' frame counts are not `frames` (the dataset changed), or its files
    /// are not the size its meta.json says.
    pub fn open(dataset: &Path, key: &str, frames: &[usize]) -> Result<Self, TrainError> {
        let dir = dataset.join(STORE_DIR);
        let meta_path = dir.join(META);
        let redo = "run `reinbot features` with the training's flags to write it";
        let text = std::fs::read_to_string(&meta_path)
            .map_err(|e| io(&meta_path, format!("{e}: no feature store; {redo}")))?;
        let meta: StoreMeta = serde_json::from_str(&text).map_err(|e| io(&meta_path, e))?;
        if meta.key != key {
            return Err(io(
                &meta_path,
                format!(
                    "stale features: computed with other encoder weights or cameras ({}; from \
                     {}); {redo}",
                    meta.cameras.join(", "),
                    meta.vision_weights.display()
                ),
            ));
        }
        if meta.frames != frames {
            return Err(io(
                &meta_path,
                format!(
                    "stale features: written for {} episodes ({} frames), the dataset has {} \
                     ({} frames); {redo}",
                    meta.frames.len(),
                    meta.frames.iter().sum::<usize>(),
                    frames.len(),
                    frames.iter().sum::<usize>()
                ),
            ));
        }
        let mut offsets = Vec::with_capacity(meta.frames.len());
        let mut rows = 0;
        for n in &meta.frames {
            offsets.push(rows);
            rows += n;
        }
        let expected = rows * meta.tokens * meta.width * meta.dtype.bytes();
        let maps = (0..meta.cameras.len())
            .map(|c| {
                let path = camera_file(&dir, c);
                let file = std::fs::File::open(&path).map_err(|e| io(&path, e))?;
                // SAFETY: the store is written once through a renamed folder and only read
                // after; a file truncated behind our back is caught by the size check below
                // only at open, which is the map's documented hazard.
                let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| io(&path, e))?;
                if map.len() != expected {
                    return Err(io(
                        &path,
                        format!("{} bytes, expected {expected}; {redo}", map.len()),
                    ));
                }
                Ok(map)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            meta,
            offsets,
            maps,
        })
    }

    /// Appends the features of camera `c`, episode `e`, frame `f` ([tokens × width]) to `out`.
    pub fn extend_frame(&self, c: usize, e: usize, f: usize, out: &mut Vec<f32>) {
        let len = self.meta.tokens * self.meta.width;
        let b = self.meta.dtype.bytes();
        let start = (self.offsets[e] + f) * len * b;
        let bytes = &self.maps[c][start..start + len * b];
        match self.meta.dtype {
            FeatureDtype::F32 => out.extend(
                bytes
                    .chunks_exact(4)
                    .map(|x| f32::from_le_bytes([x[0], x[1], x[2], x[3]])),
            ),
            FeatureDtype::F16 => out.extend(
                bytes
                    .chunks_exact(2)
                    .map(|x| half::f16::from_le_bytes([x[0], x[1]]).to_f32()),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-camera store of `values` (2 episodes of 2 and 1 frames, 1 token of 4).
    fn store_of(values: &[f32], dtype: FeatureDtype, dir: &Path) -> FeatureStore {
        let path = camera_file(dir, 0);
        let mut out = std::fs::File::create(&path).unwrap();
        write_values(&mut out, values, dtype).unwrap();
        drop(out);
        let file = std::fs::File::open(&path).unwrap();
        let meta = StoreMeta {
            key: String::new(),
            vision_weights: PathBuf::new(),
            dtype,
            cameras: vec!["cam".into()],
            tokens: 1,
            width: 4,
            frames: vec![2, 1],
        };
        FeatureStore {
            meta,
            offsets: vec![0, 2],
            maps: vec![unsafe { memmap2::Mmap::map(&file) }.unwrap()],
        }
    }

    #[test]
    fn stored_features_read_back_bit_identical_or_as_f16_rounds_them() {
        let tmp = tempfile::tempdir().unwrap();
        let values: Vec<f32> = (0..12).map(|i| (i as f32 * 0.731).sin() * 3e3).collect();
        let f32_store = store_of(&values, FeatureDtype::F32, tmp.path());
        let mut got = Vec::new();
        for (e, f) in [(0, 0), (0, 1), (1, 0)] {
            f32_store.extend_frame(0, e, f, &mut got);
        }
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&got), bits(&values));
        let f16_store = store_of(&values, FeatureDtype::F16, tmp.path());
        let mut got = Vec::new();
        f16_store.extend_frame(0, 1, 0, &mut got);
        let rounded: Vec<f32> = values[8..]
            .iter()
            .map(|v| half::f16::from_f32(*v).to_f32())
            .collect();
        assert_eq!(bits(&got), bits(&rounded));
        assert!(
            got.iter()
                .zip(&values[8..])
                .all(|(a, b)| (a - b).abs() <= 1e-3 * b.abs())
        );
    }
}

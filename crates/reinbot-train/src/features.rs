//! Where a batch's expensive inputs come from: a frozen ViT's features per (camera, episode,
//! frame), computed once and cached or read from the dataset's feature store, and a pretrained
//! text encoder's features per distinct instruction. Training steps and validation draw their
//! batches through the same source.

use std::collections::HashMap;
use std::sync::Mutex;

use burn::prelude::*;
use reinbot_model::{ReinboT, TrainBatch};

use crate::TrainError;
use crate::config::TrainConfig;
use crate::data::{FrameFeatures, FrameId, TrainData};
use crate::feature_store::{FeatureStore, episode_frames, store_key};

/// Cached frame features, keyed by (camera, episode, frame).
type FrameCache = Mutex<HashMap<(usize, usize, usize), Vec<f32>>>;

pub(crate) struct FeatureSource {
    /// `Some` when the ViT is frozen and its features are cached.
    frames: Option<FrameCache>,
    /// `Some` when they are read from the dataset's store instead.
    store: Option<FeatureStore>,
    /// Pretrained text features per instruction (the empty one included).
    text: Option<HashMap<String, Vec<f32>>>,
}

impl FeatureSource {
    pub(crate) fn new(
        cfg: &TrainConfig,
        model: &reinbot_model::ModelConfig,
        data: &TrainData,
    ) -> Result<Self, TrainError> {
        let store = if cfg.data.feature_store {
            if !model.vision.frozen {
                return Err(TrainError::Config {
                    path: "data.feature_store".into(),
                    message: "stored features are a frozen ViT's: the model's ViT trains".into(),
                });
            }
            let key = store_key(cfg, data)?;
            let store = FeatureStore::open(&cfg.data.dataset, &key, &episode_frames(data))?;
            tracing::info!(
                "frame features from {} ({:?})",
                cfg.data
                    .dataset
                    .join(crate::feature_store::STORE_DIR)
                    .display(),
                store.meta.dtype
            );
            Some(store)
        } else {
            None
        };
        let frames = (store.is_none() && model.vision.frozen && cfg.data.feature_cache)
            .then(|| Mutex::new(HashMap::new()));
        let text = if model.text.encoder.takes_features() {
            let mut instructions: Vec<String> = data.loader.dataset().tasks().to_vec();
            instructions.push(String::new());
            Some(reinbot_model::encoders::sentence_features(
                &model.text,
                &instructions,
            )?)
        } else {
            None
        };
        Ok(Self {
            frames,
            store,
            text,
        })
    }

    /// Whether batches take the ViT's features from the cache (then `batch` needs the network).
    pub(crate) fn caches_frames(&self) -> bool {
        self.frames.is_some()
    }

    /// The batch of `windows`. With a feature cache, missing frame features are computed by
    /// `vit` on `feature_device` and brought to the batch's device by `lift`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn batch(
        &self,
        data: &TrainData,
        vit: Option<&ReinboT>,
        windows: &[usize],
        step_seed: u64,
        augment: bool,
        device: &Device,
        feature_device: &Device,
        lift: impl Fn(Tensor<3>) -> Tensor<3>,
    ) -> Result<TrainBatch, TrainError> {
        let cached = |c: usize, ids: &[FrameId]| -> Result<Tensor<3>, TrainError> {
            if let Some(store) = &self.store {
                return Ok(stored(store, c, ids, device));
            }
            let (Some(cache), Some(net)) = (&self.frames, vit) else {
                return Err(TrainError::Data("no frame-feature cache".into()));
            };
            features_for(net, data, cache, c, ids, feature_device).map(&lift)
        };
        let features: Option<FrameFeatures<'_>> = if self.frames.is_some() || self.store.is_some() {
            Some(&cached)
        } else {
            None
        };
        let (batch, _) = data.batch(
            windows,
            step_seed,
            augment,
            features,
            self.text.as_ref(),
            device,
        )?;
        Ok(batch)
    }
}

/// Stored ViT features for the frames `ids` of camera `c` ([n, tokens, width]; zeros for
/// padded slots).
fn stored(store: &FeatureStore, c: usize, ids: &[FrameId], device: &Device) -> Tensor<3> {
    let (tokens, width) = (store.meta.tokens, store.meta.width);
    let mut out = Vec::with_capacity(ids.len() * tokens * width);
    for id in ids {
        match id {
            Some((e, f)) => store.extend_frame(c, *e, *f, &mut out),
            None => out.extend(std::iter::repeat_n(0.0, tokens * width)),
        }
    }
    Tensor::from_data(TensorData::new(out, [ids.len(), tokens, width]), device)
}

/// Cached ViT features for the frames `ids` of camera `c` ([n, 1 + patches, width]; zeros
/// for padded slots), computing the missing ones in one batch.
fn features_for(
    net: &ReinboT,
    data: &TrainData,
    cache: &FrameCache,
    c: usize,
    ids: &[FrameId],
    device: &Device,
) -> Result<Tensor<3>, TrainError> {
    let cam = &net.config().cameras[c];
    let [h, w] = cam.size;
    let missing: Vec<(usize, usize)> = {
        let have = cache.lock().expect("cache lock");
        let mut m: Vec<(usize, usize)> = ids
            .iter()
            .flatten()
            .copied()
            .filter(|(e, f)| !have.contains_key(&(c, *e, *f)))
            .collect();
        m.sort();
        m.dedup();
        m
    };
    for chunk in missing.chunks(64) {
        let mut pixels = Vec::with_capacity(chunk.len() * 3 * h * w);
        for &(e, f) in chunk {
            let ep = data.loader.episode(e)?;
            let img = ep
                .images
                .get(&cam.key)
                .and_then(|v| v.get(f))
                .ok_or_else(|| {
                    TrainError::Data(format!("episode {e} frame {f} has no `{}`", cam.key))
                })?;
            reinbot_core::processor::image_chw(
                img,
                cam.size,
                data.processor.camera_fit(c),
                (0, 0),
                &mut pixels,
            );
        }
        let images =
            Tensor::<4>::from_data(TensorData::new(pixels, [chunk.len(), 3, h, w]), device);
        let feats = net.vision.features(images, c);
        let [n, p, width] = feats.dims();
        let v: Vec<f32> = feats
            .into_data()
            .try_to_vec::<f32>()
            .map_err(|e| TrainError::Data(format!("{e:?}")))?;
        let mut have = cache.lock().expect("cache lock");
        for (i, &(e, f)) in chunk.iter().enumerate().take(n) {
            have.insert((c, e, f), v[i * p * width..(i + 1) * p * width].to_vec());
        }
    }
    let patches = (h / net.config().vision.patch) * (w / net.config().vision.patch) + 1;
    let width = net.config().vision.width;
    let have = cache.lock().expect("cache lock");
    let mut out = Vec::with_capacity(ids.len() * patches * width);
    for id in ids {
        match id {
            Some((e, f)) => out.extend_from_slice(&have[&(c, *e, *f)]),
            None => out.extend(std::iter::repeat_n(0.0, patches * width)),
        }
    }
    Ok(Tensor::from_data(
        TensorData::new(out, [ids.len(), patches, width]),
        device,
    ))
}

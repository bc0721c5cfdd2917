//! The run configuration (a TOML file; CLI flags override it). Every default is the paper's
//! (Table 4) scaled for the model preset: `TrainConfig::for_preset`.

use std::path::{Path, PathBuf};

use reinbot_core::vocab::{
    CameraRole, PerComponent, Preset, RewardComponent, RewardMode, RtgScale, RwrWeighting, Source,
};
use reinbot_core::{CameraChoice, Embodiment};
pub use reinbot_core::{Stage, Variant};
use reinbot_model::config::TextEncoderKind;
use reinbot_model::{ModelConfig, PresetSpec};
use serde::{Deserialize, Serialize};

use crate::TrainError;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OptimConfig {
    pub lr: f64,
    pub weight_decay: f64,
    pub betas: [f64; 2],
    pub eps: f64,
    pub batch: usize,
    /// Passes over the training windows; `max_steps` caps the run when set.
    pub epochs: f64,
    pub max_steps: Option<usize>,
    /// Linear warm-up, in epochs, then cosine to zero.
    pub warmup_epochs: f64,
    /// Global gradient-norm clip (over all parameters together).
    pub clip_norm: f64,
    /// Data-parallel shards of each batch, one thread each (`reinbot_model::parallel`): the
    /// same gradient as one shard up to float rounding, with both cores of a 2-core machine
    /// busy. Dropout draws one stream per shard, so a run reproduces for a given count; 1
    /// runs the step on one thread (advantage-weighted runs always do).
    #[serde(default = "default_shards")]
    pub shards: usize,
    /// Windows per forward pass within a shard, run one after another with their gradients
    /// summed (the same step; bounds the memory of large presets). None: a shard's whole part.
    #[serde(default)]
    pub micro_batch: Option<usize>,
}

fn default_shards() -> usize {
    2
}

impl OptimConfig {
    /// How each step spreads its batch over threads and micro-batches, and over `devices`
    /// (autodiff devices, one shard each) where there are several.
    pub fn step_plan(&self, devices: Vec<burn::tensor::Device>) -> reinbot_model::StepPlan {
        reinbot_model::StepPlan {
            shards: self.shards,
            micro_batch: self.micro_batch,
            devices,
        }
    }
}

/// Which episodes go in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataConfig {
    pub dataset: PathBuf,
    /// Fraction of episodes held out for the validation loss (chosen by the seed).
    pub val_fraction: f64,
    /// Random-shift augmentation (GR-1: pad 10 static / 4 gripper, then crop back).
    pub augment: bool,
    /// Padding per camera, in camera order.
    pub shift_pad: Vec<usize>,
    /// Cache a frozen ViT's features per frame (augmentation is then off for those frames).
    pub feature_cache: bool,
    /// Read a frozen ViT's features from the dataset's store (`reinbot features`) instead of
    /// computing and caching them; a store of other weights, cameras or episodes is refused.
    #[serde(default)]
    pub feature_store: bool,
    /// Decoded-episode cache (MB); unset, it holds the whole decoded dataset, up to half the
    /// memory available at the start ([`reinbot_data::cache_budget::auto_budget`]). Windows are
    /// drawn at random over the whole dataset, so a budget below its decoded size re-reads and
    /// re-decodes episodes on almost every step: training tiny with both cameras on the
    /// `calvin` recipe (~2.7 GB decoded) ran 1.5× slower at 2 GB than at 4 GB.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cache_mb: Option<usize>,
    /// What the RTG targets are divided by (L_RTG is on the raw scale either way).
    #[serde(default)]
    pub rtg_scale: RtgScale,
    /// The sources of the episodes that go in (empty: every source). An oracle filter for
    /// diagnosis: with `[expert, play]`, imitation learns from the good data only.
    #[serde(default)]
    pub sources: Vec<Source>,
    /// Only the episodes whose task succeeded go in (filtered behaviour cloning: the success
    /// flag is what the sparse return is made of, so every method could use it).
    #[serde(default)]
    pub successful_only: bool,
    /// Only the episodes whose total return-to-go at t = 0 (under `reward_mode`) is in this top
    /// fraction of their task's go in, at least one per task (filtered imitation by return;
    /// unset: every episode). A task is the simulator's task id, else the instruction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub top_fraction: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Run directory (checkpoints, metrics, plots).
    pub out: PathBuf,
    pub seed: u64,
    pub stage: Stage,
    /// Checkpoint (a run directory or a model directory) to start from.
    pub init_from: Option<PathBuf>,
    pub variant: Variant,
    /// The robot's conventions (state, action, gripper, cameras). Unset: the dataset's
    /// `meta/embodiment.toml`, else inferred from the data and printed
    /// ([`Self::fit_to_dataset`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub embodiment: Option<Embodiment>,
    /// Which return the RTG head learns (and RWR weights by).
    pub reward_mode: RewardMode,
    /// Reward components r1..r4 kept in the RTG (the "w/o r_i" ablations set one false).
    pub components: PerComponent<bool>,
    /// RWR's discount γ.
    pub rwr_gamma: f64,
    /// How RWR weighs the action loss by the discounted return.
    #[serde(default)]
    pub rwr_weighting: RwrWeighting,
    pub model: ModelConfig,
    pub data: DataConfig,
    pub optim: OptimConfig,
    pub checkpoint_every: usize,
    pub keep_last: usize,
    pub log_every: usize,
    /// Validation loss every this many steps (and at the end).
    pub val_every: usize,
    /// Windows used per validation pass.
    pub val_windows: usize,
    /// Where the model asks for pretrained encoders but names no weights: freeze a randomly
    /// initialised ViT and give each instruction a fixed random vector (a smoke test of the
    /// pipeline at the real sizes; the features mean nothing).
    #[serde(default)]
    pub random_encoders: bool,
}

impl TrainConfig {
    /// Defaults for a model preset: Table 4 for `paper`, shorter and smaller for the others
    /// ([`reinbot_model::PresetSpec`]).
    pub fn for_preset(preset: Preset, dataset: &Path, out: &Path) -> Self {
        let PresetSpec { model, training: t } = PresetSpec::of(preset);
        let pads = model
            .cameras
            .iter()
            .map(|c| CameraRole::of_key(&c.key).shift_pad())
            .collect();
        Self {
            out: out.to_path_buf(),
            seed: 0,
            stage: Stage::Pretrain,
            init_from: None,
            variant: Variant::Reinbot,
            embodiment: None,
            reward_mode: RewardMode::DenseFull,
            components: [true; RewardComponent::COUNT],
            rwr_gamma: 0.9,
            rwr_weighting: RwrWeighting::Return,
            data: DataConfig {
                dataset: dataset.to_path_buf(),
                val_fraction: 0.05,
                augment: true,
                shift_pad: pads,
                feature_cache: model.vision.frozen,
                feature_store: false,
                cache_mb: None,
                rtg_scale: RtgScale::default(),
                sources: Vec::new(),
                successful_only: false,
                top_fraction: None,
            },
            model,
            optim: OptimConfig {
                lr: t.lr,
                weight_decay: 0.01,
                betas: [0.9, 0.999],
                eps: 1e-8,
                batch: t.batch,
                epochs: t.epochs,
                max_steps: t.max_steps,
                warmup_epochs: t.warmup_epochs,
                clip_norm: 1.0,
                shards: default_shards(),
                micro_batch: None,
            },
            checkpoint_every: 500,
            keep_last: 3,
            log_every: 10,
            val_every: 200,
            val_windows: 256,
            random_encoders: false,
        }
    }

    /// Names the pretrained encoders' folders (`None` keeps the config's): a ViT-MAE folder
    /// freezes the ViT at its weights, a CLIP folder makes the text features CLIP's. The model's
    /// sizes are then fitted to the weights; the lines that say what changed, to be printed.
    pub fn use_encoders(
        &mut self,
        vision: Option<&Path>,
        text: Option<&Path>,
    ) -> Result<Vec<String>, TrainError> {
        let mut changed = Vec::new();
        // Absolute, so that the run's config and the model find them from anywhere.
        let absolute = |dir: &Path, flag: &str| {
            std::fs::canonicalize(dir).map_err(|e| TrainError::Config {
                path: flag.into(),
                message: format!("{}: {e}", dir.display()),
            })
        };
        let vision = vision
            .map(|d| absolute(d, "model.vision.weights"))
            .transpose()?;
        let text = text
            .map(|d| absolute(d, "model.text.weights"))
            .transpose()?;
        if let Some(dir) = vision {
            if !self.model.vision.frozen {
                changed.push("vision.frozen = true (pretrained weights stay frozen)".into());
                self.model.vision.frozen = true;
                self.data.feature_cache = true;
            }
            self.model.vision.weights = Some(dir);
        }
        if let Some(dir) = text {
            if self.model.text.encoder != TextEncoderKind::Pretrained {
                changed.push(format!(
                    "text.encoder = \"pretrained\" (was \"{}\")",
                    format!("{:?}", self.model.text.encoder).to_lowercase()
                ));
                self.model.text.encoder = TextEncoderKind::Pretrained;
            }
            self.model.text.weights = Some(dir);
        }
        changed.extend(reinbot_model::encoders::fit_to_weights(&mut self.model)?);
        Ok(changed)
    }

    /// Keeps only the cameras `choice` names (dataset keys, or their last part: `corner` for
    /// `observation.images.corner`), in the dataset's order; `All` keeps every one. Call it
    /// after [`Self::fit_to_dataset`]. A network without cameras has no vision encoder and no
    /// image decoder: it acts from proprioception and language.
    pub fn use_cameras(&mut self, choice: &CameraChoice) -> Result<(), TrainError> {
        let keys: &[String] = match choice {
            CameraChoice::All => return Ok(()),
            CameraChoice::NoVision => &[],
            CameraChoice::Keys(keys) => keys,
        };
        let known: Vec<String> = self.model.cameras.iter().map(|c| c.key.clone()).collect();
        let mut chosen = Vec::new();
        for k in keys {
            let full = known
                .iter()
                .find(|c| *c == k || c.rsplit('.').next() == Some(k.as_str()))
                .ok_or_else(|| TrainError::Config {
                    path: "embodiment.cameras".into(),
                    message: format!(
                        "no camera `{k}`; expected `none` or some of: {}",
                        if known.is_empty() {
                            "(the dataset has none)".into()
                        } else {
                            known.join(", ")
                        }
                    ),
                })?;
            chosen.push(full.clone());
        }
        self.retain_cameras(|c| chosen.contains(&c.key));
        if let Some(e) = self.embodiment.as_mut() {
            e.cameras.retain(|c| chosen.contains(&c.key));
        }
        Ok(())
    }

    /// Gives the network the scene-state token (CALVIN's `scene_obs`: the articulated joints'
    /// and the blocks' states), as wide as the dataset's `observation.environment_state`.
    pub fn use_scene_state(
        &mut self,
        ds: &reinbot_data::lerobot::LeRobotDataset,
    ) -> Result<(), TrainError> {
        let key = reinbot_core::columns::ENV_STATE;
        let dim = ds
            .features()
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, f)| f.shape.iter().product::<usize>())
            .filter(|d| *d > 0)
            .ok_or_else(|| TrainError::Config {
                path: "model.embodiment.scene_dim".into(),
                message: format!(
                    "{}: the dataset has no `{key}` feature for a scene-state token",
                    ds.root().display()
                ),
            })?;
        self.model.embodiment.scene_dim = Some(dim);
        Ok(())
    }

    /// Drops the cameras `keep` refuses (with their augmentation pads); without cameras the
    /// network has no image decoder and there are no features to cache.
    fn retain_cameras(&mut self, keep: impl Fn(&reinbot_model::config::CameraConfig) -> bool) {
        let pads = std::mem::take(&mut self.data.shift_pad);
        let (cams, pads): (Vec<_>, Vec<_>) = std::mem::take(&mut self.model.cameras)
            .into_iter()
            .zip(pads.into_iter().chain(std::iter::repeat(0)))
            .filter(|(c, _)| keep(c))
            .unzip();
        self.set_cameras(cams, pads);
    }

    /// The network's cameras and their augmentation pads; without cameras the network has no
    /// image decoder and there are no features to cache.
    fn set_cameras(&mut self, cams: Vec<reinbot_model::config::CameraConfig>, pads: Vec<usize>) {
        self.model.cameras = cams;
        self.data.shift_pad = pads;
        if self.model.cameras.is_empty() {
            self.model.image_decoder = None;
            self.data.feature_cache = false;
        }
    }

    /// Fits the config to its dataset: the embodiment (the config's, else the dataset's
    /// `meta/embodiment.toml`, else inferred: the returned notes say how), then the network's
    /// cameras (the embodiment's, each at the size the config gives for it, else at the
    /// preset's size for its role), state and action widths to it.
    pub fn fit_to_dataset(
        &mut self,
        ds: &reinbot_data::lerobot::LeRobotDataset,
    ) -> Result<reinbot_data::embodiment::Resolved, TrainError> {
        let resolved = reinbot_data::embodiment::resolve(ds, self.embodiment.as_ref())?;
        let e = &resolved.embodiment;
        let preset_cams = PresetSpec::of(self.model.preset).model.cameras;
        let old: Vec<(reinbot_model::config::CameraConfig, usize)> = self
            .model
            .cameras
            .iter()
            .cloned()
            .zip(
                self.data
                    .shift_pad
                    .iter()
                    .copied()
                    .chain(std::iter::repeat(0)),
            )
            .collect();
        let (cams, pads): (Vec<_>, Vec<_>) = e
            .cameras
            .iter()
            .map(|c| {
                let role = CameraRole::of_key(&c.key);
                match old.iter().find(|(o, _)| o.key == c.key) {
                    Some((o, pad)) => (o.clone(), *pad),
                    None => {
                        let size = preset_cams
                            .iter()
                            .find(|p| CameraRole::of_key(&p.key) == role)
                            .or(preset_cams.first())
                            .map_or([32, 32], |p| p.size);
                        let cam = reinbot_model::config::CameraConfig {
                            key: c.key.clone(),
                            size,
                        };
                        (cam, role.shift_pad())
                    }
                }
            })
            .unzip();
        self.set_cameras(cams, pads);
        self.model.embodiment.state_arm_dim = e.state_inputs().len();
        self.model.embodiment.action_arm_dim = e.action_outputs().len();
        self.embodiment = Some(e.clone());
        Ok(resolved)
    }

    pub fn from_toml(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// A run config from TOML text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, TrainError> {
        let de = toml::Deserializer::parse(text).map_err(|e| TrainError::Config {
            path: file.to_string(),
            message: e.to_string(),
        })?;
        serde_path_to_error::deserialize(de).map_err(|e| TrainError::Config {
            path: file.to_string(),
            message: format!("field `{}`: {}", e.path(), e.inner()),
        })
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("config serialises")
    }

    /// The model as this variant and reward mode need it (RTG width, branch on or off).
    pub fn resolved_model(&self) -> Result<ModelConfig, TrainError> {
        let mut m = self.model.clone();
        match self.variant {
            Variant::Reinbot => {
                if let Some(r) = m.rtg.as_mut() {
                    r.dim = self.reward_mode.rtg_dim();
                } else {
                    return Err(TrainError::Config {
                        path: "model.rtg".into(),
                        message: "the reinbot variant needs an RTG branch".into(),
                    });
                }
            }
            Variant::Gr1 | Variant::Rwr => m.rtg = None,
        }
        if self.random_encoders {
            if m.text.encoder == TextEncoderKind::Pretrained && m.text.weights.is_none() {
                m.text.encoder = TextEncoderKind::Random;
            }
        } else if let Some(e) = reinbot_model::encoders::missing_weights(&m) {
            return Err(e.into());
        }
        m.validate()?;
        if let Some(k) = self.data.top_fraction
            && !(k > 0.0 && k <= 1.0)
        {
            return Err(TrainError::Config {
                path: "data.top_fraction".into(),
                message: format!("{k} must lie in (0, 1], e.g. 0.25 for each task's top quarter"),
            });
        }
        Ok(m)
    }
}

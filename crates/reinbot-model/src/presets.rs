//! The named presets in one place: `small` (CPU runs) is the base, `tiny` (tests) and `paper`
//! (the published sizes: Appendix Tables 3 and 4, docs/DESIGN.md §3) are written as what they
//! change. Each preset carries its network and its training defaults.

use reinbot_core::{CameraRole, Preset};

use crate::config::*;

/// Optimiser defaults of a preset (the paper's Table 4 for `paper`, shorter runs otherwise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainingDefaults {
    pub batch: usize,
    /// Passes over the training windows.
    pub epochs: f64,
    /// A cap on optimiser steps (`None`: the epochs decide).
    pub max_steps: Option<usize>,
    /// Peak learning rate.
    pub lr: f64,
    /// Linear warm-up, in epochs.
    pub warmup_epochs: f64,
}

/// A preset: its network and its training defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct PresetSpec {
    pub model: ModelConfig,
    pub training: TrainingDefaults,
}

/// The built-in simulator's cameras at their default sizes.
fn sim_cameras(size: [usize; 2], gripper_size: [usize; 2]) -> Vec<CameraConfig> {
    vec![
        CameraConfig {
            key: CameraRole::Static.key().into(),
            size,
        },
        CameraConfig {
            key: CameraRole::Gripper.key().into(),
            size: gripper_size,
        },
    ]
}

/// The base every preset starts from: `small`.
fn small() -> PresetSpec {
    PresetSpec {
        model: ModelConfig {
            preset: Preset::Small,
            backbone: BackboneConfig {
                hidden: 128,
                layers: 4,
                heads: 4,
                mlp_ratio: 4,
                dropout: 0.1,
                history: 10,
            },
            cameras: sim_cameras([96, 96], [64, 64]),
            vision: VisionConfig {
                patch: 16,
                width: 96,
                layers: 2,
                heads: 4,
                mlp_ratio: 2,
                frozen: false,
                weights: None,
            },
            resampler: ResamplerConfig {
                latents: 9,
                depth: 1,
                heads: 4,
                head_dim: 32,
            },
            text: TextConfig {
                encoder: TextEncoderKind::Learned,
                vocab: 2048,
                max_words: 16,
                feature_dim: 384,
                weights: None,
            },
            embodiment: EmbodimentConfig {
                state_arm_dim: 6,
                action_arm_dim: 4,
                chunk: 5,
                scene_dim: None,
            },
            rtg: Some(RtgConfig {
                width: 64,
                layers: 2,
                heads: 4,
                dim: reinbot_core::RewardMode::DenseFull.rtg_dim(),
                conditioning: reinbot_core::RtgConditioning::Hidden,
                value_dropout: 0.0,
                hidden_to_actions: true,
                detach_backbone: false,
                predict_outcome: false,
            }),
            cvae: CvaeConfig {
                latent: 16,
                width: 64,
                heads: 4,
                encoder_layers: 2,
                decoder_layers: 2,
            },
            image_decoder: Some(ImageDecoderConfig {
                queries: 4,
                width: 64,
                layers: 1,
                heads: 4,
                patch: 16,
                future: 3,
            }),
            loss: LossConfig::default(),
        },
        training: TrainingDefaults {
            batch: 16,
            epochs: 3.0,
            max_steps: None,
            lr: 5e-4,
            warmup_epochs: 1.0,
        },
    }
}

/// `tiny`: every width a quarter or less, a 4-step history, 40 steps.
fn tiny() -> PresetSpec {
    let base = small();
    let m = base.model;
    PresetSpec {
        model: ModelConfig {
            preset: Preset::Tiny,
            backbone: BackboneConfig {
                hidden: 32,
                layers: 2,
                heads: 2,
                dropout: 0.0,
                history: 4,
                ..m.backbone
            },
            vision: VisionConfig {
                width: 32,
                layers: 1,
                heads: 2,
                ..m.vision
            },
            resampler: ResamplerConfig {
                latents: 3,
                depth: 1,
                heads: 2,
                head_dim: 16,
            },
            text: TextConfig {
                vocab: 512,
                max_words: 12,
                ..m.text
            },
            embodiment: EmbodimentConfig {
                chunk: 3,
                ..m.embodiment
            },
            rtg: m.rtg.map(|r| RtgConfig {
                width: 32,
                layers: 1,
                heads: 2,
                ..r
            }),
            cvae: CvaeConfig {
                latent: 8,
                width: 32,
                heads: 2,
                encoder_layers: 1,
                decoder_layers: 1,
            },
            image_decoder: m.image_decoder.map(|d| ImageDecoderConfig {
                queries: 2,
                width: 32,
                layers: 1,
                heads: 2,
                ..d
            }),
            ..m
        },
        training: TrainingDefaults {
            batch: 8,
            epochs: 1.0,
            max_steps: Some(40),
            lr: 1e-3,
            warmup_epochs: 0.1,
        },
    }
}

/// `paper`: GR-1's sizes (Appendix Table 3) and Table 4's optimiser.
fn paper() -> PresetSpec {
    let base = small();
    let m = base.model;
    PresetSpec {
        model: ModelConfig {
            preset: Preset::Paper,
            backbone: BackboneConfig {
                hidden: 384,
                layers: 12,
                heads: 12,
                ..m.backbone
            },
            // GR-1 resizes both cameras to MAE's 224².
            cameras: sim_cameras([224, 224], [224, 224]),
            // MAE ViT-B/16, frozen.
            vision: VisionConfig {
                width: 768,
                layers: 12,
                heads: 12,
                mlp_ratio: 4,
                frozen: true,
                ..m.vision
            },
            resampler: ResamplerConfig {
                depth: 3,
                head_dim: 128,
                ..m.resampler
            },
            text: TextConfig {
                encoder: TextEncoderKind::Pretrained,
                feature_dim: 512,
                ..m.text
            },
            embodiment: EmbodimentConfig {
                action_arm_dim: 6,
                ..m.embodiment
            },
            rtg: m.rtg.map(|r| RtgConfig { width: 128, ..r }),
            cvae: CvaeConfig {
                latent: 32,
                width: 128,
                encoder_layers: 4,
                decoder_layers: 4,
                ..m.cvae
            },
            image_decoder: m.image_decoder.map(|d| ImageDecoderConfig {
                queries: 9,
                width: 384,
                layers: 2,
                heads: 16,
                ..d
            }),
            ..m
        },
        training: TrainingDefaults {
            batch: 32,
            epochs: 50.0,
            lr: 1e-3,
            ..base.training
        },
    }
}

impl PresetSpec {
    pub fn of(preset: Preset) -> Self {
        match preset {
            Preset::Tiny => tiny(),
            Preset::Small => small(),
            Preset::Paper => paper(),
        }
    }
}

//! Model configuration with named presets: `tiny` (tests), `small` (CPU runs), `paper` (the
//! published sizes: Appendix Table 3 and DESIGN.md §3).

use serde::{Deserialize, Serialize};

/// The GPT backbone and the token layout it runs over.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackboneConfig {
    /// Token width.
    pub hidden: usize,
    pub layers: usize,
    pub heads: usize,
    /// MLP width as a multiple of `hidden` (GPT-2: 4).
    pub mlp_ratio: usize,
    pub dropout: f64,
    /// Timesteps of history u (paper: 10).
    pub history: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub preset: String,
    pub backbone: BackboneConfig,
    /// Cameras (0, 1 or 2); each gives `resampler_latents` patch tokens and a CLS token.
    pub cameras: usize,
    /// Perceiver-resampler latents per camera (GR-1: 9).
    pub resampler_latents: usize,
    /// Whether the [RTG] query exists (ReinboT) or not (GR-1, "w/o ReturnToGo").
    pub rtg_query: bool,
    /// [IMAGE] query tokens per camera (GR-1's MAE-style decoder reads them; inference skips them).
    pub image_queries: usize,
    /// An optional low-dimensional scene-state token per timestep.
    pub scene_token: bool,
}

impl ModelConfig {
    pub fn preset(name: &str) -> Option<Self> {
        let (hidden, layers, heads, history, latents, image_queries) = match name {
            "tiny" => (32, 2, 2, 4, 3, 2),
            "small" => (128, 4, 4, 10, 9, 4),
            "paper" => (384, 12, 12, 10, 9, 9),
            _ => return None,
        };
        Some(Self {
            preset: name.into(),
            backbone: BackboneConfig {
                hidden,
                layers,
                heads,
                mlp_ratio: 4,
                dropout: if name == "tiny" { 0.0 } else { 0.1 },
                history,
            },
            cameras: 2,
            resampler_latents: latents,
            rtg_query: true,
            image_queries,
            scene_token: false,
        })
    }

    pub const PRESETS: [&'static str; 3] = ["tiny", "small", "paper"];

    /// The per-timestep token layout this config implies.
    pub fn layout(&self) -> crate::layout::TokenLayout {
        crate::layout::TokenLayout::gr1(
            self.cameras,
            self.resampler_latents,
            self.scene_token,
            self.rtg_query,
            self.image_queries,
        )
    }
}

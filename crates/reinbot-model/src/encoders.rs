//! The frozen pretrained encoders a model names (`vision.weights`, `text.weights`): their sizes
//! fitted into the config, the ViT's weights into the network, and the sentence features the
//! network's text input takes.

use std::collections::HashMap;
use std::path::Path;

use burn::prelude::*;

use crate::config::{ModelConfig, TextConfig, TextEncoderKind};
use crate::{ClipText, MaeConfig, MaeEncoder, ModelError, ReinboT};

/// The one command that fetches the paper's image encoder (MAE ViT-B/16).
pub const VISION_DOWNLOAD: &str = "huggingface-cli download facebook/vit-mae-base --local-dir DIR";
/// The one command that fetches the paper's text encoder (CLIP ViT-B/32's text tower).
pub const TEXT_DOWNLOAD: &str =
    "huggingface-cli download openai/clip-vit-base-patch32 --local-dir DIR";

/// Sets the ViT's sizes and every camera's size from `vision.weights`' config.json, and
/// `text.feature_dim` from `text.weights`; one line per value that changed, to be printed.
pub fn fit_to_weights(m: &mut ModelConfig) -> Result<Vec<String>, ModelError> {
    let mut changed = Vec::new();
    if let Some(dir) = m.vision.weights.clone() {
        fit_vision(m, &MaeConfig::read(&dir)?, &dir, &mut changed)?;
    }
    if let (TextEncoderKind::Pretrained, Some(dir)) = (m.text.encoder, m.text.weights.clone()) {
        let dim = ClipText::load(&dir, &Device::flex())?.feature_dim();
        if m.text.feature_dim != dim {
            changed.push(format!(
                "text.feature_dim = {dim} (was {}), from {}",
                m.text.feature_dim,
                dir.display()
            ));
            m.text.feature_dim = dim;
        }
    }
    Ok(changed)
}

/// The ViT's sizes and every camera's size from the MAE config `mae` (read from `dir`); a line
/// for each value changed into `changed`.
fn fit_vision(
    m: &mut ModelConfig,
    mae: &MaeConfig,
    dir: &Path,
    changed: &mut Vec<String>,
) -> Result<(), ModelError> {
    let ratio = mae.intermediate_size / mae.hidden_size.max(1);
    if ratio * mae.hidden_size != mae.intermediate_size {
        return Err(ModelError::File {
            path: dir.join("config.json").display().to_string(),
            message: format!(
                "intermediate_size {} is not a multiple of hidden_size {}",
                mae.intermediate_size, mae.hidden_size
            ),
        });
    }
    let v = &mut m.vision;
    for (field, value, to) in [
        ("vision.width", &mut v.width, mae.hidden_size),
        ("vision.layers", &mut v.layers, mae.num_hidden_layers),
        ("vision.heads", &mut v.heads, mae.num_attention_heads),
        ("vision.patch", &mut v.patch, mae.patch_size),
        ("vision.mlp_ratio", &mut v.mlp_ratio, ratio),
    ] {
        if *value != to {
            changed.push(format!(
                "{field} = {to} (was {value}), from {}",
                dir.display()
            ));
            *value = to;
        }
    }
    let side = mae.image_size;
    for cam in m.cameras.iter_mut().filter(|c| c.size != [side, side]) {
        changed.push(format!(
            "camera {} resized to {side}x{side} (was {}x{}), the input size of {}",
            cam.key,
            cam.size[1],
            cam.size[0],
            dir.display()
        ));
        cam.size = [side, side];
    }
    Ok(())
}

/// The error for a model that asks for a pretrained encoder but names no weights: where to get
/// them and how to pass them, or how to run without them. None when nothing is missing.
pub fn missing_weights(m: &ModelConfig) -> Option<ModelError> {
    if m.vision.frozen && m.vision.weights.is_none() {
        return Some(ModelError::Config {
            field: "vision.weights".into(),
            message: format!(
                "the frozen ViT needs pretrained weights: pass --vision-weights DIR, a ViT-MAE \
                 folder as transformers saves it (the paper's: `{VISION_DOWNLOAD}`), or \
                 --random-encoders to freeze a randomly initialised ViT"
            ),
        });
    }
    let text = &m.text;
    if text.encoder == TextEncoderKind::Pretrained
        && text.weights.is_none()
        && text.feature_dim != 384
    {
        return Some(ModelError::Config {
            field: "text.weights".into(),
            message: format!(
                "{}-wide pretrained text features need a CLIP text tower: pass --text-weights DIR \
                 (the paper's: `{TEXT_DOWNLOAD}`), --random-encoders for a fixed random vector \
                 per instruction, or set text.feature_dim = 384 for MiniLM",
                text.feature_dim
            ),
        });
    }
    None
}

/// Puts `vision.weights` (when the config names them) into `net`'s ViT, which then takes
/// frames in [0, 1] as every reinbot ViT does. The sizes must be the fitted ones.
pub fn load_vision_weights(net: &mut ReinboT, device: &Device) -> Result<(), ModelError> {
    let cfg = net.config().clone();
    let Some(dir) = &cfg.vision.weights else {
        return Ok(());
    };
    if !cfg.vision.frozen {
        return Err(ModelError::Config {
            field: "vision.frozen".into(),
            message: "pretrained vision weights are used frozen: set it to true".into(),
        });
    }
    let mae = MaeEncoder::load(dir, device)?;
    let mut fitted = cfg.clone();
    fit_vision(&mut fitted, &mae.config, dir, &mut Vec::new())?;
    if fitted.vision != cfg.vision || fitted.cameras != cfg.cameras {
        return Err(ModelError::Config {
            field: "vision".into(),
            message: format!(
                "the sizes differ from {}'s config.json: fit the config to the weights first",
                dir.display()
            ),
        });
    }
    net.vision.vit = mae.into_unit_vit(cfg.cameras.len());
    Ok(())
}

/// The features of each of `instructions` as the model's text encoder gives them: CLIP's
/// projected EOS state (`text.weights`), MiniLM's mean-pooled state, or a fixed random vector.
pub fn sentence_features(
    cfg: &TextConfig,
    instructions: &[String],
) -> Result<HashMap<String, Vec<f32>>, ModelError> {
    match (cfg.encoder, &cfg.weights) {
        (TextEncoderKind::Learned, _) => Err(ModelError::Config {
            field: "text.encoder".into(),
            message: "the learned encoder takes word ids, not sentence features".into(),
        }),
        (TextEncoderKind::Random, _) => Ok(instructions
            .iter()
            .map(|s| (s.clone(), random_features(s, cfg.feature_dim)))
            .collect()),
        (TextEncoderKind::Pretrained, None) => {
            crate::minilm::sentence_features(instructions, cfg.feature_dim)
        }
        (TextEncoderKind::Pretrained, Some(dir)) => {
            if !dir.is_dir() {
                return Err(ModelError::Config {
                    field: "text.weights".into(),
                    message: format!(
                        "the model reads its text encoder from {}, which is not there: put the \
                         CLIP folder back or set the field in the model's config.json",
                        dir.display()
                    ),
                });
            }
            let clip = ClipText::load(dir, &Device::flex())?;
            if clip.feature_dim() != cfg.feature_dim {
                return Err(ModelError::Config {
                    field: "text.feature_dim".into(),
                    message: format!(
                        "{}, but {} gives {}-wide features",
                        cfg.feature_dim,
                        dir.display(),
                        clip.feature_dim()
                    ),
                });
            }
            instructions
                .iter()
                .map(|s| {
                    let e = clip.encode(s)?.embedding.into_data();
                    let v = e
                        .try_to_vec::<f32>()
                        .map_err(|e| ModelError::Input(format!("{e:?}")))?;
                    Ok((s.clone(), v))
                })
                .collect()
        }
    }
}

/// A unit-variance vector that depends on the sentence alone (FNV-1a of its bytes, then
/// SplitMix64 per element), so training and every later run agree on it.
fn random_features(sentence: &str, dim: usize) -> Vec<f32> {
    let seed = sentence.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    });
    (0..dim as u64)
        .map(|i| {
            let u = crate::random::mix(seed.wrapping_add(i.wrapping_mul(0x9e37_79b9_7f4a_7c15)));
            // Uniform on [-√3, √3]: mean 0, variance 1.
            ((u >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * 3f32.sqrt()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_features_tell_sentences_apart_and_repeat() {
        let a = random_features("open the drawer", 64);
        assert_eq!(a, random_features("open the drawer", 64));
        let b = random_features("close the drawer", 64);
        let dot: f32 = a.iter().zip(&b).map(|(x, y)| x * y).sum::<f32>() / 64.0;
        let var: f32 = a.iter().map(|x| x * x).sum::<f32>() / 64.0;
        assert!(dot.abs() < 0.4 && (var - 1.0).abs() < 0.4, "{dot} {var}");
    }

    #[test]
    fn the_paper_preset_without_weights_says_where_to_get_them() {
        let mut m = crate::PresetSpec::of(crate::Preset::Paper).model;
        let e = missing_weights(&m).unwrap().to_string();
        assert!(
            e.contains("--vision-weights") && e.contains("facebook/vit-mae-base"),
            "{e}"
        );
        m.vision.weights = Some("mae".into());
        let e = missing_weights(&m).unwrap().to_string();
        assert!(
            e.contains("--text-weights") && e.contains("openai/clip-vit-base-patch32"),
            "{e}"
        );
        m.text.encoder = TextEncoderKind::Random;
        assert!(missing_weights(&m).is_none());
    }
}

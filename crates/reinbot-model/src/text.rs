//! The language token. Either a learned encoder over hashed words (needs no download; default)
//! or a projection of features from a frozen pretrained sentence encoder (MiniLM, see
//! [`crate::minilm`]), computed once per distinct instruction and cached by the caller.

use burn::nn::{Embedding, EmbeddingConfig, Linear, LinearConfig};
use burn::prelude::*;

use crate::config::{TextConfig, TextEncoderKind};

/// Padding id of the learned encoder.
pub const PAD: i64 = 0;
/// Start token: every instruction begins with it, so an empty instruction (play data) still
/// has one token to pool.
pub const START: i64 = 1;

/// What the language side of a batch carries.
#[derive(Debug, Clone)]
pub enum LanguageInput {
    /// Word ids [batch, words] from [`hash_words`] (PAD after the end).
    Words(Tensor<2, Int>),
    /// Pretrained sentence features [batch, feature_dim].
    Features(Tensor<2>),
}

/// FNV-1a: a hash that is the same on every platform and run, so ids need no vocabulary file.
fn fnv1a(word: &str) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in word.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// Lower-cased words (letters and digits) hashed into `vocab - 2` buckets, after START, padded
/// with PAD to `max_words + 1`.
pub fn hash_words(instruction: &str, cfg: &TextConfig) -> Vec<i64> {
    let buckets = (cfg.vocab.max(3) - 2) as u64;
    let mut ids = vec![START];
    for word in instruction
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .take(cfg.max_words)
    {
        ids.push(2 + (fnv1a(&word.to_lowercase()) % buckets) as i64);
    }
    ids.resize(cfg.max_words + 1, PAD);
    ids
}

/// Instructions → `LanguageInput::Words` for a batch.
pub fn words_batch(instructions: &[&str], cfg: &TextConfig, device: &Device) -> LanguageInput {
    let len = cfg.max_words + 1;
    let ids: Vec<i64> = instructions
        .iter()
        .flat_map(|s| hash_words(s, cfg))
        .collect();
    LanguageInput::Words(Tensor::from_data(
        TensorData::new(ids, [instructions.len(), len]),
        device,
    ))
}

#[derive(Module, Debug)]
pub struct TextEncoder {
    /// Learned: hashed-word embeddings, mean-pooled over the non-padding words.
    words: Option<Embedding>,
    /// Learned width or pretrained feature width → backbone width.
    project: Linear,
}

impl TextEncoder {
    pub fn new(cfg: &TextConfig, hidden: usize, device: &Device) -> Self {
        match cfg.encoder {
            TextEncoderKind::Learned => Self {
                words: Some(EmbeddingConfig::new(cfg.vocab, hidden).init(device)),
                project: LinearConfig::new(hidden, hidden).init(device),
            },
            TextEncoderKind::Pretrained | TextEncoderKind::Random => Self {
                words: None,
                project: LinearConfig::new(cfg.feature_dim, hidden).init(device),
            },
        }
    }

    /// → [batch, hidden]. Errors (as a panic-free `Err`) when the input kind does not match the
    /// configured encoder.
    pub fn forward(&self, input: &LanguageInput) -> Result<Tensor<2>, crate::ModelError> {
        match (input, &self.words) {
            (LanguageInput::Words(ids), Some(embedding)) => {
                let [b, l] = ids.dims();
                let keep = ids.clone().not_equal_elem(PAD).float().reshape([b, l, 1]);
                let e = embedding.forward(ids.clone()) * keep.clone(); // [b, l, h]
                let pooled = e.sum_dim(1) / keep.sum_dim(1).clamp_min(1.0);
                let h = pooled.dims()[2];
                Ok(self.project.forward(pooled.reshape([b, h])))
            }
            (LanguageInput::Features(f), None) => Ok(self.project.forward(f.clone())),
            (LanguageInput::Words(_), None) => Err(crate::ModelError::Input(
                "the model expects pretrained text features (text.encoder = \"pretrained\"), got word ids".into(),
            )),
            (LanguageInput::Features(_), Some(_)) => Err(crate::ModelError::Input(
                "the model expects word ids (text.encoder = \"learned\"), got pretrained features".into(),
            )),
        }
    }
}

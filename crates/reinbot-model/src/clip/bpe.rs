//! CLIP's tokenizer as `transformers`' `CLIPTokenizer` runs it: NFC, runs of whitespace to one
//! space, lower case; split by CLIP's pattern; each piece's UTF-8 bytes as GPT-2's printable
//! characters, the last marked `</w>`; byte-pair merges by rank; `<|startoftext|>` … `<|endoftext|>`.

use std::collections::HashMap;
use std::path::Path;

use regex::Regex;
use unicode_normalization::UnicodeNormalization;

use crate::ModelError;
use crate::hf_weights::file_error;

pub const START: &str = "<|startoftext|>";
pub const END: &str = "<|endoftext|>";
const WORD_END: &str = "</w>";
/// CLIP's pre-tokenizer pattern (`tokenization_clip.py`).
const PATTERN: &str =
    r"<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+";

pub struct ClipTokenizer {
    vocab: HashMap<String, u32>,
    ranks: HashMap<(String, String), usize>,
    byte_chars: [char; 256],
    pieces: Regex,
    spaces: Regex,
    pub start: u32,
    pub end: u32,
}

/// GPT-2's map from bytes to printable characters: printable Latin-1 bytes stand for
/// themselves, the rest for code points from 256 on.
fn byte_chars() -> [char; 256] {
    let printable = |b: u32| (33..=126).contains(&b) || (161..=172).contains(&b) || b >= 174;
    let mut out = ['\0'; 256];
    let mut next = 256;
    for b in 0..256u32 {
        out[b as usize] = if printable(b) {
            char::from_u32(b).expect("Latin-1")
        } else {
            next += 1;
            char::from_u32(next - 1).expect("below the surrogates")
        };
    }
    out
}

impl ClipTokenizer {
    /// `vocab.json` (token → id) and `merges.txt` (one `a b` pair per line, by rank, after an
    /// optional `#version` line) from `dir`.
    pub fn load(dir: &Path) -> Result<Self, ModelError> {
        let vocab_path = dir.join("vocab.json");
        let text = std::fs::read_to_string(&vocab_path).map_err(|e| file_error(&vocab_path, e))?;
        let vocab: HashMap<String, u32> =
            serde_json::from_str(&text).map_err(|e| file_error(&vocab_path, e))?;
        let merges_path = dir.join("merges.txt");
        let text =
            std::fs::read_to_string(&merges_path).map_err(|e| file_error(&merges_path, e))?;
        let mut ranks = HashMap::new();
        for (n, line) in text.lines().enumerate() {
            if line.starts_with("#version") || line.trim().is_empty() {
                continue;
            }
            let (a, b) = line.split_once(' ').ok_or_else(|| {
                file_error(&merges_path, format!("line {}: expected `A B`", n + 1))
            })?;
            ranks.insert((a.to_string(), b.to_string()), ranks.len());
        }
        let id = |token: &str| {
            vocab.get(token).copied().ok_or_else(|| {
                file_error(
                    &vocab_path,
                    format!("the special token `{token}` is missing"),
                )
            })
        };
        Ok(Self {
            start: id(START)?,
            end: id(END)?,
            vocab,
            ranks,
            byte_chars: byte_chars(),
            pieces: Regex::new(PATTERN).expect("CLIP's pattern"),
            spaces: Regex::new(r"\s+").expect("whitespace pattern"),
        })
    }

    /// `<|startoftext|>`, the sentence's tokens, `<|endoftext|>`.
    pub fn encode(&self, text: &str) -> Result<Vec<u32>, ModelError> {
        let normal: String = text.nfc().collect();
        let normal = self.spaces.replace_all(&normal, " ").to_lowercase();
        let mut ids = vec![self.start];
        for piece in self.pieces.find_iter(&normal).map(|m| m.as_str()) {
            if piece == START || piece == END {
                ids.push(if piece == START { self.start } else { self.end });
                continue;
            }
            for symbol in self.merge(piece) {
                let id = self.vocab.get(&symbol).ok_or_else(|| {
                    ModelError::Input(format!(
                        "`{symbol}` (of `{piece}`) is not in the vocabulary"
                    ))
                })?;
                ids.push(*id);
            }
        }
        ids.push(self.end);
        Ok(ids)
    }

    /// The piece's symbols after every merge, lowest rank first.
    fn merge(&self, piece: &str) -> Vec<String> {
        let mut symbols: Vec<String> = piece
            .bytes()
            .map(|b| self.byte_chars[b as usize].to_string())
            .collect();
        if let Some(last) = symbols.last_mut() {
            last.push_str(WORD_END);
        }
        loop {
            let best = symbols
                .windows(2)
                .enumerate()
                .filter_map(|(i, w)| {
                    let rank = self.ranks.get(&(w[0].clone(), w[1].clone()))?;
                    Some((*rank, i))
                })
                .min();
            let Some((_, i)) = best else {
                return symbols;
            };
            let right = symbols.remove(i + 1);
            symbols[i].push_str(&right);
        }
    }
}

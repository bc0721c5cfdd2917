//! Training windows: (episode, t) → the last `history` frames (masked before the episode
//! starts), for each of them the next `chunk` actions (masked past the episode's end) and the
//! frame `future` steps ahead (GR-1's layout: every history step is supervised).
//!
//! Episodes are read from the dataset on demand and kept in an LRU cache bounded by a byte
//! budget, so a dataset larger than memory is never loaded whole.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

use crate::DataError;
use crate::episode::{Column, Episode};
use crate::lerobot::LeRobotDataset;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct WindowSpec {
    /// Frames of history, the newest at `t` (paper: 10).
    pub history: usize,
    /// Actions predicted per step (paper: 5).
    pub chunk: usize,
    /// How far ahead the predicted frame is (GR-1: 3).
    pub future: usize,
}

impl Default for WindowSpec {
    fn default() -> Self {
        Self {
            history: 10,
            chunk: 5,
            future: 3,
        }
    }
}

/// One training example, as indices into its (shared) episode.
#[derive(Debug, Clone)]
pub struct Window {
    pub episode: Arc<Episode>,
    pub episode_index: usize,
    pub t: usize,
    /// Frame index of each history slot, oldest first; `None` before the episode starts.
    pub history: Vec<Option<usize>>,
    pub spec: WindowSpec,
}

impl Window {
    pub fn new(episode: Arc<Episode>, episode_index: usize, t: usize, spec: WindowSpec) -> Self {
        let history = (0..spec.history)
            .map(|j| (t + j + 1).checked_sub(spec.history))
            .collect();
        Self {
            episode,
            episode_index,
            t,
            history,
            spec,
        }
    }

    /// `history × dim` values of a per-step column (zeros where masked) and the mask.
    pub fn column(&self, key: &str) -> Option<(Vec<f32>, Vec<bool>)> {
        let col = self.episode.columns.get(key)?;
        let dim = col.dim();
        let mut out = Vec::with_capacity(self.spec.history * dim);
        for slot in &self.history {
            match slot {
                Some(i) => out.extend(col.row(*i)),
                None => out.extend(std::iter::repeat_n(0.0, dim)),
            }
        }
        Some((out, self.history.iter().map(Option::is_some).collect()))
    }

    /// For every history slot, the next `chunk` rows of `key` (usually `action`):
    /// `history × chunk × dim` values and a `history × chunk` mask.
    pub fn chunks(&self, key: &str) -> Option<(Vec<f32>, Vec<bool>)> {
        let col = self.episode.columns.get(key)?;
        let (dim, len) = (col.dim(), col.len());
        let mut out = Vec::with_capacity(self.spec.history * self.spec.chunk * dim);
        let mut mask = Vec::with_capacity(self.spec.history * self.spec.chunk);
        for slot in &self.history {
            for i in 0..self.spec.chunk {
                match slot.map(|s| s + i).filter(|j| *j < len) {
                    Some(j) => {
                        out.extend(col.row(j));
                        mask.push(true);
                    }
                    None => {
                        out.extend(std::iter::repeat_n(0.0, dim));
                        mask.push(false);
                    }
                }
            }
        }
        Some((out, mask))
    }

    /// Frame index of each history slot's camera image.
    pub fn frames(&self) -> &[Option<usize>] {
        &self.history
    }

    /// Frame index `future` steps after each history slot (`None` past the end or before the
    /// start).
    pub fn future_frames(&self) -> Vec<Option<usize>> {
        let len = self.episode.len();
        self.history
            .iter()
            .map(|s| s.map(|i| i + self.spec.future).filter(|j| *j < len))
            .collect()
    }
}

/// A rough size of a decoded episode in memory.
fn episode_bytes(ep: &Episode) -> usize {
    let cols: usize = ep
        .columns
        .values()
        .map(|c| match c {
            Column::F32 { values, .. } => values.len() * 4,
            Column::Bool(v) => v.len(),
            Column::I64(v) => v.len() * 8,
        })
        .sum();
    let imgs: usize = ep
        .images
        .values()
        .flat_map(|v| v.iter().map(|i| i.data.len()))
        .sum();
    cols + imgs + 256
}

/// Serves windows of a dataset through an episode cache bounded by `budget_bytes`.
pub struct WindowLoader {
    dataset: LeRobotDataset,
    spec: WindowSpec,
    budget_bytes: usize,
    cache: Mutex<Cache>,
    index: Vec<(usize, usize)>,
    /// Features never read (e.g. cameras the network does not use).
    skipped: BTreeSet<String>,
}

#[derive(Default)]
struct Cache {
    episodes: BTreeMap<usize, Arc<Episode>>,
    order: VecDeque<usize>,
    bytes: usize,
    reads: usize,
}

impl WindowLoader {
    /// All windows of the episodes `keep` accepts (by position), e.g. annotated ones only.
    pub fn new(
        dataset: LeRobotDataset,
        spec: WindowSpec,
        budget_bytes: usize,
        keep: impl Fn(usize) -> bool,
    ) -> Self {
        let index = dataset
            .episodes()
            .iter()
            .enumerate()
            .filter(|(i, _)| keep(*i))
            .flat_map(|(i, e)| (0..e.length).map(move |t| (i, t)))
            .collect();
        Self {
            dataset,
            spec,
            budget_bytes,
            cache: Mutex::new(Cache::default()),
            index,
            skipped: BTreeSet::new(),
        }
    }

    /// The same loader, reading episodes without these features: they are neither read from
    /// disk nor decoded nor cached.
    pub fn skipping(mut self, features: impl IntoIterator<Item = String>) -> Self {
        self.skipped.extend(features);
        self
    }

    pub fn dataset(&self) -> &LeRobotDataset {
        &self.dataset
    }
    pub fn spec(&self) -> WindowSpec {
        self.spec
    }
    /// Number of windows.
    pub fn len(&self) -> usize {
        self.index.len()
    }
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }
    /// (episode, t) of window `i`.
    pub fn position(&self, i: usize) -> (usize, usize) {
        self.index[i]
    }
    /// Episode reads from disk so far (a cache miss each).
    pub fn disk_reads(&self) -> usize {
        self.cache.lock().expect("cache lock").reads
    }
    /// Bytes of decoded episodes held now.
    pub fn cached_bytes(&self) -> usize {
        self.cache.lock().expect("cache lock").bytes
    }

    pub fn episode(&self, e: usize) -> Result<Arc<Episode>, DataError> {
        {
            let mut c = self.cache.lock().expect("cache lock");
            if let Some(ep) = c.episodes.get(&e).cloned() {
                c.order.retain(|x| *x != e);
                c.order.push_back(e);
                return Ok(ep);
            }
        }
        let ep = Arc::new(
            self.dataset
                .read_episode_features(e, &|k| !self.skipped.contains(k))?,
        );
        let size = episode_bytes(&ep);
        let mut c = self.cache.lock().expect("cache lock");
        c.reads += 1;
        if size <= self.budget_bytes && !c.episodes.contains_key(&e) {
            while c.bytes + size > self.budget_bytes {
                let Some(old) = c.order.pop_front() else {
                    break;
                };
                if let Some(o) = c.episodes.remove(&old) {
                    c.bytes -= episode_bytes(&o);
                }
            }
            c.bytes += size;
            c.episodes.insert(e, ep.clone());
            c.order.push_back(e);
        }
        Ok(ep)
    }

    /// Window `i`.
    pub fn window(&self, i: usize) -> Result<Window, DataError> {
        let (e, t) = *self.index.get(i).ok_or_else(|| {
            DataError::Invalid(format!(
                "window {i} out of range ({} windows)",
                self.index.len()
            ))
        })?;
        Ok(Window::new(self.episode(e)?, e, t, self.spec))
    }
}

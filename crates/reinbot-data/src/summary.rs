//! `reinbot dataset info`: what a dataset holds.

use std::collections::BTreeMap;

use reinbot_core::{SceneName, Source};
use serde::Serialize;

use crate::DataError;
use crate::lerobot::LeRobotDataset;

#[derive(Debug, Clone, Serialize)]
pub struct DatasetSummary {
    pub episodes: usize,
    pub frames: usize,
    pub fps: u32,
    /// Instruction → number of episodes ("" is unlabeled play).
    pub tasks: BTreeMap<String, usize>,
    /// Source (expert, noisy, failed, play, imported) → number of episodes.
    pub sources: BTreeMap<String, usize>,
    /// Source → number of its episodes with an instruction (what fine-tuning trains on).
    pub annotated: BTreeMap<String, usize>,
    /// Fraction of episodes that succeeded; None where the data do not record success.
    pub success_rate: Option<f64>,
    /// Episodes, frames, annotated episodes and successes of each source in each scene.
    pub parts: Vec<PartSummary>,
    /// Feature → dtype and shape.
    pub features: BTreeMap<String, String>,
}

/// One source's episodes in one scene.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PartSummary {
    pub source: Source,
    pub scene: SceneName,
    pub episodes: usize,
    pub frames: usize,
    /// Of them, with an instruction.
    pub annotated: usize,
    pub success_rate: Option<f64>,
}

pub fn summarise(ds: &LeRobotDataset) -> Result<DatasetSummary, DataError> {
    let mut tasks = BTreeMap::new();
    let mut sources = BTreeMap::new();
    for e in ds.episodes() {
        *tasks
            .entry(e.tasks.first().cloned().unwrap_or_default())
            .or_insert(0) += 1;
    }
    let mut annotated = BTreeMap::new();
    let flags = ds.success_flags()?;
    // (source, scene) -> episodes, frames, annotated, successes
    let mut parts: BTreeMap<(Source, SceneName), [usize; 4]> = BTreeMap::new();
    for (i, e) in ds.episodes().iter().enumerate() {
        let meta = ds.episode_meta(i);
        let source = meta.source.name().to_string();
        *sources.entry(source.clone()).or_insert(0) += 1;
        let labelled = e.tasks.first().is_some_and(|t| !t.is_empty());
        *annotated.entry(source).or_insert(0) += labelled as usize;
        let part = parts.entry((meta.source, meta.scene)).or_default();
        part[0] += 1;
        part[1] += e.length;
        part[2] += labelled as usize;
        part[3] += flags
            .as_ref()
            .is_some_and(|f| f.get(i).copied().unwrap_or(false)) as usize;
    }
    let parts = parts
        .into_iter()
        .map(
            |((source, scene), [episodes, frames, annotated, successes])| PartSummary {
                source,
                scene,
                episodes,
                frames,
                annotated,
                success_rate: flags
                    .is_some()
                    .then(|| successes as f64 / episodes.max(1) as f64),
            },
        )
        .collect();
    let features = ds
        .features()
        .iter()
        .map(|(k, f)| (k.clone(), format!("{}{:?}", f.dtype, f.shape)))
        .collect();
    Ok(DatasetSummary {
        episodes: ds.num_episodes(),
        frames: ds.num_frames(),
        fps: ds.fps(),
        tasks,
        sources,
        annotated,
        success_rate: flags
            .as_ref()
            .map(|f| f.iter().filter(|s| **s).count() as f64 / f.len().max(1) as f64),
        parts,
        features,
    })
}

//! `reinbot dataset info`: what a dataset holds.

use std::collections::BTreeMap;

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
    /// Fraction of episodes that succeeded.
    pub success_rate: f64,
    /// Feature → dtype and shape.
    pub features: BTreeMap<String, String>,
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
    for (i, e) in ds.episodes().iter().enumerate() {
        let source = ds.episode_meta(i).source.name().to_string();
        *sources.entry(source.clone()).or_insert(0) += 1;
        let labelled = e.tasks.first().is_some_and(|t| !t.is_empty());
        *annotated.entry(source).or_insert(0) += labelled as usize;
    }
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
        success_rate: flags.iter().filter(|s| **s).count() as f64 / flags.len().max(1) as f64,
        features,
    })
}

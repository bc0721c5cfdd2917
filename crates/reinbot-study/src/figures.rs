//! The study's figures: the RTG each policy predicted during evaluation against the dataset's
//! (the paper's Fig. 5).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use reinbot_core::RewardMode;
use reinbot_core::plot::histogram_figure;
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_eval::EvalResults;

use crate::{Row, StudyError};

/// The dataset's total RTG of every step under each reward mode, read once per mode (reading
/// the episodes decodes their camera frames too, so the study's rows share one pass).
pub(crate) struct DatasetReturns {
    data: PathBuf,
    by_mode: HashMap<RewardMode, Vec<f64>>,
}

impl DatasetReturns {
    pub(crate) fn new(data: &Path) -> Self {
        Self {
            data: data.to_path_buf(),
            by_mode: HashMap::new(),
        }
    }

    fn of(&mut self, mode: RewardMode) -> Result<&[f64], StudyError> {
        if !self.by_mode.contains_key(&mode) {
            let ds = LeRobotDataset::open(&self.data)?;
            let mut rtg = Vec::new();
            for e in 0..ds.episodes().len() {
                let ep = ds.read_episode(e)?;
                if let Some((d, v)) = ep.f32(mode.rtg_column()) {
                    rtg.extend(v.chunks(d).map(|row| row[0] as f64));
                }
            }
            self.by_mode.insert(mode, rtg);
        }
        Ok(&self.by_mode[&mode])
    }

    /// One histogram: the dataset's total RTG under `mode` and each policy's prediction.
    pub(crate) fn figure(
        &mut self,
        mode: RewardMode,
        title: &str,
        results: &[&EvalResults],
        out: &Path,
    ) -> Result<(), StudyError> {
        let mut groups = vec![("dataset".to_string(), self.of(mode)?.to_vec())];
        for r in results {
            let name = if results.len() == 1 {
                "predicted".to_string()
            } else {
                r.policy.clone()
            };
            groups.push((name, r.predicted_rtg.iter().map(|x| *x as f64).collect()));
        }
        let img = histogram_figure(title, "return-to-go (total)", "steps", &groups, 40);
        reinbot_core::image::write_png(out, &img)?;
        Ok(())
    }

    /// The dense-return rows together, one colour each (Fig. 5 when they differ in m), when
    /// there are at least two.
    pub(crate) fn dense_rows_figure(
        &mut self,
        rows: &[Row],
        results: &[(String, EvalResults)],
        out: &Path,
    ) -> Result<(), StudyError> {
        let dense: Vec<&EvalResults> = rows
            .iter()
            .zip(results)
            .filter(|(row, (_, r))| {
                row.reward_mode() == RewardMode::DenseFull && !r.predicted_rtg.is_empty()
            })
            .map(|(_, (_, r))| r)
            .collect();
        if dense.len() < 2 {
            return Ok(());
        }
        let title = "predicted RTG during evaluation vs the dataset's RTG (dense, full)";
        self.figure(
            RewardMode::DenseFull,
            title,
            &dense,
            &out.join("rtg_predicted_vs_data.png"),
        )
    }
}

//! The study's figures: the RTG each policy predicted during evaluation against the dataset's
//! (the paper's Fig. 5).

use std::path::Path;

use reinbot_core::RewardMode;
use reinbot_core::plot::histogram_figure;
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_eval::EvalResults;

use crate::{Row, StudyError};

/// One histogram: the dataset's total RTG under `reward_mode` and each policy's prediction.
pub(crate) fn rtg_figure(
    data: &Path,
    reward_mode: RewardMode,
    title: &str,
    results: &[&EvalResults],
    out: &Path,
) -> Result<(), StudyError> {
    let key = reward_mode.rtg_column();
    let ds = LeRobotDataset::open(data)?;
    let mut data_rtg = Vec::new();
    for e in 0..ds.episodes().len() {
        let ep = ds.read_episode(e)?;
        if let Some((d, v)) = ep.f32(key) {
            data_rtg.extend(v.chunks(d).map(|row| row[0] as f64));
        }
    }
    let mut groups = vec![("dataset".to_string(), data_rtg)];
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
    data: &Path,
    rows: &[Row],
    results: &[(String, EvalResults)],
    out: &Path,
) -> Result<(), StudyError> {
    let dense: Vec<&EvalResults> = rows
        .iter()
        .zip(results)
        .filter(|(row, (_, r))| {
            row.reward_mode == RewardMode::DenseFull && !r.predicted_rtg.is_empty()
        })
        .map(|(_, (_, r))| r)
        .collect();
    if dense.len() < 2 {
        return Ok(());
    }
    let title = "predicted RTG during evaluation vs the dataset's RTG (dense, full)";
    rtg_figure(
        data,
        RewardMode::DenseFull,
        title,
        &dense,
        &out.join("rtg_predicted_vs_data.png"),
    )
}

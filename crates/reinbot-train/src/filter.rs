//! Filtered imitation by return (`data.top_fraction`): the episodes whose return at t = 0 is
//! in the top fraction of their task's, the baseline a practitioner tries first on mixed data.

use std::collections::BTreeMap;

use reinbot_data::lerobot::LeRobotDataset;

use crate::TrainError;
use crate::config::TrainConfig;
use crate::targets::episode_rtg;

/// The episodes of `candidates` (dataset positions) that a top `fraction` keeps
/// (`data.top_fraction`): per task ([`task_of`]), the ⌈k·n⌉ with the highest total
/// return-to-go at the first frame under `cfg.reward_mode`. What was kept is logged.
pub fn top_by_return(
    ds: &LeRobotDataset,
    candidates: &[usize],
    cfg: &TrainConfig,
    fraction: f64,
) -> Result<Vec<usize>, TrainError> {
    let key = cfg.reward_mode.rtg_column();
    let mut scored = Vec::with_capacity(candidates.len());
    for &i in candidates {
        let ep = ds
            .read_episode_features(i, &|k| k == key)
            .map_err(|e| TrainError::Data(format!("{}: {e}", cfg.data.dataset.display())))?;
        let rtg = episode_rtg(&ep, cfg.reward_mode, cfg.components).map_err(|e| {
            TrainError::Data(format!(
                "{}: data.top_fraction ranks episodes by their return: {e}",
                cfg.data.dataset.display()
            ))
        })?;
        let start = rtg.first().copied().unwrap_or(f32::NEG_INFINITY);
        let task = task_of(ds, i);
        scored.push((task, i, start));
    }
    let kept = keep_top(&scored, fraction);
    tracing::info!(
        "filtered imitation: {} of {} episodes, the top {:.0}% of each task's by `{key}` at t = 0 \
         ({} groups)",
        kept.len(),
        candidates.len(),
        100.0 * fraction,
        scored
            .iter()
            .map(|s| &s.0)
            .collect::<std::collections::BTreeSet<_>>()
            .len()
    );
    Ok(kept)
}

/// The task an episode is ranked within: the simulator's task id where the data has one (its
/// instructions are paraphrases), else the instruction; unannotated episodes share "".
pub fn task_of(ds: &LeRobotDataset, i: usize) -> String {
    let sim = ds.episode_meta(i).sim_task;
    if sim.is_empty() {
        ds.episodes()[i].tasks.first().cloned().unwrap_or_default()
    } else {
        sim
    }
}

/// Of (group, episode, score) rows, the episodes ranked in the top ⌈fraction·n⌉ of their group
/// (ties broken by episode position), in position order.
fn keep_top(scored: &[(String, usize, f32)], fraction: f64) -> Vec<usize> {
    let mut groups: BTreeMap<&str, Vec<(usize, f32)>> = BTreeMap::new();
    for (task, i, score) in scored {
        groups.entry(task).or_default().push((*i, *score));
    }
    let mut kept: Vec<usize> = groups
        .into_values()
        .flat_map(|mut rows| {
            rows.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            let n = ((fraction * rows.len() as f64).ceil() as usize).clamp(1, rows.len());
            rows.truncate(n);
            rows.into_iter().map(|r| r.0)
        })
        .collect();
    kept.sort_unstable();
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_top_fraction_is_taken_within_each_task_and_rounds_up() {
        let row = |task: &str, i: usize, score: f32| (task.to_string(), i, score);
        let scored = [
            row("open", 0, 1.0),
            row("open", 1, 5.0),
            row("open", 2, 3.0),
            row("open", 3, 4.0),
            row("close", 4, -2.0),
            row("close", 5, -1.0),
            row("", 6, 0.0),
        ];
        // A quarter of four is one; of two, one; of one, one.
        assert_eq!(keep_top(&scored, 0.25), [1, 5, 6]);
        // Half of four is two: the 5.0 and the 4.0.
        assert_eq!(keep_top(&scored, 0.5), [1, 3, 5, 6]);
        assert_eq!(keep_top(&scored, 1.0), [0, 1, 2, 3, 4, 5, 6]);
        // Ties go to the earlier episode.
        let tied = [row("t", 0, 1.0), row("t", 1, 1.0), row("t", 2, 0.0)];
        assert_eq!(keep_top(&tied, 0.3), [0]);
    }
}

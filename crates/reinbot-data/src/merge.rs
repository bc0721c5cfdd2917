//! `reinbot dataset merge`: several datasets as one, e.g. annotated demos collected from a
//! recipe and the rollouts of a policy. Episodes keep their order (the inputs' in turn), their
//! instructions and their reinbot metadata; the writer rebuilds the indices, the task table
//! and the statistics.

use std::path::{Path, PathBuf};

use crate::DataError;
use crate::lerobot::{DatasetWriter, LeRobotDataset, WriteSummary, WriterOptions};

/// Writes every episode of `inputs`, in order, to a new dataset at `out` (atomically). The
/// inputs must share their frame rate; `tick(done, total)` reports episodes.
pub fn merge(
    inputs: &[PathBuf],
    out: &Path,
    overwrite: bool,
    tick: &dyn Fn(usize, usize),
) -> Result<WriteSummary, DataError> {
    let Some(first) = inputs.first() else {
        return Err(DataError::Invalid(
            "merge needs at least one dataset".into(),
        ));
    };
    let datasets: Vec<LeRobotDataset> = inputs
        .iter()
        .map(|p| LeRobotDataset::open(p))
        .collect::<Result<_, _>>()?;
    let fps = datasets[0].fps();
    if let Some((path, ds)) = inputs.iter().zip(&datasets).find(|(_, d)| d.fps() != fps) {
        return Err(DataError::Invalid(format!(
            "{}: meta/info.json field `fps` is {}, expected {fps} as in {}",
            path.display(),
            ds.fps(),
            first.display()
        )));
    }
    if let Some(path) = inputs.iter().find(|p| same_file(p, out)) {
        return Err(DataError::Invalid(format!(
            "{}: cannot merge a dataset into itself",
            path.display()
        )));
    }
    let total: usize = datasets.iter().map(|d| d.num_episodes()).sum();
    let mut writer = DatasetWriter::create(out, WriterOptions::like(&datasets[0], overwrite))?;
    let mut done = 0;
    for ds in &datasets {
        for i in 0..ds.num_episodes() {
            writer.add(&ds.read_episode(i)?)?;
            done += 1;
            tick(done, total);
        }
    }
    writer.finish()
}

/// Whether two paths name the same existing file or directory.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

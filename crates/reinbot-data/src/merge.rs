//! `reinbot dataset merge`: several datasets as one, e.g. annotated demos collected from a
//! recipe and the rollouts of a policy. Episodes keep their order (the inputs' in turn), their
//! instructions and their reinbot metadata; the writer rebuilds the indices, the task table
//! and the statistics. `reinbot dataset convert`: one dataset with its cameras stored the
//! other way (PNG frames or MP4 video).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::DataError;
use crate::lerobot::{DatasetWriter, LeRobotDataset, WriteSummary, WriterOptions};
use crate::video::VideoOptions;

/// Writes every episode of `inputs`, in order, to a new dataset at `out` (atomically). The
/// inputs must share their frame rate; `tick(done, total)` reports episodes. Cameras are stored
/// as the first input stores them; video files in that codec are linked, not encoded again.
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
    // An input without episodes (say an empty shard) records no columns to compare.
    let mut filled = inputs
        .iter()
        .zip(&datasets)
        .filter(|(_, d)| d.num_episodes() > 0);
    if let Some((reference_path, reference)) = filled.next() {
        for (path, ds) in filled {
            check_same_columns(reference_path, reference, path, ds)?;
        }
    }
    let total: usize = datasets.iter().map(|d| d.num_episodes()).sum();
    let mut writer = DatasetWriter::create(out, WriterOptions::like(&datasets[0], overwrite)?)?;
    let mut done = 0;
    for ds in &datasets {
        for i in 0..ds.num_episodes() {
            writer.add_from(&ds.read_episode(i)?, ds, i)?;
            done += 1;
            tick(done, total);
        }
    }
    writer.finish()
}

/// Refuses, before anything is written, an input whose columns (names and shapes) differ from
/// those of the first input with episodes: every episode of a dataset has the same columns, so
/// the writer would otherwise stop at the first such episode after copying all before it.
fn check_same_columns(
    reference_path: &Path,
    reference: &LeRobotDataset,
    path: &Path,
    ds: &LeRobotDataset,
) -> Result<(), DataError> {
    let columns = |ds: &LeRobotDataset| -> BTreeMap<String, Vec<usize>> {
        ds.features()
            .iter()
            .map(|(k, f)| (k.clone(), f.shape.clone()))
            .collect()
    };
    let (want, got) = (columns(reference), columns(ds));
    if want == got {
        return Ok(());
    }
    let listed = |keys: &[&String]| {
        keys.iter()
            .map(|k| format!("`{k}`"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let lacks: Vec<&String> = want.keys().filter(|k| !got.contains_key(*k)).collect();
    let adds: Vec<&String> = got.keys().filter(|k| !want.contains_key(*k)).collect();
    let reshaped: Vec<&String> = got
        .iter()
        .filter(|(k, shape)| want.get(*k).is_some_and(|w| w != *shape))
        .map(|(k, _)| k)
        .collect();
    let mut parts = Vec::new();
    if !lacks.is_empty() {
        parts.push(format!("lacks {}", listed(&lacks)));
    }
    if !adds.is_empty() {
        parts.push(format!("adds {}", listed(&adds)));
    }
    if !reshaped.is_empty() {
        parts.push(format!("has another shape for {}", listed(&reshaped)));
    }
    let rewarded = |k: &&String| k.starts_with("reward.") || k.starts_with("rtg.");
    let hint = if lacks.iter().chain(&adds).any(rewarded) {
        "; one input is rewarded and the other is not: merge the datasets as collected, then \
         run `reinbot reward` on the result"
    } else {
        ""
    };
    Err(DataError::Invalid(format!(
        "{}: meta/info.json field `features` {} against {}, expected the same columns{hint}",
        path.display(),
        parts.join(" and "),
        reference_path.display(),
    )))
}

/// Rewrites `input` to `out` (atomically) with its cameras as `video` encodes them, or as PNG
/// frames in the parquet when `video` is `None`; everything else is kept as it is.
pub fn convert(
    input: &Path,
    out: &Path,
    video: Option<VideoOptions>,
    overwrite: bool,
    tick: &dyn Fn(usize, usize),
) -> Result<WriteSummary, DataError> {
    if same_file(input, out) {
        return Err(DataError::Invalid(format!(
            "{}: cannot convert a dataset into itself (give another --out)",
            input.display()
        )));
    }
    let ds = LeRobotDataset::open(input)?;
    let opts = WriterOptions {
        video,
        ..WriterOptions::like(&ds, overwrite)?
    };
    let mut writer = DatasetWriter::create(out, opts)?;
    let total = ds.num_episodes();
    for i in 0..total {
        writer.add(&ds.read_episode(i)?)?;
        tick(i + 1, total);
    }
    writer.finish()
}

/// Bytes of every file under `dir`.
pub fn dir_bytes(dir: &Path) -> Result<u64, DataError> {
    let mut total = 0;
    for entry in std::fs::read_dir(dir).map_err(crate::open_error(dir))? {
        let entry = entry.map_err(crate::io_error(dir))?;
        let meta = entry.metadata().map_err(crate::io_error(&entry.path()))?;
        total += if meta.is_dir() {
            dir_bytes(&entry.path())?
        } else {
            meta.len()
        };
    }
    Ok(total)
}

/// Whether two paths name the same existing file or directory.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

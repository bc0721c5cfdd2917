//! A study under several seeds: the whole pipeline (the recipe's episodes, the training runs,
//! the evaluation chains) once per seed under `out/seed-N`, then one table whose averages and
//! 95% intervals pool every chain of every seed.

use std::path::Path;
use std::time::Instant;

use reinbot_eval::{EvalResults, pool_seeds};
use serde::Serialize;

use crate::{Row, StudyConfig, StudyError, StudyOutcome, io_error, run_study, settings, to_json};

/// One row pooled over the seeds.
#[derive(Debug, Clone, Serialize)]
pub struct SeededRow {
    pub name: String,
    /// The average length under each seed, in `seeds` order.
    pub per_seed: Vec<f64>,
    /// Every chain of every seed.
    pub pooled: EvalResults,
}

/// What a seeded study produced.
#[derive(Debug, Clone, Serialize)]
pub struct SeededOutcome {
    pub seeds: Vec<u64>,
    pub rows: Vec<SeededRow>,
    /// `table.md` as written.
    pub markdown: String,
    pub seconds: f64,
}

/// Runs [`run_study`] once per seed (`cfg.seed` replaced) and writes the pooled `table.md`
/// and `table.json` into `out`.
pub fn run_seeded_study(
    title: &str,
    rows: &[Row],
    cfg: &StudyConfig,
    seeds: &[u64],
    out: &Path,
) -> Result<SeededOutcome, StudyError> {
    if seeds.is_empty() {
        return Err(StudyError::Config("no seeds given".into()));
    }
    let started = Instant::now();
    let mut per_seed: Vec<StudyOutcome> = Vec::new();
    for &seed in seeds {
        tracing::info!("seed {seed}");
        let cfg = StudyConfig {
            seed,
            ..cfg.clone()
        };
        per_seed.push(run_study(title, rows, &cfg, &seed_dir(out, seed))?);
    }
    let pooled: Vec<SeededRow> = rows
        .iter()
        .enumerate()
        .map(|(i, row)| {
            let results: Vec<EvalResults> = per_seed.iter().map(|o| o.rows[i].1.clone()).collect();
            SeededRow {
                name: row.name.clone(),
                per_seed: results.iter().map(|r| r.avg_seq_len).collect(),
                pooled: pool_seeds(&results).expect("one result per seed"),
            }
        })
        .collect();
    let seconds = started.elapsed().as_secs_f64();
    let markdown = format!(
        "# {title}\n\nseeds {}; per seed: {}; {seconds:.0} s in all (`{}`). The interval is a 95% bootstrap over the chains of every seed.\n\n{}",
        seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        settings(cfg),
        cfg.command,
        seeded_table(&pooled, cfg.chain_len)
    );
    let path = out.join("table.md");
    std::fs::write(&path, &markdown).map_err(io_error(&path))?;
    let outcome = SeededOutcome {
        seeds: seeds.to_vec(),
        rows: pooled,
        markdown,
        seconds,
    };
    let path = out.join("table.json");
    std::fs::write(&path, to_json(&outcome)).map_err(io_error(&path))?;
    Ok(outcome)
}

/// Where a seeded study keeps one seed's dataset and runs.
pub(crate) fn seed_dir(out: &Path, seed: u64) -> std::path::PathBuf {
    out.join(format!("seed-{seed}"))
}

/// One line per row: the pooled success rates of 1..`chain_len` chained tasks, the average
/// length with its interval, and each seed's average length.
fn seeded_table(rows: &[SeededRow], chain_len: usize) -> String {
    let lengths: String = (1..=chain_len).map(|k| format!(" {k} |")).collect();
    let rule = "---|".repeat(chain_len + 4);
    let mut s = format!("| row | chains |{lengths} avg len (95% CI) | per seed |\n|{rule}\n");
    for r in rows {
        let p = &r.pooled;
        s.push_str(&format!("| {} | {} |", r.name, p.chains));
        for v in p.chain_sr.iter().take(chain_len) {
            s.push_str(&format!(" {:.1}% |", v * 100.0));
        }
        let seeds: Vec<String> = r.per_seed.iter().map(|l| format!("{l:.2}")).collect();
        s.push_str(&format!(
            " {:.2} ({:.2}–{:.2}) | {} |\n",
            p.avg_seq_len,
            p.avg_seq_len_interval[0],
            p.avg_seq_len_interval[1],
            seeds.join(" / ")
        ));
    }
    s
}

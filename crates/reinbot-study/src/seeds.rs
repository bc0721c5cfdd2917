//! A study under several seeds: the whole pipeline (the recipe's episodes, the training runs,
//! the evaluation chains) once per seed under `out/seed-N`, then one table whose averages and
//! 95% intervals pool every chain of every seed, and each row's paired difference from the
//! baseline row over the seeds (the interval that counts how training runs vary).

use std::path::Path;
use std::time::Instant;

use reinbot_eval::{EvalResults, SeedDifference, paired_seed_difference, pool_seeds};
use serde::Serialize;

use crate::rows::BASELINE_ROW;
use crate::{Row, StudyConfig, StudyError, StudyOutcome, io_error, run_study, settings, to_json};

/// One row pooled over the seeds.
#[derive(Debug, Clone, Serialize)]
pub struct SeededRow {
    pub name: String,
    /// The average length under each seed, in `seeds` order.
    pub per_seed: Vec<f64>,
    /// Every chain of every seed.
    pub pooled: EvalResults,
    /// Its paired difference from the baseline row over the seeds (`None` for the baseline).
    pub versus_baseline: Option<SeedDifference>,
}

/// What a seeded study produced.
#[derive(Debug, Clone, Serialize)]
pub struct SeededOutcome {
    pub seeds: Vec<u64>,
    /// The row the others are compared with: GR-1 (all data) when the study has it, else its
    /// first row.
    pub baseline: String,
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
    // Each row's average length under each seed, in `seeds` order.
    let lengths: Vec<Vec<f64>> = (0..rows.len())
        .map(|i| per_seed.iter().map(|o| o.rows[i].1.avg_seq_len).collect())
        .collect();
    let base = rows
        .iter()
        .position(|r| r.name == BASELINE_ROW)
        .unwrap_or(0);
    let pooled: Vec<SeededRow> = rows
        .iter()
        .enumerate()
        .map(|(i, row)| {
            let results: Vec<EvalResults> = per_seed.iter().map(|o| o.rows[i].1.clone()).collect();
            SeededRow {
                name: row.name.clone(),
                per_seed: lengths[i].clone(),
                pooled: pool_seeds(&results).expect("one result per seed"),
                versus_baseline: (i != base)
                    .then(|| paired_seed_difference(&lengths[i], &lengths[base]))
                    .flatten(),
            }
        })
        .collect();
    let baseline = rows[base].name.clone();
    let seconds = started.elapsed().as_secs_f64();
    let markdown = format!(
        "# {title}\n\nseeds {}; per seed: {}; {seconds:.0} s in all (`{}`). The avg len interval is a 95% bootstrap over the chains of every seed; Δ is the mean over seeds of each seed's difference from {baseline}, its interval a 95% t-interval over the seeds (the one that counts how training runs vary).\n\n{}",
        seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        settings(cfg),
        cfg.command,
        seeded_table(&pooled, &baseline, cfg.chain_len)
    );
    let path = out.join("table.md");
    std::fs::write(&path, &markdown).map_err(io_error(&path))?;
    let outcome = SeededOutcome {
        seeds: seeds.to_vec(),
        baseline,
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
/// length with its interval, each seed's average length and the difference from `baseline`.
fn seeded_table(rows: &[SeededRow], baseline: &str, chain_len: usize) -> String {
    let lengths: String = (1..=chain_len).map(|k| format!(" {k} |")).collect();
    let rule = "---|".repeat(chain_len + 5);
    let mut s = format!(
        "| row | chains |{lengths} avg len (95% CI) | per seed | Δ vs {baseline} (95% CI over seeds) |\n|{rule}\n"
    );
    for r in rows {
        let p = &r.pooled;
        s.push_str(&format!("| {} | {} |", r.name, p.chains));
        for v in p.chain_sr.iter().take(chain_len) {
            s.push_str(&format!(" {:.1}% |", v * 100.0));
        }
        let seeds: Vec<String> = r.per_seed.iter().map(|l| format!("{l:.2}")).collect();
        s.push_str(&format!(
            " {:.2} ({:.2}–{:.2}) | {} | {} |\n",
            p.avg_seq_len,
            p.avg_seq_len_interval[0],
            p.avg_seq_len_interval[1],
            seeds.join(" / "),
            r.versus_baseline
                .map_or("–".to_string(), |d| difference_cell(&d))
        ));
    }
    s
}

/// `+0.29 (+0.03 … +0.55), ahead on 5 of 5`, in bold when the interval lies above zero.
fn difference_cell(d: &SeedDifference) -> String {
    let interval = d
        .interval
        .map_or(String::new(), |[lo, hi]| format!(" ({lo:+.2} … {hi:+.2})"));
    let mean = if d.clearly_ahead() {
        format!("**{:+.2}**", d.mean)
    } else {
        format!("{:+.2}", d.mean)
    };
    format!("{mean}{interval}, ahead on {} of {}", d.ahead, d.seeds)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_difference_cell_shows_the_interval_and_the_seeds_ahead() {
        let d = paired_seed_difference(
            &[2.65, 2.92, 2.35, 2.01, 1.99],
            &[2.07, 2.89, 1.97, 1.71, 1.82],
        )
        .unwrap();
        assert_eq!(
            difference_cell(&d),
            "**+0.29** (+0.03 … +0.55), ahead on 5 of 5"
        );
        let one = paired_seed_difference(&[1.0], &[1.5]).unwrap();
        assert_eq!(difference_cell(&one), "-0.50, ahead on 0 of 1");
    }
}

//! The paper's Fig. 3: ReinboT's average length and its RTG head's held-out fit as the RTG
//! loss's weight λ and expectile m change.

use std::path::Path;

use reinbot_core::plot::{SweepPanel, sweep_figure};
use serde::Serialize;

use crate::rows::{FIG3_EXPECTILE, FIG3_LAMBDA};
use crate::seeds::seed_dir;
use crate::{Row, StudyConfig, StudyError, io_error, run_seeded_study, slug, to_json};

/// One point of the sweep, pooled over the seeds.
#[derive(Debug, Clone, Serialize)]
pub struct SweepPoint {
    pub name: String,
    pub lambda: f64,
    pub expectile: f64,
    pub avg_seq_len: f64,
    pub interval: [f64; 2],
    /// The RTG head's held-out R² at the end of training, averaged over the seeds.
    pub rtg_r2: Option<f64>,
}

/// What `reinbot-lab run fig3` wrote: the seeded table plus `fig3.md`, `fig3.json`, `fig3.png`.
pub struct Fig3Outcome {
    pub points: Vec<SweepPoint>,
    pub markdown: String,
    pub seconds: f64,
}

/// Trains and evaluates every row under every seed ([`run_seeded_study`]), then tabulates and
/// plots average length and held-out R² against λ (at m = 0.9) and m (at λ = 1e-3).
pub fn run_fig3(
    title: &str,
    rows: &[Row],
    cfg: &StudyConfig,
    seeds: &[u64],
    out: &Path,
) -> Result<Fig3Outcome, StudyError> {
    let seeded = run_seeded_study(title, rows, cfg, seeds, out)?;
    let points: Vec<SweepPoint> = rows
        .iter()
        .zip(&seeded.rows)
        .map(|(row, r)| {
            let fits: Vec<f64> = seeds
                .iter()
                .filter_map(|s| final_rtg_r2(&seed_dir(out, *s).join(slug(&row.name))))
                .collect();
            SweepPoint {
                name: row.name.clone(),
                lambda: row.train.rtg_weight.unwrap_or(FIG3_LAMBDA),
                expectile: row.train.expectile.unwrap_or(FIG3_EXPECTILE),
                avg_seq_len: r.pooled.avg_seq_len,
                interval: r.pooled.avg_seq_len_interval,
                rtg_r2: (!fits.is_empty()).then(|| fits.iter().sum::<f64>() / fits.len() as f64),
            }
        })
        .collect();
    let mut markdown = format!(
        "{}\n| λ | m | avg len (95% CI) | held-out R² of the RTG head |\n|---|---|---|---|\n",
        seeded.markdown
    );
    for p in &points {
        markdown.push_str(&format!(
            "| {:e} | {} | {:.2} ({:.2}–{:.2}) | {} |\n",
            p.lambda,
            p.expectile,
            p.avg_seq_len,
            p.interval[0],
            p.interval[1],
            p.rtg_r2.map_or("–".into(), |r| format!("{r:.2}"))
        ));
    }
    let path = out.join("fig3.md");
    std::fs::write(&path, &markdown).map_err(io_error(&path))?;
    let path = out.join("fig3.json");
    std::fs::write(&path, to_json(&points)).map_err(io_error(&path))?;
    let img = sweep_figure(
        "Fig. 3: ReinboT (dense, full) under the RTG loss weight λ and the expectile m",
        &panels(&points),
    );
    reinbot_core::image::write_png(&out.join("fig3.png"), &img)?;
    Ok(Fig3Outcome {
        points,
        markdown,
        seconds: seeded.seconds,
    })
}

/// A point's value on one panel, with its interval where there is one.
type Metric = fn(&SweepPoint) -> Option<(f64, Option<(f64, f64)>)>;

/// Average length and R² against log10 λ (the rows at m = 0.9) and against m (at λ = 1e-3).
fn panels(points: &[SweepPoint]) -> Vec<SweepPanel> {
    let metrics: [(&str, Metric); 2] = [
        ("average length (95% CI)", |p| {
            Some((p.avg_seq_len, Some((p.interval[0], p.interval[1]))))
        }),
        ("held-out R² of the RTG head", |p| {
            p.rtg_r2.map(|r| (r, None))
        }),
    ];
    let mut out = Vec::new();
    for (title, metric) in metrics {
        for on_lambda in [true, false] {
            let setting = |p: &SweepPoint| {
                if on_lambda {
                    (p.expectile == FIG3_EXPECTILE).then(|| p.lambda.log10())
                } else {
                    (p.lambda == FIG3_LAMBDA).then_some(p.expectile)
                }
            };
            let mut line: Vec<_> = points
                .iter()
                .filter_map(|p| Some((setting(p)?, metric(p)?)))
                .map(|(x, (y, ci))| (x, y, ci))
                .collect();
            line.sort_by(|a, b| a.0.total_cmp(&b.0));
            out.push(SweepPanel {
                title: title.into(),
                xlabel: if on_lambda {
                    "log10 λ (m = 0.9)"
                } else {
                    "m (λ = 1e-3)"
                }
                .into(),
                points: line,
            });
        }
    }
    out
}

/// The last validation R² a row's final stage logged (fine-tuning, else pre-training).
fn final_rtg_r2(row_dir: &Path) -> Option<f64> {
    ["finetune", "pretrain"].iter().find_map(|stage| {
        let text = std::fs::read_to_string(row_dir.join(stage).join("metrics.jsonl")).ok()?;
        text.lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter(|v| v["kind"] == "val")
            .filter_map(|v| v["loss"]["rtg_r2"].as_f64())
            .next_back()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_sweep_panel_holds_its_own_rows_in_setting_order() {
        let point = |lambda: f64, expectile: f64, r2| SweepPoint {
            name: String::new(),
            lambda,
            expectile,
            avg_seq_len: lambda.log10() + expectile,
            interval: [0.0, 1.0],
            rtg_r2: r2,
        };
        let points = [
            point(1e-2, 0.9, Some(0.5)),
            point(1e-3, 0.9, Some(0.8)),
            point(1e-3, 0.5, None),
            point(1e-4, 0.9, Some(0.7)),
            point(1e-3, 0.99, Some(0.6)),
        ];
        let p = panels(&points);
        let xs = |i: usize| p[i].points.iter().map(|q| q.0).collect::<Vec<_>>();
        assert_eq!(p.len(), 4);
        assert_eq!(xs(0), [-4.0, -3.0, -2.0]); // average length against log10 λ at m = 0.9
        assert_eq!(xs(1), [0.5, 0.9, 0.99]); // against m at λ = 1e-3
        assert_eq!(xs(3), [0.9, 0.99]); // R² where it was logged
        assert_eq!(p[2].points[0].1, 0.7);
        assert!(p[0].points.iter().all(|q| q.2 == Some((0.0, 1.0))));
    }
}

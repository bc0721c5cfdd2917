//! Loss curves from a run's `metrics.jsonl`: the total (train, smoothed, and validation) and
//! one panel per loss term.

use std::path::Path;

use reinbot_core::Image;
use reinbot_core::plot::{Canvas, Panel, limits};

use crate::TrainError;

const TRAIN: [u8; 3] = [31, 119, 180];
const VAL: [u8; 3] = [214, 39, 40];

fn smooth(v: &[f64], k: usize) -> Vec<f64> {
    (0..v.len())
        .map(|i| {
            let a = i.saturating_sub(k);
            v[a..=i].iter().sum::<f64>() / (i - a + 1) as f64
        })
        .collect()
}

/// Renders the curves of `metrics.jsonl` into an image.
pub fn loss_figure(metrics: &Path, title: &str) -> Result<Image, TrainError> {
    let text = std::fs::read_to_string(metrics).map_err(|e| TrainError::io(metrics, e))?;
    let mut terms: Vec<String> = Vec::new();
    let mut train: Vec<(f64, serde_json::Map<String, serde_json::Value>)> = Vec::new();
    let mut val: Vec<(f64, f64)> = Vec::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let v: serde_json::Value = serde_json::from_str(line)
            .map_err(|e| TrainError::Data(format!("{}: {e}", metrics.display())))?;
        let step = v["step"].as_f64().unwrap_or(0.0);
        let loss = v["loss"].as_object().cloned().unwrap_or_default();
        match v["kind"].as_str() {
            Some("train") => {
                for k in loss.keys() {
                    if !terms.contains(k) {
                        terms.push(k.clone());
                    }
                }
                train.push((step, loss));
            }
            Some("val") => val.push((
                step,
                loss.get("total")
                    .and_then(|x| x.as_f64())
                    .unwrap_or(f64::NAN),
            )),
            _ => {}
        }
    }
    let panels = terms.len().max(1);
    let (w, ph, gap, left, top) = (820u32, 150.0f32, 60.0f32, 70.0f32, 50.0f32);
    let h = (top + panels as f32 * (ph + gap)) as u32;
    let mut c = Canvas::new(w, h);
    c.text(left, 24.0, title, 16.0, [0, 0, 0], 0.0);
    let xs: Vec<f64> = train.iter().map(|t| t.0).collect();
    let xmax = xs.iter().cloned().fold(1.0, f64::max);
    for (i, term) in terms.iter().enumerate() {
        let ys: Vec<f64> = train
            .iter()
            .map(|t| t.1.get(term).and_then(|x| x.as_f64()).unwrap_or(f64::NAN))
            .collect();
        let smoothed = smooth(&ys, 5);
        let mut all = smoothed.clone();
        if term == "total" {
            all.extend(val.iter().map(|v| v.1));
        }
        let y0 = top + i as f32 * (ph + gap) + 20.0;
        let panel = Panel {
            x0: left,
            y0,
            x1: w as f32 - 20.0,
            y1: y0 + ph,
            xlim: (0.0, xmax),
            ylim: limits(all.iter().copied()),
        };
        let label = if term == "total" {
            "total loss (blue: train, red: validation)".to_string()
        } else {
            format!("{term} loss (train)")
        };
        panel.axes(
            &mut c,
            &label,
            if i + 1 == terms.len() { "step" } else { "" },
            "",
        );
        panel.series(&mut c, &xs, &smoothed, TRAIN);
        if term == "total" && !val.is_empty() {
            let vx: Vec<f64> = val.iter().map(|v| v.0).collect();
            let vy: Vec<f64> = val.iter().map(|v| v.1).collect();
            panel.series(&mut c, &vx, &vy, VAL);
            for (x, y) in vx.iter().zip(&vy) {
                c.rect(
                    panel.px(*x) - 2.0,
                    panel.py(*y) - 2.0,
                    panel.px(*x) + 2.0,
                    panel.py(*y) + 2.0,
                    VAL,
                    1.0,
                );
            }
        }
    }
    Ok(c.img)
}

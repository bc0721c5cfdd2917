//! The figure canvas every reinbot plot draws on: lines, rectangles and text on an RGB
//! [`Image`], panels with axes and ticks, and overlaid histograms.
//!
//! Drawn on reinbot's own RGB canvas with text from `ab_glyph` and a font shipped in a crate
//! (`epaint_default_fonts`), because plotters can only draw text through system fonts.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};

use crate::image::Image;

const AXIS: [u8; 3] = [60, 60, 60];
const GRID: [u8; 3] = [225, 225, 225];
pub const PALETTE: [[u8; 3]; 6] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
];

/// An RGB canvas with lines, rectangles and text.
pub struct Canvas {
    pub img: Image,
    font: FontRef<'static>,
}

impl Canvas {
    pub fn new(width: u32, height: u32) -> Self {
        let mut img = Image::new(width, height);
        img.data.fill(255);
        let font = FontRef::try_from_slice(epaint_default_fonts::UBUNTU_LIGHT)
            .expect("the bundled font parses");
        Self { img, font }
    }

    fn blend(&mut self, x: i64, y: i64, c: [u8; 3], a: f32) {
        if x < 0 || y < 0 || x >= self.img.width as i64 || y >= self.img.height as i64 {
            return;
        }
        let i = ((y as u32 * self.img.width + x as u32) * 3) as usize;
        for (px, &ck) in self.img.data[i..i + 3].iter_mut().zip(c.iter()) {
            let old = *px as f32;
            *px = (old + (ck as f32 - old) * a.clamp(0.0, 1.0)).round() as u8;
        }
    }

    pub fn rect(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, c: [u8; 3], alpha: f32) {
        for y in y0.min(y1).round() as i64..y0.max(y1).round() as i64 {
            for x in x0.min(x1).round() as i64..x0.max(x1).round() as i64 {
                self.blend(x, y, c, alpha);
            }
        }
    }

    /// An anti-aliased-enough line (sampled every half pixel, 1.5 px wide).
    pub fn line(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, c: [u8; 3]) {
        let len = ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt().max(1.0);
        let steps = (len * 2.0) as usize + 1;
        for s in 0..=steps {
            let t = s as f32 / steps as f32;
            let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
            self.blend(x.round() as i64, y.round() as i64, c, 1.0);
            self.blend((x + 0.5).round() as i64, (y + 0.5).round() as i64, c, 0.35);
        }
    }

    /// Text with its left end at `x` and baseline at `y`; `anchor` 0 = left, 0.5 = centre,
    /// 1 = right. Returns the width.
    pub fn text(&mut self, x: f32, y: f32, s: &str, size: f32, c: [u8; 3], anchor: f32) -> f32 {
        let scale = PxScale::from(size);
        let font = self.font.clone();
        let scaled = font.as_scaled(scale);
        let width: f32 = s
            .chars()
            .map(|ch| scaled.h_advance(font.glyph_id(ch)))
            .sum();
        let mut pen = x - width * anchor;
        for ch in s.chars() {
            let id = font.glyph_id(ch);
            let glyph = id.with_scale_and_position(scale, ab_glyph::point(pen, y));
            if let Some(outline) = font.outline_glyph(glyph) {
                let b = outline.px_bounds();
                outline.draw(|gx, gy, cov| {
                    self.blend(
                        b.min.x as i64 + gx as i64,
                        b.min.y as i64 + gy as i64,
                        c,
                        cov,
                    )
                });
            }
            pen += scaled.h_advance(id);
        }
        width
    }
}

pub fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = (hi - lo).max(1e-9);
    let raw = span / n as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw * 0.75)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() * step;
    (0..)
        .map(|i| first + i as f64 * step)
        .take_while(|v| *v <= hi + 1e-9)
        .collect()
}

pub fn fmt_tick(v: f64) -> String {
    if v.abs() >= 1000.0 || (v != 0.0 && v.abs() < 0.01) {
        format!("{v:.1e}")
    } else {
        format!("{}", (v * 1000.0).round() / 1000.0)
    }
}

/// A plot area inside a canvas with data limits.
pub struct Panel {
    pub x0: f32,
    pub y0: f32,
    pub x1: f32,
    pub y1: f32,
    pub xlim: (f64, f64),
    pub ylim: (f64, f64),
}

impl Panel {
    pub fn px(&self, x: f64) -> f32 {
        self.x0
            + ((x - self.xlim.0) / (self.xlim.1 - self.xlim.0).max(1e-12)) as f32
                * (self.x1 - self.x0)
    }
    pub fn py(&self, y: f64) -> f32 {
        self.y1
            - ((y - self.ylim.0) / (self.ylim.1 - self.ylim.0).max(1e-12)) as f32
                * (self.y1 - self.y0)
    }

    /// Frame, grid, ticks, title and axis labels.
    pub fn axes(&self, c: &mut Canvas, title: &str, xlabel: &str, ylabel: &str) {
        for t in nice_ticks(self.ylim.0, self.ylim.1, 4) {
            let y = self.py(t);
            c.line(self.x0, y, self.x1, y, GRID);
            c.text(self.x0 - 4.0, y + 4.0, &fmt_tick(t), 11.0, AXIS, 1.0);
        }
        for t in nice_ticks(self.xlim.0, self.xlim.1, 6) {
            let x = self.px(t);
            c.line(x, self.y1, x, self.y1 + 4.0, AXIS);
            c.text(x, self.y1 + 16.0, &fmt_tick(t), 11.0, AXIS, 0.5);
        }
        c.line(self.x0, self.y0, self.x0, self.y1, AXIS);
        c.line(self.x0, self.y1, self.x1, self.y1, AXIS);
        c.line(self.x1, self.y0, self.x1, self.y1, AXIS);
        c.line(self.x0, self.y0, self.x1, self.y0, AXIS);
        c.text(self.x0, self.y0 - 6.0, title, 13.0, [0, 0, 0], 0.0);
        if !xlabel.is_empty() {
            c.text(
                (self.x0 + self.x1) / 2.0,
                self.y1 + 30.0,
                xlabel,
                12.0,
                AXIS,
                0.5,
            );
        }
        if !ylabel.is_empty() {
            c.text(self.x1 - 2.0, self.y0 + 14.0, ylabel, 11.0, AXIS, 1.0);
        }
    }

    pub fn series(&self, c: &mut Canvas, xs: &[f64], ys: &[f64], color: [u8; 3]) {
        for i in 1..xs.len().min(ys.len()) {
            c.line(
                self.px(xs[i - 1]),
                self.py(ys[i - 1]),
                self.px(xs[i]),
                self.py(ys[i]),
                color,
            );
        }
    }

    pub fn vline(&self, c: &mut Canvas, x: f64, color: [u8; 3]) {
        let px = self.px(x);
        let mut y = self.y0;
        while y < self.y1 {
            c.line(px, y, px, (y + 4.0).min(self.y1), color);
            y += 7.0;
        }
    }
}

/// Axis limits around the finite values, padded by 6%.
pub fn limits(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if (hi - lo).abs() < 1e-9 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = (hi - lo) * 0.06;
    (lo - pad, hi + pad)
}

pub fn legend(c: &mut Canvas, x: f32, y: f32, names: &[String]) {
    let mut pen = x;
    for (i, n) in names.iter().enumerate() {
        let col = PALETTE[i % PALETTE.len()];
        c.rect(pen, y - 8.0, pen + 12.0, y, col, 1.0);
        pen += 16.0 + c.text(pen + 16.0, y, n, 11.0, AXIS, 0.0) + 12.0;
    }
}

/// Overlaid histograms, one colour per group (e.g. data source), each normalised to fractions
/// of its `unit`s (e.g. "episodes", "steps").
pub fn histogram_figure(
    title: &str,
    xlabel: &str,
    unit: &str,
    groups: &[(String, Vec<f64>)],
    bins: usize,
) -> Image {
    let (w, h) = (900u32, 480u32);
    let mut c = Canvas::new(w, h);
    c.text(70.0, 26.0, title, 16.0, [0, 0, 0], 0.0);
    let (lo, hi) = limits(groups.iter().flat_map(|(_, v)| v.iter().copied()));
    let bins = bins.max(1);
    let width = (hi - lo) / bins as f64;
    let counts: Vec<Vec<f64>> = groups
        .iter()
        .map(|(_, v)| {
            let mut b = vec![0.0; bins];
            for x in v {
                let i = (((x - lo) / width) as usize).min(bins - 1);
                b[i] += 1.0 / v.len().max(1) as f64;
            }
            b
        })
        .collect();
    let ymax = counts
        .iter()
        .flatten()
        .copied()
        .fold(0.0, f64::max)
        .max(1e-9)
        * 1.1;
    let p = Panel {
        x0: 70.0,
        y0: 70.0,
        x1: w as f32 - 20.0,
        y1: h as f32 - 60.0,
        xlim: (lo, hi),
        ylim: (0.0, ymax),
    };
    p.axes(&mut c, "", xlabel, &format!("fraction of {unit}"));
    for (g, b) in counts.iter().enumerate() {
        let col = PALETTE[g % PALETTE.len()];
        for (i, v) in b.iter().enumerate() {
            let (xa, xb) = (
                p.px(lo + i as f64 * width),
                p.px(lo + (i + 1) as f64 * width),
            );
            c.rect(xa + 1.0, p.py(*v), xb - 1.0, p.py(0.0), col, 0.45);
        }
    }
    let names: Vec<String> = groups
        .iter()
        .map(|(n, v)| format!("{n} ({})", v.len()))
        .collect();
    legend(&mut c, 80.0, 56.0, &names);
    c.img
}

/// One panel of a parameter sweep: a value against a setting, with an optional interval.
pub struct SweepPanel {
    pub title: String,
    pub xlabel: String,
    /// In setting order.
    pub points: Vec<PlotPoint>,
}

/// (setting, value, its interval where there is one).
pub type PlotPoint = (f64, f64, Option<(f64, f64)>);

/// Panels two to a row, each a line through its points with the intervals as whiskers.
pub fn sweep_figure(title: &str, panels: &[SweepPanel]) -> Image {
    let rows = panels.len().div_ceil(2).max(1) as u32;
    let (w, cell_h) = (900u32, 300u32);
    let h = 50 + rows * cell_h;
    let mut c = Canvas::new(w, h);
    c.text(70.0, 26.0, title, 16.0, [0, 0, 0], 0.0);
    let cell_w = w as f32 / 2.0;
    for (i, sp) in panels.iter().enumerate() {
        let (col, row) = ((i % 2) as f32, (i / 2) as f32);
        let (ox, oy) = (col * cell_w, 50.0 + row * cell_h as f32);
        let xs = sp.points.iter().map(|p| p.0);
        let (xlo, xhi) = limits(xs);
        let ys = sp.points.iter().flat_map(|(_, y, ci)| {
            let (lo, hi) = ci.unwrap_or((*y, *y));
            [*y, lo, hi]
        });
        let (ylo, yhi) = limits(ys.chain([0.0]));
        let pad = (xhi - xlo).max(1e-9) * 0.08;
        let p = Panel {
            x0: ox + 60.0,
            y0: oy + 30.0,
            x1: ox + cell_w - 20.0,
            y1: oy + cell_h as f32 - 50.0,
            xlim: (xlo - pad, xhi + pad),
            ylim: (ylo, yhi + (yhi - ylo).max(1e-9) * 0.1),
        };
        p.axes(&mut c, &sp.title, &sp.xlabel, "");
        let colour = PALETTE[0];
        for pair in sp.points.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            c.line(p.px(a.0), p.py(a.1), p.px(b.0), p.py(b.1), colour);
        }
        for (x, y, ci) in &sp.points {
            let (px, py) = (p.px(*x), p.py(*y));
            if let Some((lo, hi)) = ci {
                c.line(px, p.py(*lo), px, p.py(*hi), colour);
                c.line(px - 4.0, p.py(*lo), px + 4.0, p.py(*lo), colour);
                c.line(px - 4.0, p.py(*hi), px + 4.0, p.py(*hi), colour);
            }
            c.rect(px - 3.0, py - 3.0, px + 3.0, py + 3.0, colour, 1.0);
        }
    }
    c.img
}

#[cfg(test)]
mod tests {
    use super::*;

    const WHITE: [u8; 3] = [255, 255, 255];

    #[test]
    fn ticks_are_round_numbers_inside_the_range() {
        assert_eq!(
            nice_ticks(0.0, 10.0, 5),
            vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]
        );
        let t = nice_ticks(-0.33, 0.71, 4);
        assert!(t.iter().all(|v| *v >= -0.33 && *v <= 0.71) && t.len() >= 3);
    }

    #[test]
    fn histograms_draw_bars_and_legend() {
        let hist = histogram_figure(
            "returns",
            "g0",
            "episodes",
            &[
                ("expert".into(), vec![1.0, 2.0, 2.5]),
                ("failed".into(), vec![0.1, 0.3]),
            ],
            10,
        );
        assert!(hist.data.chunks(3).filter(|p| p != &WHITE).count() > 2_000);
    }

    #[test]
    fn a_sweep_draws_each_panel_with_its_points_in_the_series_colour() {
        let panel = |points| SweepPanel {
            title: "average length".into(),
            xlabel: "log10 λ".into(),
            points,
        };
        let fig = sweep_figure(
            "sweep",
            &[
                panel(vec![
                    (-4.0, 1.2, Some((1.0, 1.4))),
                    (-3.0, 1.6, Some((1.3, 1.9))),
                ]),
                panel(vec![(0.5, 0.3, None), (0.9, 0.7, None), (0.99, 0.6, None)]),
                panel(vec![]),
            ],
        );
        assert_eq!((fig.width, fig.height), (900, 50 + 2 * 300));
        let coloured = |x0: u32, x1: u32, y0: u32, y1: u32| {
            (y0..y1)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .filter(|&(x, y)| {
                    let i = ((y * fig.width + x) * 3) as usize;
                    fig.data[i..i + 3] == PALETTE[0]
                })
                .count()
        };
        // Both top panels carry points; the empty third panel has axes only.
        assert!(coloured(0, 450, 50, 350) > 30);
        assert!(coloured(450, 900, 50, 350) > 30);
        assert_eq!(coloured(0, 450, 350, 650), 0);
    }
}

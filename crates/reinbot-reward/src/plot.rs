//! PNG figures a person reads instead of numbers: an episode's joints with its sub-goals and
//! its reward components over time (the paper's appendix figures). Return histograms per data
//! source (the paper's Fig. 9) use `reinbot_core::plot::histogram_figure`.

use reinbot_core::Image;
use reinbot_core::plot::{Canvas, PALETTE, Panel, legend, limits};
use reinbot_core::vocab::{PerComponent, RewardComponent};

/// An episode: joint positions with the sub-goals as dashed lines, then one panel per
/// reward component and the weighted total.
pub fn episode_figure(
    title: &str,
    joints: &[Vec<f32>],
    joint_names: &[&str],
    subgoals: &[usize],
    components: &[PerComponent<f32>],
    total: &[f32],
) -> Image {
    let (w, panel_h, gap, left, right, top) =
        (900u32, 120.0f32, 62.0f32, 70.0f32, 20.0f32, 56.0f32);
    // The joints, one panel per reward component, the total.
    let panels = RewardComponent::COUNT + 2;
    let h = (top + panels as f32 * (panel_h + gap)) as u32;
    let mut c = Canvas::new(w, h);
    c.text(left, 24.0, title, 16.0, [0, 0, 0], 0.0);
    let n = joints.len().max(2);
    let xs: Vec<f64> = (0..n).map(|t| t as f64).collect();
    let xlim = (0.0, (n - 1) as f64);
    let rect = |k: usize| {
        (
            top + k as f32 * (panel_h + gap),
            top + k as f32 * (panel_h + gap) + panel_h,
        )
    };
    let (y0, y1) = rect(0);
    let dims = joints.first().map_or(0, |j| j.len());
    let p = Panel {
        x0: left,
        y0,
        x1: w as f32 - right,
        y1,
        xlim,
        ylim: limits(joints.iter().flatten().map(|v| *v as f64)),
    };
    p.axes(
        &mut c,
        "joint positions (dashed: detected sub-goals)",
        "",
        "",
    );
    for s in subgoals {
        p.vline(&mut c, *s as f64, [120, 120, 120]);
    }
    for d in 0..dims {
        let ys: Vec<f64> = joints.iter().map(|j| j[d] as f64).collect();
        p.series(&mut c, &xs, &ys, PALETTE[d % PALETTE.len()]);
    }
    let names: Vec<String> = (0..dims)
        .map(|d| {
            joint_names
                .get(d)
                .map_or(format!("q{d}"), |s| s.to_string())
        })
        .collect();
    legend(&mut c, left + 330.0, y0 - 6.0, &names);
    let mut labels: Vec<String> = RewardComponent::ALL
        .iter()
        .map(|c| format!("{} {}", c.name(), c.title()))
        .collect();
    labels.push("total reward (weighted)".into());
    let last = RewardComponent::COUNT;
    for k in 0..=last {
        let ys: Vec<f64> = if k < last {
            components.iter().map(|c| c[k] as f64).collect()
        } else {
            total.iter().map(|v| *v as f64).collect()
        };
        let (y0, y1) = rect(k + 1);
        let p = Panel {
            x0: left,
            y0,
            x1: w as f32 - right,
            y1,
            xlim,
            ylim: limits(ys.iter().copied()),
        };
        p.axes(&mut c, &labels[k], if k == last { "step" } else { "" }, "");
        for s in subgoals {
            p.vline(&mut c, *s as f64, [190, 190, 190]);
        }
        p.series(&mut c, &xs, &ys, PALETTE[(k + 1) % PALETTE.len()]);
    }
    c.img
}

#[cfg(test)]
mod tests {
    use super::*;

    const WHITE: [u8; 3] = [255, 255, 255];

    #[test]
    fn episode_figures_draw_text_and_series() {
        let joints: Vec<Vec<f32>> = (0..50)
            .map(|t| vec![(t as f32 * 0.1).sin(), t as f32 * 0.01])
            .collect();
        let comps: Vec<PerComponent<f32>> = (0..50)
            .map(|t| std::array::from_fn(|i| t as f32 / (i + 1) as f32))
            .collect();
        let total: Vec<f32> = (0..50).map(|t| t as f32 * 0.1).collect();
        let img = episode_figure(
            "episode 0",
            &joints,
            &["x", "y"],
            &[10, 30, 49],
            &comps,
            &total,
        );
        let non_white = img.data.chunks(3).filter(|p| p != &WHITE).count();
        assert!(non_white > 5_000, "{non_white} drawn pixels");
        let blue = img.data.chunks(3).filter(|p| *p == PALETTE[0]).count();
        assert!(blue > 50, "the first joint's line is drawn");
    }
}

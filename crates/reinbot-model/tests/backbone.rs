//! The backbone's masks: a query's input changes no other output, a timestep changes nothing
//! before it, padded timesteps are ignored, and dropping [IMAGE] queries changes nothing else;
//! its split attention gives the query outputs of the full mask.

use burn::prelude::*;
use burn::tensor::Distribution;
use reinbot_model::{ModelConfig, TokenLayout};

fn setup() -> (reinbot_model::Backbone, TokenLayout, Device, ModelConfig) {
    let cfg = ModelConfig::for_preset(reinbot_model::Preset::Tiny);
    let device = Device::flex();
    let backbone = cfg.backbone.init(&device);
    (backbone, cfg.layout(), device, cfg)
}

fn max_abs_diff(a: &Tensor<4>, b: &Tensor<4>) -> f32 {
    (a.clone() - b.clone()).abs().max().into_scalar::<f32>()
}

#[test]
fn the_output_has_the_input_shape() {
    let (bb, layout, device, cfg) = setup();
    let (t, p, h) = (
        cfg.backbone.history,
        layout.tokens_per_step(),
        cfg.backbone.hidden,
    );
    let x = Tensor::<4>::random([3, t, p, h], Distribution::Normal(0.0, 1.0), &device);
    let pq = layout.queries_per_step();
    assert_eq!(bb.forward(x.clone(), &layout, None).dims(), [3, t, pq, h]);
    assert_eq!(bb.forward_full(x, &layout, None).dims(), [3, t, p, h]);
}

#[test]
fn perturbing_a_query_token_changes_no_other_output() {
    let (bb, layout, device, cfg) = setup();
    let (t, p, h) = (
        cfg.backbone.history,
        layout.tokens_per_step(),
        cfg.backbone.hidden,
    );
    let x = Tensor::<4>::random([2, t, p, h], Distribution::Normal(0.0, 1.0), &device);
    let base = bb.forward_full(x.clone(), &layout, None);
    let q = layout.position(reinbot_model::Slot::ActionQuery).unwrap();
    let bump = Tensor::<4>::random([2, 1, 1, h], Distribution::Normal(0.0, 5.0), &device);
    let old = x.clone().slice([0..2, 1..2, q..q + 1, 0..h]);
    let x2 = x.slice_assign([0..2, 1..2, q..q + 1, 0..h], old + bump);
    let out = bb.forward_full(x2, &layout, None);
    let diff = (out.clone() - base.clone()).abs().sum_dim(3); // [2, t, p, 1]
    let d: Vec<f32> = diff.into_data().try_to_vec::<f32>().unwrap();
    for (i, v) in d.iter().enumerate() {
        let (step, slot) = ((i / p) % t, i % p);
        if step == 1 && slot == q {
            assert!(*v > 1e-3, "the perturbed query itself changes");
        } else {
            assert_eq!(
                *v, 0.0,
                "step {step} slot {slot} changed by another token's query"
            );
        }
    }
}

#[test]
fn a_timestep_changes_nothing_at_earlier_timesteps() {
    let (bb, layout, device, cfg) = setup();
    let (t, p, h) = (
        cfg.backbone.history,
        layout.tokens_per_step(),
        cfg.backbone.hidden,
    );
    let pq = layout.queries_per_step();
    let x = Tensor::<4>::random([1, t, p, h], Distribution::Normal(0.0, 1.0), &device);
    let base = bb.forward(x.clone(), &layout, None);
    let s = 2;
    let x2 = x.clone().slice_assign(
        [0..1, s..s + 1, 0..p, 0..h],
        Tensor::<4>::random([1, 1, p, h], Distribution::Normal(0.0, 1.0), &device),
    );
    let out = bb.forward(x2, &layout, None);
    assert_eq!(
        max_abs_diff(
            &out.clone().slice([0..1, 0..s, 0..pq, 0..h]),
            &base.clone().slice([0..1, 0..s, 0..pq, 0..h])
        ),
        0.0
    );
    assert!(
        max_abs_diff(
            &out.slice([0..1, s..t, 0..pq, 0..h]),
            &base.slice([0..1, s..t, 0..pq, 0..h])
        ) > 1e-3
    );
}

#[test]
fn padded_timesteps_are_not_read() {
    let (bb, layout, device, cfg) = setup();
    let (t, p, h) = (
        cfg.backbone.history,
        layout.tokens_per_step(),
        cfg.backbone.hidden,
    );
    let valid_v: Vec<bool> = (0..t).map(|i| i >= 2).collect();
    let valid =
        Tensor::<1, Bool>::from_bool(TensorData::new(valid_v, [t]), &device).reshape([1, t]);
    let x = Tensor::<4>::random([1, t, p, h], Distribution::Normal(0.0, 1.0), &device);
    let base = bb.forward(x.clone(), &layout, Some(valid.clone()));
    // Garbage in the padded steps changes nothing at valid steps.
    let x2 = x.slice_assign(
        [0..1, 0..2, 0..p, 0..h],
        Tensor::<4>::random([1, 2, p, h], Distribution::Normal(0.0, 9.0), &device),
    );
    let out = bb.forward(x2, &layout, Some(valid));
    let pq = layout.queries_per_step();
    assert_eq!(
        max_abs_diff(
            &out.slice([0..1, 2..t, 0..pq, 0..h]),
            &base.slice([0..1, 2..t, 0..pq, 0..h])
        ),
        0.0
    );
}

#[test]
fn dropping_image_queries_changes_no_other_output() {
    let (bb, layout, device, cfg) = setup();
    let (t, p, h) = (
        cfg.backbone.history,
        layout.tokens_per_step(),
        cfg.backbone.hidden,
    );
    let x = Tensor::<4>::random([1, t, p, h], Distribution::Normal(0.0, 1.0), &device);
    let full = bb.forward(x.clone(), &layout, None);
    let lean = layout.without_image_queries();
    let keep = lean.tokens_per_step();
    // Image queries come last in each timestep.
    let out = bb.forward(x.slice([0..1, 0..t, 0..keep, 0..h]), &lean, None);
    let lean_q = lean.queries_per_step();
    let d = max_abs_diff(&out, &full.slice([0..1, 0..t, 0..lean_q, 0..h]));
    assert!(d < 1e-5, "outputs differ by {d}");
    assert!(keep < p);
}

/// The split attention's query outputs against the full mask's, with padded steps, on the
/// plain backend (fused attention for the inputs) and on autodiff (the manual path).
#[test]
fn the_split_attention_gives_the_full_masks_query_outputs() {
    let (_, layout, _, cfg) = setup();
    for device in [Device::flex(), Device::flex().autodiff()] {
        let bb = cfg.backbone.init(&device);
        let (t, p, h) = (
            cfg.backbone.history,
            layout.tokens_per_step(),
            cfg.backbone.hidden,
        );
        let (p_in, pq) = (layout.inputs_per_step(), layout.queries_per_step());
        let valid_v: Vec<bool> = (0..2 * t).map(|i| i % t >= i / t).collect(); // window 1 starts padded
        let valid = Tensor::<1, Bool>::from_bool(TensorData::new(valid_v, [2 * t]), &device)
            .reshape([2, t]);
        let x = Tensor::<4>::random([2, t, p, h], Distribution::Normal(0.0, 1.0), &device);
        for lay in [layout.clone(), layout.without_image_queries()] {
            let (p_l, pq_l) = (lay.tokens_per_step(), lay.queries_per_step());
            let x = x.clone().slice([0..2, 0..t, 0..p_l, 0..h]);
            let fast = bb.forward(x.clone(), &lay, Some(valid.clone()));
            let full = bb.forward_full(x, &lay, Some(valid.clone())).slice([
                0..2,
                0..t,
                p_in..p_in + pq_l,
                0..h,
            ]);
            // Padded steps' outputs are read by nothing; compare the valid ones.
            for (w, first_valid) in [(0usize, 0usize), (1, 1)] {
                let a = fast
                    .clone()
                    .slice([w..w + 1, first_valid..t, 0..pq_l, 0..h]);
                let b = full
                    .clone()
                    .slice([w..w + 1, first_valid..t, 0..pq_l, 0..h]);
                let d = max_abs_diff(&a, &b);
                assert!(d < 1e-5, "query outputs differ by {d} (window {w})");
            }
        }
        assert!(pq < p && p_in + pq == p);
    }
}

#[test]
fn presets_build_and_the_paper_layout_has_gr1s_token_count() {
    for &preset in reinbot_model::Preset::ALL {
        let cfg = ModelConfig::for_preset(preset);
        assert_eq!(cfg.preset, preset);
        cfg.validate().unwrap();
    }
    let paper = ModelConfig::for_preset(reinbot_model::Preset::Paper);
    // language, state, 2 × (9 patches + CLS), [RTG], [ACTION], 2 × 9 [IMAGE].
    assert_eq!(paper.layout().tokens_per_step(), 1 + 1 + 20 + 1 + 1 + 18);
    assert_eq!(
        (
            paper.backbone.layers,
            paper.backbone.heads,
            paper.backbone.hidden
        ),
        (12, 12, 384)
    );
}

//! The whole network on the tiny preset: shapes of every module's output, the inference path,
//! gradients reaching every trainable parameter, and overfitting a fixed batch.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::Distribution;
use reinbot_model::ActionChunk;
use reinbot_model::Observations;
use reinbot_model::{LanguageInput, hash_words, words_batch};
use reinbot_model::{ModelConfig, synthetic_batch};

fn tiny() -> ModelConfig {
    ModelConfig::for_preset(reinbot_model::Preset::Tiny)
}

#[test]
fn every_module_gives_the_documented_shapes() {
    let cfg = tiny();
    let device = Device::flex();
    device.seed(1);
    let net = cfg.init(&device).unwrap();
    let (b, t, k) = (3, cfg.backbone.history, cfg.embodiment.chunk);
    let h = cfg.backbone.hidden;
    let batch = synthetic_batch(&cfg, b, 1, &device);

    // Vision: ViT features then resampled tokens, per camera.
    for (c, cam) in cfg.cameras.iter().enumerate() {
        let patches = (cam.size[0] / cfg.vision.patch) * (cam.size[1] / cfg.vision.patch);
        let img = Tensor::<4>::zeros([2, 3, cam.size[0], cam.size[1]], &device);
        let f = net.vision.features(img.clone(), c);
        assert_eq!(f.dims(), [2, 1 + patches, cfg.vision.width]);
        assert_eq!(
            net.vision.encode(img, c).dims(),
            [2, cfg.resampler.latents + 1, h]
        );
    }
    // Text: the learned encoder pools hashed words.
    let words = words_batch(&["open the drawer", ""], &cfg.text, &device);
    assert_eq!(net.text.forward(&words).unwrap().dims(), [2, h]);
    assert!(matches!(
        net.text
            .forward(&LanguageInput::Features(Tensor::zeros([2, 384], &device))),
        Err(reinbot_model::ModelError::Input(_))
    ));
    // State.
    let s = net
        .state
        .forward(batch.state_arm.clone(), batch.gripper_open.clone());
    assert_eq!(s.dims(), [b, t, h]);

    // The whole training pass.
    let (losses, out) = net.loss(&batch).unwrap();
    let rtg = out.rtg.as_ref().unwrap();
    let rcfg = cfg.rtg.as_ref().unwrap();
    assert_eq!(rtg.rtg.dims(), [b, t, rcfg.dim]);
    assert_eq!(rtg.hidden.dims(), [b, t, rcfg.width]);
    assert_eq!(
        out.actions.arm.dims(),
        [b * t, k, cfg.embodiment.action_arm_dim]
    );
    assert_eq!(out.actions.gripper_logits.dims(), [b * t, k]);
    let (mu, logvar) = out.actions.posterior.as_ref().unwrap();
    assert_eq!(mu.dims(), [b * t, cfg.cvae.latent]);
    assert_eq!(logvar.dims(), [b * t, cfg.cvae.latent]);
    let dec = cfg.image_decoder.as_ref().unwrap();
    for (img, cam) in out.images.iter().zip(&cfg.cameras) {
        let np = (cam.size[0] / dec.patch) * (cam.size[1] / dec.patch);
        assert_eq!(img.dims(), [b, t, np, dec.patch * dec.patch * 3]);
    }
    for (name, v) in losses.values() {
        assert!(v.is_finite() && v >= 0.0, "{name} = {v}");
    }

    // Inference: the newest step only, no posterior.
    let obs = net.observations(&batch);
    let act = net.act(&obs).unwrap();
    assert_eq!(act.arm.dims(), [b, k, cfg.embodiment.action_arm_dim]);
    assert_eq!(act.gripper_open.dims(), [b, k]);
    assert_eq!(act.rtg.unwrap().dims(), [b, rcfg.dim]);
}

#[test]
fn the_gr1_variant_has_no_rtg_branch_and_still_acts() {
    let cfg = tiny().without_rtg();
    let device = Device::flex();
    let net = cfg.init(&device).unwrap();
    assert!(net.rtg_decoder.is_none());
    let batch = synthetic_batch(&cfg, 2, 0, &device);
    let (losses, out) = net.loss(&batch).unwrap();
    assert!(out.rtg.is_none() && losses.rtg.is_none());
    let act = net.act(&net.observations(&batch)).unwrap();
    assert!(act.rtg.is_none());
    assert_eq!(act.arm.dims()[0], 2);
}

#[test]
fn acting_on_a_window_matches_the_training_pass_at_its_newest_step() {
    // act() skips [IMAGE] queries and the older steps' heads; the RTG it predicts for the
    // newest step must be the training pass's, padding included.
    let cfg = tiny();
    let device = Device::flex();
    let net = cfg.init(&device).unwrap();
    let batch = synthetic_batch(&cfg, 2, 1, &device);
    let obs = net.observations(&batch);
    let act = net.act(&obs).unwrap();
    let (t, b) = (cfg.backbone.history, 2);
    let full = {
        let out = net.forward(&obs, &batch.chunks(), None).unwrap();
        out.rtg.unwrap().rtg
    };
    let d = full.dims()[2];
    let newest = full.slice([0..b, t - 1..t, 0..d]).reshape([b, d]);
    let diff = (newest - act.rtg.unwrap()).abs().max().into_scalar::<f32>();
    assert!(diff < 1e-4, "RTG at the newest step differs by {diff}");
}

#[test]
fn a_mismatched_input_is_an_error_not_a_panic() {
    let cfg = tiny();
    let device = Device::flex();
    let net = cfg.init(&device).unwrap();
    let batch = synthetic_batch(&cfg, 2, 0, &device);
    let mut obs: Observations = net.observations(&batch);
    obs.frames.pop();
    assert!(net.act(&obs).is_err());
    let mut bad = cfg.clone();
    bad.backbone.heads = 3;
    let err = bad.init(&device).unwrap_err().to_string();
    assert!(err.contains("backbone.heads"), "{err}");
    let mut bad = cfg.clone();
    bad.cameras[0].size = [90, 96];
    let err = bad.init(&device).unwrap_err().to_string();
    assert!(err.contains("cameras[0].size"), "{err}");
}

#[test]
fn hashed_words_are_stable_and_padded() {
    let cfg = tiny().text;
    let a = hash_words("Open the DRAWER", &cfg);
    let b = hash_words("open the drawer", &cfg);
    assert_eq!(a, b);
    assert_eq!(a.len(), cfg.max_words + 1);
    assert_eq!(a[0], reinbot_model::START_WORD);
    assert!(a[1..4].iter().all(|&i| i >= 2 && (i as usize) < cfg.vocab));
    assert!(a[4..].iter().all(|&i| i == reinbot_model::PAD_WORD));
    assert_eq!(hash_words("", &cfg)[1], reinbot_model::PAD_WORD);
}

/// Collects, for every float parameter that requires a gradient, its path and whether its
/// gradient is present and non-zero.
struct GradCheck<'a> {
    grads: &'a burn::tensor::Gradients,
    path: Vec<String>,
    missing: Vec<String>,
    checked: usize,
}

impl ModuleVisitor for GradCheck<'_> {
    fn enter_module(&mut self, name: &str, _: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _: &str, _: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        if !t.is_require_grad() {
            return;
        }
        self.checked += 1;
        let nonzero = t
            .grad(self.grads)
            .map(|g| g.abs().sum().into_scalar::<f32>() > 0.0)
            .unwrap_or(false);
        if !nonzero {
            self.missing.push(self.path.join("."));
        }
    }
}

#[test]
fn every_trainable_parameter_gets_a_nonzero_gradient() {
    for cfg in [tiny(), tiny().without_rtg()] {
        let device = Device::flex().autodiff();
        device.seed(7);
        let net = cfg.init(&device).unwrap();
        let batch = synthetic_batch(&cfg, 4, 1, &device);
        let (losses, _) = net.loss(&batch).unwrap();
        let grads = losses.total.backward();
        let mut check = GradCheck {
            grads: &grads,
            path: vec![],
            missing: vec![],
            checked: 0,
        };
        net.visit(&mut check);
        assert!(check.checked > 50, "only {} parameters seen", check.checked);
        assert!(
            check.missing.is_empty(),
            "no gradient reaches: {:?}",
            check.missing
        );
    }
}

#[test]
fn a_frozen_vit_gets_no_gradient_and_cached_features_give_the_same_loss() {
    let mut cfg = tiny();
    cfg.vision.frozen = true;
    let device = Device::flex().autodiff();
    device.seed(3);
    let net = cfg.init(&device).unwrap();
    let batch = synthetic_batch(&cfg, 2, 0, &device);
    // The same batch with the ViT's features precomputed.
    let mut cached = batch.clone();
    cached.frames = batch
        .frames
        .iter()
        .enumerate()
        .map(|(c, f)| net.precompute_features(f, c))
        .collect();
    let (a, _) = net.loss(&batch).unwrap();
    let (b, _) = net.loss(&cached).unwrap();
    let (a, b) = (
        a.total.into_scalar::<f32>(),
        b.total.clone().into_scalar::<f32>(),
    );
    assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    let (losses, _) = net.loss(&cached).unwrap();
    let grads = losses.total.backward();
    let vit_weight = net.vision.vit.clone();
    let mut frozen_with_grad = 0;
    struct Any<'a>(&'a burn::tensor::Gradients, &'a mut usize);
    impl ModuleVisitor for Any<'_> {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            if p.val().is_require_grad() || p.val().grad(self.0).is_some() {
                *self.1 += 1;
            }
        }
    }
    vit_weight.visit(&mut Any(&grads, &mut frozen_with_grad));
    assert_eq!(frozen_with_grad, 0);
}

#[test]
fn the_tiny_preset_overfits_a_fixed_batch() {
    let cfg = tiny();
    let device = Device::flex().autodiff();
    device.seed(5);
    let mut net = cfg.init(&device).unwrap();
    let batch = synthetic_batch(&cfg, 2, 1, &device);
    let mut opt = AdamWConfig::new()
        .with_epsilon(1e-8)
        .with_weight_decay(0.0)
        .init();
    let mut first = None;
    let mut last = f32::NAN;
    for step in 0..300 {
        device.seed(100 + step);
        let (losses, _) = net.loss(&batch).unwrap();
        let total = losses.total.clone().into_scalar::<f32>();
        first.get_or_insert(total);
        last = total;
        let grads = GradientsParams::from_grads(losses.total.backward(), &net);
        net = opt.step(2e-3, net, grads);
    }
    let first = first.unwrap();
    assert!(
        last <= 0.1 * first,
        "loss fell from {first} to {last}, less than 90%"
    );
}

#[test]
fn a_chunk_past_the_episode_end_is_not_read_by_the_style_encoder() {
    let cfg = tiny();
    let device = Device::flex();
    let net = cfg.init(&device).unwrap();
    let batch = synthetic_batch(&cfg, 2, 0, &device);
    let obs = net.observations(&batch);
    let chunks = batch.chunks();
    let out = net.forward(&obs, &chunks, None).unwrap();
    // Garbage in absent entries leaves the posterior unchanged.
    let [n, k, a] = chunks.arm.dims();
    let absent = chunks.present.clone().bool_not().float().reshape([n, k, 1]);
    let noise = Tensor::<3>::random([n, k, a], Distribution::Normal(0.0, 50.0), &device);
    let garbled = ActionChunk {
        arm: chunks.arm.clone() + noise * absent,
        ..chunks.clone()
    };
    assert!(chunks.noise.is_some());
    let out2 = net.forward(&obs, &garbled, None).unwrap();
    let (mu1, _) = out.actions.posterior.unwrap();
    let (mu2, _) = out2.actions.posterior.unwrap();
    let d = (mu1 - mu2).abs().max().into_scalar::<f32>();
    assert!(d < 1e-5, "posterior moved by {d}");
}

#[test]
fn the_rtg_loss_is_reported_on_the_raw_return_scale() {
    // Targets divided by s, predictions in the same units: L_RTG is the loss on the raw
    // returns, s² times the loss on the scaled ones, and λ·L_RTG is what the total adds.
    let cfg = tiny();
    let device = Device::flex();
    device.seed(3);
    let net = cfg.init(&device).unwrap();
    let mut batch = synthetic_batch(&cfg, 2, 1, &device);
    device.seed(4);
    let (unscaled, _) = net.loss(&batch).unwrap();
    batch.targets.rtg_scale = 4.0;
    device.seed(4);
    let (scaled, _) = net.loss(&batch).unwrap();
    let value = |l: &reinbot_model::Losses, k: &str| {
        l.values().into_iter().find(|(n, _)| *n == k).unwrap().1
    };
    let (r1, r4) = (value(&unscaled, "rtg"), value(&scaled, "rtg"));
    assert!((r4 - 16.0 * r1).abs() < 1e-4 * r4, "{r1} → {r4}");
    let lambda = cfg.loss.rtg as f32;
    assert!((value(&scaled, "rtg_weighted") - lambda * r4).abs() < 1e-6 * r4);
    let added = value(&scaled, "total") - value(&unscaled, "total");
    assert!(
        (added - lambda * (r4 - r1)).abs() < 1e-3 * added.abs().max(1.0),
        "{added}"
    );
}

#[test]
fn value_and_outcome_conditioning_read_the_true_value_in_training_and_the_predicted_one_when_acting()
 {
    use reinbot_model::config::RtgConditioning;
    let arm_of = |a: &reinbot_model::Act| a.arm.clone();
    let max_diff = |a: Tensor<3>, b: Tensor<3>| (a - b).abs().max().into_scalar::<f32>();
    let device = Device::flex();
    for &conditioning in RtgConditioning::ALL {
        let mut cfg = tiny();
        cfg.rtg.as_mut().unwrap().conditioning = conditioning;
        let (reads_value, outcome) = (
            conditioning.reads_value(),
            cfg.rtg.as_ref().unwrap().predicts_outcome(),
        );
        device.seed(5);
        let net = cfg.init(&device).unwrap();
        assert_eq!(net.rtg_value.is_some(), reads_value);
        let batch = synthetic_batch(&cfg, 2, 1, &device);
        assert_eq!(batch.targets.outcome.is_some(), outcome);
        let obs = net.observations(&batch);
        // Training: the decoder reads the true value (`value`, `outcome`) or ignores it.
        let target = batch
            .targets
            .value(conditioning)
            .or(batch.targets.rtg.as_ref())
            .unwrap()
            .clone();
        let a = net.forward(&obs, &batch.chunks(), Some(&target)).unwrap();
        let b = net
            .forward(&obs, &batch.chunks(), Some(&(target.clone() * 3.0 + 1.0)))
            .unwrap();
        let moved = max_diff(a.actions.arm, b.actions.arm);
        assert_eq!(
            moved > 1e-6,
            reads_value,
            "{conditioning}: training actions moved by {moved}"
        );
        // The head predicts the RTG vector, and the outcome only where it is read.
        let rtg = a.rtg.as_ref().unwrap();
        assert_eq!(rtg.rtg.dims()[2], cfg.rtg.as_ref().unwrap().dim);
        assert_eq!(
            rtg.outcome.as_ref().map(|o| o.dims()),
            outcome.then_some([2, cfg.backbone.history, 1])
        );
        let (losses, _) = net.loss(&batch).unwrap();
        assert_eq!(losses.outcome.is_some(), outcome);
        // Acting: no value is given; `act` is the decoder on the predicted one (on success
        // itself with `success`).
        let acted = net.act(&obs).unwrap();
        let predicted = net
            .forward(&obs, &batch.chunks(), None)
            .unwrap()
            .rtg
            .unwrap();
        let predicted = predicted.outcome.unwrap_or(predicted.rtg);
        let predicted = match conditioning {
            RtgConditioning::Success => predicted.ones_like(),
            _ => predicted,
        };
        let given = net.act_with_return(&obs, Some(predicted.clone())).unwrap();
        assert!(max_diff(arm_of(&acted), arm_of(&given)) < 1e-5);
        let steered = net
            .act_with_return(&obs, Some(predicted * 0.0 + 2.0))
            .unwrap();
        let moved = max_diff(arm_of(&acted), arm_of(&steered));
        assert_eq!(
            moved > 1e-6,
            reads_value,
            "{conditioning}: acting actions moved by {moved}"
        );
    }
}

#[test]
fn a_config_that_init_would_panic_or_run_out_of_memory_on_is_refused_by_name() {
    use reinbot_model::config::MAX_WEIGHTS;
    for p in reinbot_model::Preset::ALL {
        let cfg = ModelConfig::for_preset(*p);
        cfg.validate().unwrap();
        assert!(
            cfg.weight_bound() < MAX_WEIGHTS / 4.0,
            "{p}: {}",
            cfg.weight_bound()
        );
    }
    let field_of = |cfg: &ModelConfig| match cfg.validate() {
        Err(reinbot_model::ModelError::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    };
    // Found by the `checkpoint` fuzz target: zero resampler heads divided by zero in `init`.
    let mut cfg = tiny();
    cfg.resampler.heads = 0;
    assert_eq!(field_of(&cfg), "resampler.heads");
    let mut cfg = tiny();
    cfg.backbone.hidden = 0;
    assert_eq!(field_of(&cfg), "backbone.heads");
    let mut cfg = tiny();
    cfg.backbone.hidden = 1 << 20;
    cfg.backbone.heads = 1;
    assert_eq!(field_of(&cfg), "backbone / vision / text sizes");
    let mut cfg = tiny();
    cfg.text.vocab = usize::MAX;
    assert_eq!(field_of(&cfg), "backbone / vision / text sizes");
}

#[test]
fn success_trains_exactly_as_outcome() {
    // `success` differs from `outcome` only when acting: the same head, the same embedding and
    // the same training value (compared structurally: a seeded comparison of two inits would
    // race the other tests for the device's RNG).
    use reinbot_model::config::RtgConditioning::{Outcome, Success};
    let device = Device::flex();
    let mut cfg = tiny();
    let with = |c| {
        let mut r = cfg.rtg.clone().unwrap();
        r.conditioning = c;
        r
    };
    let (o, s) = (with(Outcome), with(Success));
    assert_eq!(
        (o.head_dim(), o.value_dim(), o.predicts_outcome()),
        (s.head_dim(), s.value_dim(), s.predicts_outcome())
    );
    cfg.rtg = Some(s);
    let batch = synthetic_batch(&cfg, 2, 1, &device);
    let (a, b) = (
        batch.targets.value(Outcome).unwrap(),
        batch.targets.value(Success).unwrap(),
    );
    assert_eq!(a.to_data(), b.to_data());
    assert_eq!(
        a.to_data(),
        batch.targets.outcome.as_ref().unwrap().to_data()
    );
}

#[test]
fn without_hidden_to_actions_the_action_loss_does_not_reach_the_rtg_decoder() {
    for hidden_to_actions in [true, false] {
        let mut cfg = tiny();
        cfg.rtg.as_mut().unwrap().hidden_to_actions = hidden_to_actions;
        let device = Device::flex().autodiff();
        device.seed(7);
        let net = cfg.init(&device).unwrap();
        let batch = synthetic_batch(&cfg, 4, 1, &device);
        let (losses, _) = net.loss(&batch).unwrap();
        let grads = losses.arm.backward();
        let mut check = GradCheck {
            grads: &grads,
            path: vec![],
            missing: vec![],
            checked: 0,
        };
        net.rtg_decoder.as_ref().unwrap().visit(&mut check);
        let reached = check.checked - check.missing.len();
        assert!(check.checked > 0);
        assert_eq!(
            reached > 0,
            hidden_to_actions,
            "hidden_to_actions = {hidden_to_actions}: the arm loss reached {reached} of {} RTG decoder parameters",
            check.checked
        );
    }
}

#[test]
fn a_detached_rtg_decoder_sends_no_gradient_into_the_backbone() {
    for detach in [false, true] {
        let mut cfg = tiny();
        cfg.rtg.as_mut().unwrap().detach_backbone = detach;
        let device = Device::flex().autodiff();
        device.seed(7);
        let net = cfg.init(&device).unwrap();
        let batch = synthetic_batch(&cfg, 4, 1, &device);
        let (losses, _) = net.loss(&batch).unwrap();
        let grads = losses.rtg.unwrap().backward();
        let reached = |module: &dyn Fn(&mut GradCheck<'_>)| {
            let mut check = GradCheck {
                grads: &grads,
                path: vec![],
                missing: vec![],
                checked: 0,
            };
            module(&mut check);
            assert!(check.checked > 0);
            check.checked - check.missing.len()
        };
        let backbone = reached(&|c| net.backbone.visit(c));
        assert_eq!(
            backbone > 0,
            !detach,
            "detach_backbone = {detach}: the RTG loss reached {backbone} backbone parameters"
        );
        // The RTG decoder itself still learns.
        assert!(reached(&|c| net.rtg_decoder.as_ref().unwrap().visit(c)) > 0);
    }
}

#[test]
fn a_checkpoint_config_from_before_hidden_to_actions_reads_as_the_paper() {
    let cfg = tiny();
    let mut json = serde_json::to_value(&cfg).unwrap();
    json["rtg"]
        .as_object_mut()
        .unwrap()
        .remove("hidden_to_actions")
        .unwrap();
    let read: ModelConfig = serde_json::from_value(json).unwrap();
    assert!(read.rtg.as_ref().unwrap().hidden_to_actions);
    assert_eq!(read, cfg);
}

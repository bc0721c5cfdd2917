//! The speed paths compute what the plain paths compute: data-parallel shards give the whole
//! batch's losses and gradients, the host attention kernel of `act` gives the manual attention's
//! actions, and acting in shards gives the whole batch's actions.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;
use reinbot_model::LanguageInput;
use reinbot_model::Observations;
use reinbot_model::{ModelConfig, synthetic_batch};
use reinbot_model::{StepPlan, act_in_shards, loss_and_gradients};

/// Tiny, with the image decoder and every head on, and no dropout, so that one thread and two
/// draw no random numbers that could differ.
fn config() -> ModelConfig {
    let mut cfg = ModelConfig::for_preset(reinbot_model::Preset::Tiny);
    cfg.backbone.dropout = 0.0;
    cfg
}

/// Largest |a − b| over every parameter's gradient, and the largest |a|.
struct GradDiff<'a> {
    a: &'a GradientsParams,
    b: &'a GradientsParams,
    max_diff: f32,
    max_abs: f32,
    compared: usize,
}

impl ModuleVisitor for GradDiff<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let (Some(a), Some(b)) = (self.a.get::<D>(param.id), self.b.get::<D>(param.id)) else {
            assert!(
                self.a.get::<D>(param.id).is_none() && self.b.get::<D>(param.id).is_none(),
                "a parameter has a gradient on one path only"
            );
            return;
        };
        self.compared += 1;
        let d = (a.clone() - b).abs().max().into_scalar::<f32>();
        self.max_diff = self.max_diff.max(d);
        self.max_abs = self.max_abs.max(a.abs().max().into_scalar::<f32>());
    }
}

#[test]
fn shards_and_micro_batches_sum_to_the_whole_batchs_losses_and_gradients() {
    let cfg = config();
    let device = Device::flex().autodiff();
    device.seed(4);
    let net = cfg.init(&device).unwrap();
    // 5 windows: shards of 2 and 3, so a per-shard mean would be wrong; one padded step each.
    let batch = synthetic_batch(&cfg, 5, 1, &device);
    let whole = loss_and_gradients(&net, &batch, &StepPlan::threads(1), 0).unwrap();
    let (plain, _) = net.loss(&batch).unwrap();
    for ((name, a), (_, b)) in whole.values.iter().zip(plain.values()) {
        assert!(
            (a - b).abs() <= 1e-6 * b.abs().max(1.0),
            "{name}: {a} vs {b}"
        );
    }
    let plans = [(2, None), (3, None), (1, Some(2)), (2, Some(1))];
    for (shards, micro_batch) in plans {
        let plan = StepPlan {
            micro_batch,
            ..StepPlan::threads(shards)
        };
        let split = loss_and_gradients(&net, &batch, &plan, 0).unwrap();
        assert_eq!(split.values.len(), whole.values.len());
        for ((name, a), (_, b)) in split.values.iter().zip(&whole.values) {
            assert!(
                (a - b).abs() <= 1e-5 * b.abs().max(1.0),
                "{plan:?}, {name}: {a} vs {b}"
            );
        }
        let mut diff = GradDiff {
            a: &split.grads,
            b: &whole.grads,
            max_diff: 0.0,
            max_abs: 0.0,
            compared: 0,
        };
        net.visit(&mut diff);
        assert!(diff.compared > 50, "compared {} gradients", diff.compared);
        assert!(
            diff.max_diff <= 1e-5 * diff.max_abs.max(1.0),
            "{plan:?}: gradients differ by {} (largest {})",
            diff.max_diff,
            diff.max_abs
        );
    }
}

#[test]
fn the_host_attention_kernel_when_acting_gives_the_manual_attentions_actions() {
    let cfg = config();
    let device = Device::flex().autodiff();
    device.seed(5);
    let net = cfg.init(&device).unwrap();
    let batch = synthetic_batch(&cfg, 3, 1, &device);
    let obs = net.observations(&batch);
    // On the autodiff device every attention takes the manual path (scores, mask, softmax)...
    let manual = net.act(&obs).unwrap();
    // ...on the plain backend the host kernel (`attention_kernel`), on the same observations.
    let plain_obs = Observations {
        language: match &obs.language {
            LanguageInput::Words(w) => LanguageInput::Words(w.clone().inner()),
            LanguageInput::Features(f) => LanguageInput::Features(f.clone().inner()),
        },
        state_arm: obs.state_arm.clone().inner(),
        gripper_open: obs.gripper_open.clone().inner(),
        scene: obs.scene.clone().map(|s| s.inner()),
        frames: obs.frames.iter().map(|f| f.clone().inner()).collect(),
        valid: obs.valid.clone().inner(),
    };
    let fused = net.valid().act(&plain_obs).unwrap();
    let [b, k, arm] = manual.arm.dims();
    assert_close(
        manual.arm.inner().reshape([b, k * arm]),
        fused.arm.reshape([b, k * arm]),
        "arm",
    );
    assert_close(manual.gripper_open.inner(), fused.gripper_open, "gripper");
    assert_close(manual.rtg.unwrap().inner(), fused.rtg.unwrap(), "rtg");
}

fn assert_close(a: Tensor<2>, b: Tensor<2>, what: &str) {
    let a = a.into_data().try_to_vec::<f32>().unwrap();
    let b = b.into_data().try_to_vec::<f32>().unwrap();
    assert_eq!(a.len(), b.len(), "{what}: sizes differ");
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() <= 1e-5, "{what}: {x} vs {y}");
    }
}

#[test]
fn acting_in_shards_gives_the_whole_batchs_actions() {
    let cfg = config();
    let device = Device::flex();
    device.seed(6);
    let net = cfg.init(&device).unwrap();
    // 5 slots over 2 and 3 threads: parts of unequal size; one padded step each.
    let obs = net.observations(&synthetic_batch(&cfg, 5, 1, &device));
    let whole = net.act(&obs).unwrap();
    let [b, k, arm] = whole.arm.dims();
    for shards in [2, 3] {
        let split = act_in_shards(&net, &obs, shards).unwrap();
        assert_close(
            whole.arm.clone().reshape([b, k * arm]),
            split.arm.reshape([b, k * arm]),
            "arm",
        );
        assert_close(whole.gripper_open.clone(), split.gripper_open, "gripper");
        assert_close(whole.rtg.clone().unwrap(), split.rtg.unwrap(), "rtg");
    }
}

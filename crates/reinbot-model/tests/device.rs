//! The network on a GPU backend agrees with the CPU: a forward pass, a training step and `act`
//! within 1e-4 relative, checkpoints written on either load and act on the other, and a step
//! split over two devices (the same adapter twice) is the one-device step. Built with
//! `--features reinbot-model/wgpu` (or `vulkan`). CI runs it on Mesa's llvmpipe through wgpu's
//! OpenGL backend, a GPU device on the CPU (Mesa's Vulkan one, lavapipe, crashes compiling the
//! SPIR-V of Burn's matrix multiply: docs/gpu.md). `REINBOT_TEST_DEVICE` picks the device
//! (default `wgpu`).
#![cfg(feature = "wgpu")]

use burn::optim::AdamWConfig;
use burn::prelude::*;
use reinbot_core::DeviceSpec;
use reinbot_model::checkpoint;
use reinbot_model::{ModelConfig, ReinboT, StepPlan, TrainBatch, loss_and_gradients, move_to};

fn gpu_spec() -> DeviceSpec {
    let name = std::env::var("REINBOT_TEST_DEVICE").unwrap_or_else(|_| "wgpu".into());
    name.parse().expect("REINBOT_TEST_DEVICE names a device")
}

/// The GPU device, or `None` (the test skips, saying why) off CI on a machine without one; on
/// CI (`CI` set, `.ci/run` installs the software device) its absence fails the test.
fn gpu() -> Option<Device> {
    match reinbot_model::device::open(gpu_spec()) {
        Ok(device) => Some(device),
        Err(e) => {
            let why = format!(
                "{e}\nThe device tests need a GPU device; without a GPU, Mesa's llvmpipe is one \
                 through OpenGL (Debian: `apt install -t bookworm-backports libegl-mesa0 \
                 libgl1-mesa-dri`, what .ci/run installs)"
            );
            assert!(std::env::var_os("CI").is_none(), "{why}");
            eprintln!("skipping: {why}");
            None
        }
    }
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

/// Largest |a − b| / max(|b|, 1): relative for large values, absolute near zero.
fn max_rel(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1.0))
        .fold(0.0, f32::max)
}

fn assert_close(what: &str, a: &[f32], b: &[f32]) {
    let d = max_rel(a, b);
    assert!(d <= 1e-4, "{what}: GPU and CPU differ by {d:e} (relative)");
}

/// The tiny network with cameras, its weights drawn on the CPU (autodiff: `.valid()` for the
/// inference copy).
fn tiny() -> (ModelConfig, ReinboT) {
    let cfg = ModelConfig::for_preset(reinbot_model::Preset::Tiny);
    let cpu = Device::flex().autodiff();
    cpu.seed(7);
    let net = cfg.init(&cpu).unwrap();
    (cfg, net)
}

fn act_values(net: &ReinboT, batch: &TrainBatch) -> Vec<f32> {
    let act = net.act(&net.observations(batch)).unwrap();
    let mut v = values(act.arm);
    v.extend(values(act.gripper_open));
    v.extend(values(act.rtg.unwrap()));
    v
}

fn loss_values(net: &ReinboT, batch: &TrainBatch) -> Vec<f32> {
    let (losses, _) = net.loss(batch).unwrap();
    losses.values().into_iter().map(|(_, v)| v).collect()
}

#[test]
fn a_forward_pass_and_act_on_the_gpu_agree_with_the_cpu() {
    let (cfg, net) = tiny();
    let net = net.valid();
    let Some(gpu) = gpu() else { return };
    let batch = reinbot_model::synthetic_batch(&cfg, 3, 1, &Device::flex());
    let on_gpu = move_to(net.clone(), &gpu);
    let gpu_batch = batch.to_device(&gpu);
    assert_close(
        "loss terms",
        &loss_values(&on_gpu, &gpu_batch),
        &loss_values(&net, &batch),
    );
    assert_close(
        "act (arm chunk, RTG)",
        &act_values(&on_gpu, &gpu_batch),
        &act_values(&net, &batch),
    );
}

/// One AdamW step of `net` on `batch` (on the network's device) under `plan`: the loss terms
/// before and the loss terms after.
fn step(net: ReinboT, batch: &TrainBatch, plan: &StepPlan) -> (Vec<f32>, Vec<f32>) {
    let mut opt = AdamWConfig::new().with_epsilon(1e-8).init();
    let before = loss_and_gradients(&net, batch, plan, 3).unwrap();
    let net = opt.step(1e-3, net, before.grads);
    let after = loss_values(&net.valid(), &batch_without_grad(batch));
    (before.values.into_iter().map(|(_, v)| v).collect(), after)
}

/// The batch on the plain device of its autodiff one (inference after the step).
fn batch_without_grad(batch: &TrainBatch) -> TrainBatch {
    let device = batch.targets.valid.device().inner();
    batch.to_device(&device)
}

#[test]
fn a_training_step_on_the_gpu_is_the_cpus_and_two_devices_split_it_alike() {
    let (cfg, net) = tiny();
    let cpu = Device::flex().autodiff();
    let Some(gpu) = gpu() else { return };
    let gpu = gpu.autodiff();
    let batch = reinbot_model::synthetic_batch(&cfg, 4, 1, &cpu);
    let one_thread = StepPlan::threads(1);
    let (cpu_before, cpu_after) = step(move_to(net.clone(), &cpu), &batch, &one_thread);
    let gpu_batch = batch.to_device(&gpu);
    let (gpu_before, gpu_after) = step(move_to(net.clone(), &gpu), &gpu_batch, &one_thread);
    assert_close("loss before the step", &gpu_before, &cpu_before);
    assert_close("loss after the step", &gpu_after, &cpu_after);
    // The step moved the network: the comparison after it tests the update, not a no-op.
    assert!(max_rel(&cpu_after, &cpu_before) > 1e-4);

    // Two shards, one per listed device (the same adapter twice), gradients summed on the first.
    let two = StepPlan {
        devices: vec![gpu.clone(), gpu.clone()],
        ..StepPlan::threads(1)
    };
    let (split_before, split_after) = step(move_to(net, &gpu), &gpu_batch, &two);
    assert_close("two-device loss before", &split_before, &gpu_before);
    assert_close("two-device loss after", &split_after, &gpu_after);
}

#[test]
fn a_checkpoint_written_on_one_device_loads_and_acts_on_the_other() {
    let (cfg, net) = tiny();
    let net = net.valid();
    let Some(gpu) = gpu() else { return };
    let dir = tempfile::tempdir().unwrap();
    let batch = reinbot_model::synthetic_batch(&cfg, 2, 1, &Device::flex());
    let expected = act_values(&net, &batch);

    let from_gpu = dir.path().join("from-gpu");
    checkpoint::save(
        &move_to(net.clone(), &gpu),
        &serde_json::Value::Null,
        &[],
        &from_gpu,
    )
    .unwrap();
    let on_cpu = checkpoint::load(&from_gpu, &Device::flex()).unwrap();
    assert_eq!(act_values(&on_cpu, &batch), expected, "GPU → CPU is exact");

    let from_cpu = dir.path().join("from-cpu");
    checkpoint::save(&net, &serde_json::Value::Null, &[], &from_cpu).unwrap();
    let on_gpu = checkpoint::load(&from_cpu, &gpu).unwrap();
    assert_close(
        "CPU checkpoint acting on the GPU",
        &act_values(&on_gpu, &batch.to_device(&gpu)),
        &expected,
    );
}

//! `reinbot-lab bench model`: the network's training step and control step per preset, and, with
//! `--compare-torch`, the same benchmark of its PyTorch twin (`bench/torch_twin/twin.py`) run in
//! the same command, with the speed ratio.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use reinbot_core::Preset;
use reinbot_model::ModelConfig;
use reinbot_model::bench::{
    MatmulRate, ModelBench, bench_model, control_step_matmuls, matmul_rate,
};
use serde::Deserialize;

#[derive(Args, Debug)]
pub struct ModelArgs {
    /// Presets to time.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "tiny,small,paper"
    )]
    presets: Vec<Preset>,
    /// Training batch size.
    #[arg(long, default_value_t = 8)]
    batch: usize,
    /// Data-parallel shards of the training step (one thread each); one shard is timed too.
    #[arg(long, default_value_t = 2)]
    shards: usize,
    /// Windows per forward pass within a shard (gradients summed; bounds memory).
    #[arg(long)]
    micro_batch: Option<usize>,
    #[arg(long, default_value_t = 5)]
    train_steps: usize,
    #[arg(long, default_value_t = 10)]
    infer_steps: usize,
    /// Also run the PyTorch twin with the same settings (both of its attention paths) and
    /// print the speed ratios.
    #[arg(long)]
    compare_torch: bool,
    /// Python with torch for `--compare-torch` (`bench/torch_twin/setup.sh` makes this one).
    #[arg(
        long,
        env = "REINBOT_TORCH_PYTHON",
        default_value = "bench/torch_twin/.venv/bin/python"
    )]
    python: PathBuf,
    /// The twin's script.
    #[arg(long, default_value = "bench/torch_twin/twin.py")]
    twin: PathBuf,
    /// Also time, per preset, the matrix products a batched control step for this many
    /// environments is made of, beside a 1024³ product: how near the network's shapes come to
    /// the best the CPU kernels do on this machine (GFLOP/s).
    #[arg(long)]
    matmul_envs: Option<usize>,
    /// Devices to time on, each preset on each (cpu, wgpu[:N], vulkan[:N], cuda[:N]); the
    /// first is the baseline of the `vs first` column.
    #[arg(long, value_delimiter = ',', default_value = "cpu")]
    device: Vec<reinbot_core::DeviceSpec>,
    /// The torch device `--compare-torch` times the twin on (cpu, cuda, cuda:1).
    #[arg(long, default_value = "cpu")]
    torch_device: String,
    #[arg(long)]
    json: bool,
}

/// The fields of the twin's JSON that are compared.
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
struct TorchRow {
    preset: String,
    train_step_ms: f64,
    infer_ms: f64,
    infer_reencode_ms: f64,
}

#[derive(Deserialize)]
struct TorchReport {
    results: Vec<TorchRow>,
}

/// The twin's fastest run of each measure for one preset, over its attention paths.
#[derive(Debug, Clone, serde::Serialize)]
struct TorchBest {
    train_step_ms: f64,
    train_attention: String,
    infer_ms: f64,
    infer_attention: String,
}

fn run_twin(args: &ModelArgs, preset: Preset, threads: usize) -> Result<TorchBest> {
    let twin = crate::python_peer::Peer {
        flag: "--compare-torch",
        name: "PyTorch twin",
        script_flag: "--twin",
        setup: "bench/torch_twin/setup.sh",
    };
    let mut best: Option<TorchBest> = None;
    for attention in ["sdpa", "manual"] {
        let report: TorchReport = twin.run(
            &args.python,
            &args.twin,
            &[
                "--json".into(),
                "--preset".into(),
                preset.name().into(),
                "--attn".into(),
                attention.into(),
                "--batch".into(),
                args.batch.to_string(),
                "--train-steps".into(),
                args.train_steps.max(1).to_string(),
                "--infer-steps".into(),
                args.infer_steps.max(1).to_string(),
                "--threads".into(),
                threads.to_string(),
                "--device".into(),
                args.torch_device.clone(),
            ],
        )?;
        let row = report
            .results
            .into_iter()
            .next()
            .context("the PyTorch twin reported no result")?;
        let b = best.get_or_insert(TorchBest {
            train_step_ms: f64::INFINITY,
            train_attention: String::new(),
            infer_ms: f64::INFINITY,
            infer_attention: String::new(),
        });
        if row.train_step_ms < b.train_step_ms {
            b.train_step_ms = row.train_step_ms;
            b.train_attention = attention.into();
        }
        if row.infer_ms < b.infer_ms {
            b.infer_ms = row.infer_ms;
            b.infer_attention = attention.into();
        }
    }
    best.context("no twin run")
}

fn print_header(compare: bool) {
    print!(
        "{:<9} {:<6} {:>10} {:>6} {:>9} {:>9} {:>7} {:>6} {:>8} {:>9} {:>9} {:>8}",
        "device",
        "preset",
        "trainable",
        "shards",
        "train ms",
        "1-shard",
        "speedup",
        "cores",
        "peak MiB",
        "infer ms",
        "re-encode",
        "vs first"
    );
    if compare {
        print!(
            " {:>9} {:>7} {:>9} {:>7}",
            "torch tr", "vs torch", "torch inf", "vs torch"
        );
    }
    println!();
}

/// One row; `first` is the same preset on the first device (train and act speed ratios).
fn print_row(
    device: reinbot_core::DeviceSpec,
    r: &ModelBench,
    first: Option<&ModelBench>,
    torch: Option<&TorchBest>,
) {
    let vs_first = first.map_or("-".to_string(), |f| {
        format!(
            "{:.2}/{:.2}",
            f.train_step_ms / r.train_step_ms,
            f.infer_ms / r.infer_ms
        )
    });
    print!(
        "{:<9} {:<6} {:>10} {:>6} {:>9.1} {:>9.1} {:>6.2}x {:>6.2} {:>8.0} {:>9.2} {:>9.2} {:>8}",
        device.to_string(),
        r.preset,
        r.trainable_params,
        r.shards,
        r.train_step_ms,
        r.train_step_ms_one_shard,
        r.shard_speedup,
        r.train_cores_busy,
        r.peak_rss_mib,
        r.infer_ms,
        r.infer_reencode_ms,
        vs_first
    );
    if let Some(t) = torch {
        print!(
            " {:>9.1} {:>7.2}x {:>9.2} {:>7.2}x",
            t.train_step_ms,
            t.train_step_ms / r.train_step_ms,
            t.infer_ms,
            t.infer_ms / r.infer_ms
        );
    }
    println!();
}

/// reinbot's fields at the top level (what bench/torch_twin/compare.py reads), the device,
/// the ratios to the first device and the twin's beside them.
fn json_row(
    device: reinbot_core::DeviceSpec,
    r: &ModelBench,
    first: Option<&ModelBench>,
    torch: Option<&TorchBest>,
) -> Result<serde_json::Value> {
    let mut row = serde_json::to_value(r)?;
    let map = row.as_object_mut().context("a bench row is an object")?;
    map.insert("device".into(), device.to_string().into());
    if let Some(f) = first {
        map.insert(
            "train_speed_vs_first".into(),
            (f.train_step_ms / r.train_step_ms).into(),
        );
        map.insert(
            "control_speed_vs_first".into(),
            (f.infer_ms / r.infer_ms).into(),
        );
    }
    if let Some(t) = torch {
        map.insert("torch".into(), serde_json::to_value(t)?);
        map.insert(
            "train_speed_vs_torch".into(),
            (t.train_step_ms / r.train_step_ms).into(),
        );
        map.insert(
            "control_speed_vs_torch".into(),
            (t.infer_ms / r.infer_ms).into(),
        );
    }
    Ok(row)
}

pub fn run(args: ModelArgs) -> Result<()> {
    let threads = rayon::current_num_threads();
    if !args.json {
        print_header(args.compare_torch);
    }
    let mut rows = Vec::new();
    let mut on_first: Vec<ModelBench> = Vec::new();
    for (d, spec) in args.device.iter().enumerate() {
        let device = reinbot_model::device::open(*spec)?;
        for (i, p) in args.presets.iter().enumerate() {
            let cfg = ModelConfig::for_preset(*p);
            let r = bench_model(
                &device,
                &cfg,
                args.batch,
                args.shards,
                args.micro_batch,
                args.train_steps.max(1),
                args.infer_steps.max(1),
            )?;
            // The twin runs once per preset, beside the first device's row.
            let torch = if args.compare_torch && d == 0 {
                Some(run_twin(&args, *p, threads)?)
            } else {
                None
            };
            let first = (d > 0).then(|| &on_first[i]);
            if !args.json {
                print_row(*spec, &r, first, torch.as_ref());
            }
            let row = json_row(*spec, &r, first, torch.as_ref())?;
            rows.push(row);
            if d == 0 {
                on_first.push(r);
            }
        }
    }
    let matmuls: Vec<(Preset, Vec<MatmulRate>)> = match args.matmul_envs {
        Some(envs) => args
            .presets
            .iter()
            .map(|p| {
                let cfg = ModelConfig::for_preset(*p);
                let rates = control_step_matmuls(&cfg, envs)
                    .into_iter()
                    .map(|[m, k, n]| matmul_rate(m, k, n, 5))
                    .collect();
                (*p, rates)
            })
            .collect(),
        None => Vec::new(),
    };
    if !args.json {
        for (p, rates) in &matmuls {
            let shapes: Vec<String> = rates
                .iter()
                .map(|r| {
                    let [m, k, n] = r.shape;
                    format!("[{m}×{k}]·[{k}×{n}] {:.1}", r.gflops)
                })
                .collect();
            println!(
                "{} matrix products, GFLOP/s ({} envs; the last is the square baseline): {}",
                p.name(),
                args.matmul_envs.unwrap_or_default(),
                shapes.join(", ")
            );
        }
    }
    if args.json {
        let matmuls: serde_json::Map<String, serde_json::Value> = matmuls
            .iter()
            .map(|(p, r)| Ok((p.name().to_string(), serde_json::to_value(r)?)))
            .collect::<Result<_>>()?;
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "devices": args.device.iter().map(ToString::to_string).collect::<Vec<_>>(),
                "threads": threads,
                "results": rows,
                "matmuls": matmuls,
            }))?
        );
    } else if args.compare_torch {
        println!(
            "vs torch: PyTorch's time over reinbot's (above 1: reinbot faster), against the faster of the twin's two attention paths; {threads} threads each"
        );
    }
    if !args.json && args.device.len() > 1 {
        println!(
            "vs first: the first device's train-step and act times over this row's (above 1: this device faster)"
        );
    }
    Ok(())
}

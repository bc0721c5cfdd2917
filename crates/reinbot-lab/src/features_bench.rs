//! `reinbot-lab bench features`: training with a frozen pretrained ViT whose features are
//! encoded every step, cached in memory, or read from the on-disk store (`reinbot features`),
//! on datasets of different sizes. Each run is a process of its own, so that its peak memory
//! is its own; the encoded-every-step run is the baseline of the ratios.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;
use reinbot_core::Preset;
use reinbot_train::TrainConfig;
use reinbot_train::feature_store::{FeatureDtype, write_store};
use serde::{Deserialize, Serialize};

#[derive(Args)]
pub struct FeaturesBenchArgs {
    /// The frozen encoder: a ViT-MAE folder (as for `reinbot train --vision-weights`).
    #[arg(long, value_name = "DIR")]
    vision_weights: PathBuf,
    /// Rewarded datasets, comma-separated (e.g. one recipe collected at two sizes).
    #[arg(long, value_delimiter = ',', required = true)]
    datasets: Vec<PathBuf>,
    #[arg(long, value_enum, default_value_t = Preset::Small)]
    preset: Preset,
    #[arg(long, default_value_t = 8)]
    batch: usize,
    /// Steps per run: enough that the cache meets most frames.
    #[arg(long, default_value_t = 100)]
    steps: usize,
    #[arg(long, value_enum, default_value_t)]
    dtype: FeatureDtype,
    #[arg(long, default_value = "runs/bench-features")]
    scratch: PathBuf,
    #[arg(long)]
    json: bool,
}

/// Where a run's frame features come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Source {
    /// Through the frozen ViT at every step.
    Encoded,
    /// Through the ViT once per frame, then from memory.
    Cached,
    /// From the dataset's memory-mapped store.
    Stored,
}

/// What one run's process reports.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunReport {
    samples_per_s: f64,
    peak_rss_mib: f64,
    /// Anonymous resident memory at the end (the cache at its fullest; mapped store pages are
    /// file-backed and the kernel may drop them).
    anon_mib: f64,
}

#[derive(Debug, Clone, Serialize)]
struct Row {
    dataset: PathBuf,
    frames: usize,
    source: Source,
    samples_per_s: f64,
    /// samples/s over the encoded-every-step run's on the same dataset.
    speedup: f64,
    peak_rss_mib: f64,
    anon_mib: f64,
    store_mb: f64,
    store_write_s: f64,
}

pub fn run(args: &FeaturesBenchArgs) -> Result<()> {
    std::fs::create_dir_all(&args.scratch)?;
    let mut rows = Vec::new();
    if !args.json {
        println!(
            "{:<28} {:>7} {:>8} {:>10} {:>8} {:>9} {:>9} {:>9} {:>8}",
            "dataset",
            "frames",
            "features",
            "samples/s",
            "ratio",
            "peak MiB",
            "anon MiB",
            "store MB",
            "write s"
        );
    }
    for (d, dataset) in args.datasets.iter().enumerate() {
        let cfg = config(args, dataset, &args.scratch.join(format!("run-{d}")))?;
        let started = std::time::Instant::now();
        let meta = write_store(&cfg, args.dtype, reinbot_core::DeviceSpec::CPU, &|_, _| {})?;
        let store_write_s = started.elapsed().as_secs_f64();
        let frames: usize = meta.frames.iter().sum();
        let store_mb = (frames * meta.cameras.len() * meta.tokens * meta.width) as f64
            * args.dtype.bytes() as f64
            / 1e6;
        let mut baseline = None;
        for source in [Source::Encoded, Source::Cached, Source::Stored] {
            let r = child_run(&cfg, source, &args.scratch.join(format!("config-{d}.toml")))?;
            let base = *baseline.get_or_insert(r.samples_per_s);
            let row = Row {
                dataset: dataset.clone(),
                frames,
                source,
                samples_per_s: r.samples_per_s,
                speedup: r.samples_per_s / base,
                peak_rss_mib: r.peak_rss_mib,
                anon_mib: r.anon_mib,
                store_mb,
                store_write_s,
            };
            if !args.json {
                println!(
                    "{:<28} {:>7} {:>8} {:>10.2} {:>7.2}x {:>9.0} {:>9.0} {:>9.1} {:>8.1}",
                    row.dataset.display().to_string(),
                    row.frames,
                    format!("{source:?}").to_lowercase(),
                    row.samples_per_s,
                    row.speedup,
                    row.peak_rss_mib,
                    row.anon_mib,
                    row.store_mb,
                    row.store_write_s
                );
            }
            rows.push(row);
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    }
    Ok(())
}

/// The run config of the benchmark on `dataset`: the preset fitted to the data and to the
/// encoder, a fixed number of steps, no checkpoints, no augmentation (cached and stored
/// features are of unshifted frames), little validation.
fn config(args: &FeaturesBenchArgs, dataset: &Path, out: &Path) -> Result<TrainConfig> {
    let ds = reinbot_data::lerobot::LeRobotDataset::open(dataset)
        .with_context(|| format!("opening {}", dataset.display()))?;
    let mut cfg = TrainConfig::for_preset(args.preset, dataset, out);
    cfg.fit_to_dataset(&ds)?;
    cfg.use_encoders(Some(&args.vision_weights), None)?;
    cfg.data.augment = false;
    cfg.optim.batch = args.batch;
    cfg.optim.max_steps = Some(args.steps);
    cfg.checkpoint_every = usize::MAX;
    cfg.val_every = usize::MAX;
    cfg.val_windows = args.batch;
    Ok(cfg)
}

/// Runs `cfg` with features from `source` in a child process (this binary's hidden
/// `bench features-run`) and reads its report.
fn child_run(cfg: &TrainConfig, source: Source, config_path: &Path) -> Result<RunReport> {
    let mut cfg = cfg.clone();
    cfg.data.feature_cache = source == Source::Cached;
    cfg.data.feature_store = source == Source::Stored;
    let _ = std::fs::remove_dir_all(&cfg.out);
    std::fs::write(config_path, cfg.to_toml())?;
    let out = std::process::Command::new(std::env::current_exe()?)
        .args(["bench", "features-run", "--config"])
        .arg(config_path)
        .output()?;
    anyhow::ensure!(
        out.status.success(),
        "the {source:?} run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&cfg.out);
    Ok(serde_json::from_slice(&out.stdout)?)
}

/// The child: one training run, its report as JSON on stdout.
pub fn run_one(config: &Path) -> Result<()> {
    let cfg = TrainConfig::from_toml(config)?;
    let s = reinbot_train::train(&cfg, &Default::default())?;
    let report = RunReport {
        samples_per_s: s.samples_per_s,
        peak_rss_mib: reinbot_model::bench::peak_rss_mib(),
        anon_mib: anon_mib()?,
    };
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

/// `RssAnon` of /proc/self/status in MiB.
fn anon_mib() -> Result<f64> {
    let status = std::fs::read_to_string("/proc/self/status")?;
    let kb = status
        .lines()
        .find_map(|l| l.strip_prefix("RssAnon:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .context("no RssAnon in /proc/self/status")?;
    Ok(kb / 1024.0)
}

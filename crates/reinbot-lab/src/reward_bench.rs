//! `reinbot-lab bench reward`: the reward pass's throughput, and the Python reference
//! (scikit-image, OpenCV) on the same frames in the same command.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use reinbot_reward::dataset::bench;

#[derive(Args)]
pub struct RewardBenchArgs {
    /// A dataset with cameras; `--compare-python` needs it rewarded (it reads the sub-goals).
    dir: PathBuf,
    /// The first this many episodes.
    #[arg(long, default_value_t = 40)]
    episodes: usize,
    /// Also run the Python reference (`bench/reward_reference/reference.py`) on the same frames,
    /// one thread, and print the per-core ratio.
    #[arg(long)]
    compare_python: bool,
    /// Python with scikit-image, OpenCV and pyarrow (`bench/reward_reference/setup.sh` makes it).
    #[arg(
        long,
        env = "REINBOT_REFERENCE_PYTHON",
        default_value = "bench/reward_reference/.venv/bin/python"
    )]
    python: PathBuf,
    /// The reference script.
    #[arg(long, default_value = "bench/reward_reference/reference.py")]
    reference: PathBuf,
    /// Timed passes of each side; the fastest counts.
    #[arg(long, default_value_t = 2)]
    repeats: usize,
    #[arg(long)]
    json: bool,
}

/// What the Python reference prints with `--json` (the fields compared).
#[derive(serde::Deserialize, serde::Serialize)]
struct ReferenceReport {
    frames: usize,
    frames_per_s: f64,
    versions: serde_json::Value,
}

fn run_reference(args: &RewardBenchArgs) -> Result<ReferenceReport> {
    crate::python_peer::Peer {
        flag: "--compare-python",
        name: "Python reference",
        script_flag: "--reference",
        setup: "bench/reward_reference/setup.sh",
    }
    .run(
        &args.python,
        &args.reference,
        &[
            args.dir.display().to_string(),
            "--episodes".into(),
            args.episodes.to_string(),
            "--repeats".into(),
            args.repeats.max(1).to_string(),
            "--json".into(),
        ],
    )
}

pub fn run(args: &RewardBenchArgs) -> Result<()> {
    let cfg = reinbot_reward::dataset::recorded(&args.dir).unwrap_or_default();
    let fastest = |threads: usize| -> Result<(usize, f64)> {
        let mut best = (0, 0.0f64);
        for _ in 0..args.repeats.max(1) {
            let (frames, rate) = bench(&args.dir, &cfg, threads, args.episodes)
                .with_context(|| format!("reward bench on {}", args.dir.display()))?;
            best = (frames, best.1.max(rate));
        }
        Ok(best)
    };
    let (frames, one) = fastest(1)?;
    let threads = rayon::current_num_threads();
    let (_, all) = fastest(threads)?;
    let reference = if args.compare_python {
        let r = run_reference(args)?;
        anyhow::ensure!(
            r.frames == frames,
            "the Python reference read {} frames where reinbot read {frames}: not the same episodes",
            r.frames
        );
        Some(r)
    } else {
        None
    };
    if args.json {
        let v = serde_json::json!({
            "frames": frames, "frames_per_s_1_thread": one, "threads": threads,
            "frames_per_s_all_threads": all, "speedup": all / one,
            "python": reference.as_ref().map(|r| serde_json::json!({
                "frames_per_s_1_thread": r.frames_per_s, "versions": r.versions,
                "ratio_1_thread": one / r.frames_per_s,
            })),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!(
        "reward pass over {frames} frames: {one:.0} frames/s on 1 thread, {all:.0} frames/s on {threads} ({:.2}x)",
        all / one
    );
    if let Some(r) = reference {
        println!(
            "scikit-image + OpenCV (same frames, 1 thread): {:.0} frames/s; reinbot per core: {:.2}x",
            r.frames_per_s,
            one / r.frames_per_s
        );
    }
    Ok(())
}

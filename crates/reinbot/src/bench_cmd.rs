//! `reinbot bench …`: benchmarks that report ratios against a baseline run in the same command.

use anyhow::Result;
use clap::Subcommand;
use reinbot_model::ModelConfig;
use reinbot_model::bench::bench_model;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Train-step and batch-1 inference time of the network per preset (CPU).
    Model {
        /// Presets to time.
        #[arg(long, value_delimiter = ',', default_value = "tiny,small,paper")]
        presets: Vec<String>,
        /// Training batch size.
        #[arg(long, default_value_t = 8)]
        batch: usize,
        #[arg(long, default_value_t = 5)]
        train_steps: usize,
        #[arg(long, default_value_t = 10)]
        infer_steps: usize,
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Model {
            presets,
            batch,
            train_steps,
            infer_steps,
            json,
        } => {
            let mut rows = Vec::new();
            if !json {
                println!(
                    "{:<6} {:>11} {:>10} {:>14} {:>12} {:>11} {:>13} {:>8}",
                    "preset",
                    "trainable",
                    "frozen",
                    "train ms/step",
                    "samples/s",
                    "infer ms",
                    "re-encode ms",
                    "speedup"
                );
            }
            for p in &presets {
                let cfg = ModelConfig::named(p)?;
                let r = bench_model(&cfg, batch, train_steps.max(1), infer_steps.max(1))?;
                if !json {
                    println!(
                        "{:<6} {:>11} {:>10} {:>14.1} {:>12.1} {:>11.2} {:>13.2} {:>7.2}x",
                        r.preset,
                        r.trainable_params,
                        r.frozen_params,
                        r.train_step_ms,
                        r.train_samples_per_s,
                        r.infer_ms,
                        r.infer_reencode_ms,
                        r.infer_speedup
                    );
                }
                rows.push(r);
            }
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&serde_json::json!({
                        "backend": "flex (CPU)",
                        "threads": rayon::current_num_threads(),
                        "results": rows,
                    }))?
                );
            }
            Ok(())
        }
    }
}

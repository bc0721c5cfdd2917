//! `reinbot-lab bench …`: benchmarks that report ratios against a baseline run in the same
//! command, and the measurements of the reward pipeline (sub-goals, returns).

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;
use reinbot_core::{Preset, RewardPreset};
use reinbot_reward::reward::RewardConfig;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// The sub-goal detector against the simulator experts' recorded phase boundaries, at
    /// each action-noise level: precision and recall within --tol steps, for the config's
    /// rule (default: ARM's) beside the noise-robust one.
    Subgoals {
        #[arg(long, value_delimiter = ',', default_value = "0,0.05,0.1,0.15,0.3,0.5")]
        noise: Vec<f32>,
        /// Episodes per task and noise level.
        #[arg(long, default_value_t = 4)]
        per_task: usize,
        #[arg(long, default_value_t = 0.5)]
        sloppiness: f32,
        #[arg(long, default_value_t = 2)]
        tol: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Reward config (TOML) whose `subgoals` section is scored [default: the defaults].
        #[arg(long)]
        config: Option<std::path::PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Does the return rank behaviour? Per task, the Spearman correlation between known quality
    /// (clean expert > noise 0.05 > 0.1 > 0.15 > failed) and the return-to-go at the first
    /// step and at the first recorded sub-goal; and the R² of the return-to-go at every step on
    /// the share of the episode left (near 1: the return mostly counts down with time).
    Returns {
        /// Tasks (comma-separated) [default: the articulated-object tasks].
        #[arg(long, value_delimiter = ',')]
        tasks: Vec<reinbot_sim::Task>,
        /// Episodes per task and quality level.
        #[arg(long, default_value_t = 4)]
        per_task: usize,
        /// Collect no clean expert demos, as a robot's own data label none (reference sub-goals
        /// then come from the successful episodes); the ranking is of the other four levels.
        #[arg(long)]
        no_clean_demos: bool,
        #[arg(long, value_enum, default_value_t = reinbot_core::RewardMode::DenseFull)]
        reward_mode: reinbot_core::RewardMode,
        /// Reward config (TOML) [default: the defaults].
        #[arg(long, conflicts_with = "rewards")]
        config: Option<std::path::PathBuf>,
        /// A named reward preset instead of a config file (the studies' `--rewards`).
        #[arg(long, value_enum)]
        rewards: Option<reinbot_core::RewardPreset>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long, default_value = "runs/bench-returns")]
        scratch: std::path::PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Training samples/s through the data pipeline per preset: trainable ViT, frozen ViT
    /// without and with the per-frame feature cache.
    Train {
        /// A rewarded dataset [default: collect the tiny recipe into --scratch].
        #[arg(long)]
        dataset: Option<std::path::PathBuf>,
        #[arg(
            long,
            value_enum,
            value_delimiter = ',',
            default_value = "tiny,small,paper"
        )]
        presets: Vec<Preset>,
        #[arg(long, default_value_t = 8)]
        batch: usize,
        #[arg(long, default_value_t = 6)]
        steps: usize,
        #[arg(long, default_value = "runs/bench-train")]
        scratch: std::path::PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// A soak of `reinbot serve` on loopback: clients at once, each sending requests of which
    /// one in `--malformed-every` is malformed; every valid one must be answered. Prints the
    /// valid requests' p50 / p99 latency and resident memory before and after.
    Soak {
        /// The served network (random weights).
        #[arg(long, value_enum, default_value = "tiny")]
        preset: Preset,
        /// Clients connected at once.
        #[arg(long, default_value_t = 8)]
        clients: usize,
        /// Requests each client sends.
        #[arg(long, default_value_t = 2000)]
        requests: usize,
        /// One request in this many is malformed, cycling through seven kinds (0: none).
        #[arg(long, default_value_t = 4)]
        malformed_every: usize,
        #[arg(long)]
        json: bool,
    },
    /// Round-trip latency of `reinbot serve` on loopback (p50 / p99) for 1 and N clients,
    /// against the same policy called in-process.
    Serve {
        #[arg(long, value_enum, value_delimiter = ',', default_value = "tiny,small")]
        presets: Vec<Preset>,
        #[arg(long, value_delimiter = ',', default_value = "1,8")]
        clients: Vec<usize>,
        #[arg(long, default_value_t = 30)]
        requests: usize,
        #[arg(long)]
        json: bool,
    },
    /// Train-step and batch-1 inference time of the network per preset (CPU), with the cores
    /// busy and peak memory; `--compare-torch` runs the PyTorch twin in the same command.
    Model(crate::bench_model_cmd::ModelArgs),
    /// Reward-pass throughput (frames/s) on one thread and on all of them, with the config the
    /// dataset's rewards were made with (else the paper's); `--compare-python` times
    /// scikit-image's SSIM and MSE and OpenCV's ORB on the same frames in the same command.
    Reward(crate::reward_bench::RewardBenchArgs),
    /// Training with a frozen pretrained ViT whose features are encoded every step, cached in
    /// memory, or read from the on-disk store, per dataset: samples/s (ratio to encoding every
    /// step) and memory, each run in a process of its own.
    Features(crate::features_bench::FeaturesBenchArgs),
    /// One run of `bench features` (its child process).
    #[command(hide = true)]
    FeaturesRun {
        #[arg(long)]
        config: PathBuf,
    },
}

pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Subgoals {
            noise,
            per_task,
            sloppiness,
            tol,
            seed,
            config,
            json,
        } => {
            let rules = [
                (
                    "config",
                    RewardConfig::resolve(config.as_deref(), RewardPreset::Paper)?.subgoals,
                ),
                (
                    "noise_robust",
                    reinbot_reward::subgoal::SubgoalConfig::noise_robust(),
                ),
            ];
            let mut all = serde_json::Map::new();
            if !json {
                println!(
                    "{:<13} {:>6} {:>9} {:>9} {:>9} {:>10} {:>8}",
                    "rule", "noise", "episodes", "detected", "recorded", "precision", "recall"
                );
            }
            for (name, cfg) in rules {
                let scores = reinbot_study::subgoals::score_subgoals(
                    &cfg, &noise, per_task, sloppiness, tol, seed,
                )?;
                if !json {
                    for s in &scores {
                        println!(
                            "{:<13} {:>6} {:>9} {:>9} {:>9} {:>10.3} {:>8.3}",
                            name,
                            s.noise,
                            s.episodes,
                            s.detected,
                            s.recorded,
                            s.precision,
                            s.recall
                        );
                    }
                }
                all.insert(name.into(), serde_json::to_value(&scores)?);
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&all)?);
            }
            Ok(())
        }
        BenchCommand::Returns {
            tasks,
            per_task,
            no_clean_demos,
            reward_mode,
            config,
            rewards,
            seed,
            scratch,
            json,
        } => {
            let tasks = if tasks.is_empty() {
                reinbot_sim::tasks::ARTICULATED.to_vec()
            } else {
                tasks
            };
            let rewards =
                RewardConfig::resolve(config.as_deref(), rewards.unwrap_or(RewardPreset::Paper))?;
            let table = reinbot_study::returns::rank_returns(
                &tasks,
                per_task,
                !no_clean_demos,
                seed,
                &rewards,
                reward_mode,
                &scratch.join("data"),
            )?;
            if json {
                println!("{}", serde_json::to_string_pretty(&table)?);
                return Ok(());
            }
            println!(
                "{:<22} {:>4} {:>6} {:>8} {:>9} {:>7}  expert / 0.05 / 0.1 / 0.15 / failed: mean RTG at t=0; progress at the end",
                "task", "eps", "failed", "ρ start", "ρ subgoal", "R² time"
            );
            let joined = |v: &[f64], digits: usize| -> String {
                v.iter()
                    .map(|m| format!("{m:.digits$}"))
                    .collect::<Vec<_>>()
                    .join(" / ")
            };
            for r in &table {
                println!(
                    "{:<22} {:>4} {:>6} {:>8.2} {:>9.2} {:>7.2}  {}; {}",
                    r.task,
                    r.episodes,
                    r.failed,
                    r.spearman_start,
                    r.spearman_progress,
                    r.time_r2,
                    joined(&r.mean_start, 1),
                    joined(&r.mean_progress, 2)
                );
            }
            Ok(())
        }
        BenchCommand::Train {
            dataset,
            presets,
            batch,
            steps,
            scratch,
            json,
        } => {
            let dataset = match dataset {
                Some(d) => d,
                None => reinbot_study::prepare_dataset(
                    &reinbot_data::collect::BuiltInRecipe::Tiny.recipe(),
                    &Default::default(),
                    &scratch.join("data"),
                    false,
                    false,
                )?,
            };
            let mut rows = Vec::new();
            if !json {
                println!(
                    "{:<6} {:>6} {:>16} {:>18} {:>16} {:>8} {:>10} {:>8} {:>6} {:>8}",
                    "preset",
                    "batch",
                    "trainable ViT",
                    "frozen, no cache",
                    "frozen, cached",
                    "speedup",
                    "1-shard",
                    "shards",
                    "cores",
                    "peak MiB"
                );
            }
            for p in &presets {
                let r = reinbot_train::bench::bench_train(&dataset, *p, batch, steps, &scratch)?;
                if !json {
                    println!(
                        "{:<6} {:>6} {:>16.2} {:>18.2} {:>16.2} {:>7.2}x {:>10.2} {:>7.2}x {:>6.2} {:>8.0}",
                        r.preset,
                        r.batch,
                        r.samples_per_s_trainable_vit,
                        r.samples_per_s_frozen_uncached,
                        r.samples_per_s_frozen_cached,
                        r.cache_speedup,
                        r.samples_per_s_one_shard,
                        r.shard_speedup,
                        r.cores_busy,
                        r.peak_rss_mib
                    );
                }
                rows.push(r);
            }
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(
                        &serde_json::json!({"unit": "samples/s", "threads": rayon::current_num_threads(), "results": rows})
                    )?
                );
            }
            Ok(())
        }
        BenchCommand::Soak {
            preset,
            clients,
            requests,
            malformed_every,
            json,
        } => {
            let r = reinbot_serve::soak::soak(preset, clients.max(1), requests, malformed_every)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                println!(
                    "{} clients × {} requests ({}, one in {malformed_every} malformed) in {:.1} s\n\
                     valid: {} sent, {} answered; malformed: {} sent, {} refused; wrong replies: {}\n\
                     valid latency p50 {:.2} ms, p99 {:.2} ms ({:.2}× p50)\n\
                     resident memory {:.1} MB after warm-up, {:.1} MB halfway, {:.1} MB at the end",
                    r.clients,
                    r.requests_per_client,
                    r.preset,
                    r.seconds,
                    r.valid_sent,
                    r.valid_answered,
                    r.malformed_sent,
                    r.malformed_refused,
                    r.wrong_replies,
                    r.p50_ms,
                    r.p99_ms,
                    r.p99_over_p50,
                    r.rss_start_mb,
                    r.rss_mid_mb,
                    r.rss_end_mb
                );
            }
            if r.wrong_replies > 0 || r.valid_answered != r.valid_sent {
                anyhow::bail!("{} requests got the wrong reply", r.wrong_replies);
            }
            Ok(())
        }
        BenchCommand::Serve {
            presets,
            clients,
            requests,
            json,
        } => {
            let mut rows = Vec::new();
            if !json {
                println!(
                    "{:<6} {:>8} {:>9} {:>9} {:>16} {:>8}",
                    "preset", "clients", "p50 ms", "p99 ms", "in-process ms", "ratio"
                );
            }
            for p in &presets {
                for &c in &clients {
                    let r = reinbot_serve::bench::bench_latency(*p, c.max(1), requests.max(1))?;
                    if !json {
                        println!(
                            "{:<6} {:>8} {:>9.2} {:>9.2} {:>16.2} {:>7.2}x",
                            r.preset,
                            r.clients,
                            r.p50_ms,
                            r.p99_ms,
                            r.in_process_p50_ms,
                            r.p50_over_in_process
                        );
                    }
                    rows.push(r);
                }
            }
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(
                        &serde_json::json!({"transport": "websocket on loopback", "results": rows})
                    )?
                );
            }
            Ok(())
        }
        BenchCommand::Model(args) => crate::bench_model_cmd::run(args),
        BenchCommand::Reward(args) => crate::reward_bench::run(&args),
        BenchCommand::Features(args) => crate::features_bench::run(&args),
        BenchCommand::FeaturesRun { config } => crate::features_bench::run_one(&config),
    }
}

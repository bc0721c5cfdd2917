//! `reinbot collect` and `reinbot dataset ...`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use reinbot_core::{SceneName, VideoCodec};
use reinbot_data::collect::{Recipe, RecipeSource};
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_data::summary::summarise;
use reinbot_data::video::VideoOptions;
use reinbot_sim::Task;

#[derive(Args)]
pub struct CollectArgs {
    /// A built-in recipe (tiny, demo, articulated, two_mode, calvin, paper) or a recipe TOML
    /// file. `calvin` also trains a weak policy on its demos and adds its noisy rollouts in D.
    #[arg(long, default_value = "demo", conflicts_with = "policy")]
    recipe: RecipeSource,
    /// Instead of a recipe: roll out this trained run (or model directory) through chains,
    /// with Gaussian action noise, and store every subtask as an unannotated `rollout`
    /// episode, failures kept (the paper's low-quality data).
    #[arg(long)]
    policy: Option<PathBuf>,
    /// Rollouts: the scene the policy acts in.
    #[arg(long, value_enum, default_value_t = SceneName::D, requires = "policy")]
    scene: SceneName,
    /// Rollouts: chains per noise level.
    #[arg(long, default_value_t = 50, requires = "policy")]
    chains: usize,
    /// Rollouts: action-noise standard deviations, one pass of chains each.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.05,0.1,0.15",
        requires = "policy"
    )]
    noise: Vec<f32>,
    /// Rollouts: draw chains from these tasks only (comma-separated; default: all).
    #[arg(long, value_delimiter = ',', requires = "policy")]
    tasks: Vec<Task>,
    /// Rollouts: steps per subtask before it counts as failed.
    #[arg(long, default_value_t = 240, requires = "policy")]
    ep_len: u32,
    /// Rollouts: where the policy acts (cpu, wgpu[:N], vulkan[:N], cuda[:N]).
    #[arg(long, default_value = "cpu", requires = "policy")]
    device: reinbot_core::DeviceSpec,
    /// Output dataset directory (LeRobot v3.0).
    #[arg(long)]
    out: PathBuf,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    workers: usize,
    /// Override the recipe's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Collect part I of N of the recipe's jobs (from 0; e.g. a Slurm array task); each job
    /// keeps its unsharded seed, so `reinbot dataset merge` of the parts in order gives the
    /// unsharded dataset.
    #[arg(long, value_name = "I/N", conflicts_with = "policy")]
    shard: Option<reinbot_core::Shard>,
    #[command(flatten)]
    video: VideoArgs,
    /// Replace an existing dataset at --out.
    #[arg(long)]
    force: bool,
    #[arg(long)]
    json: bool,
}

/// How cameras are stored.
#[derive(Args, Clone)]
pub struct VideoArgs {
    /// Store the cameras as MP4 videos (LeRobot v3's hub layout: videos/<camera>/chunk-000/
    /// file-000.mp4, several times smaller) instead of PNG frames in the parquet. Needs ffmpeg.
    #[arg(long)]
    video: bool,
    /// The codec of --video.
    #[arg(long, value_enum, default_value_t = VideoCodec::Av1, requires = "video")]
    video_codec: VideoCodec,
    /// Constant rate factor of --video: lower keeps more detail (LeRobot's default: 30).
    #[arg(long, default_value_t = 30, requires = "video")]
    video_crf: u32,
}

impl VideoArgs {
    fn options(&self) -> Option<VideoOptions> {
        self.video.then(|| VideoOptions {
            codec: self.video_codec,
            crf: self.video_crf,
            ..Default::default()
        })
    }
}

#[derive(Subcommand)]
pub enum ImportCommand {
    /// A CALVIN split directory (episode_XXXXXXX.npz, ep_start_end_ids.npy, lang_annotations/).
    Calvin {
        dir: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Skip the unlabeled play segments of ep_start_end_ids.npy.
        #[arg(long)]
        no_play: bool,
        #[arg(long)]
        force: bool,
    },
}

#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Episodes, frames, tasks, sources and success rate of a LeRobot v3 dataset.
    Info {
        dir: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Features, names, codecs and columns of a LeRobot v3 dataset, and the embodiment reinbot
    /// reads from it: stored in meta/embodiment.toml, or inferred with each guess and why.
    Inspect {
        dir: PathBuf,
        /// Write the embodiment as TOML here (pass it to `train --embodiment`, or save it as
        /// DIR/meta/embodiment.toml).
        #[arg(long, value_name = "FILE")]
        write: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Several datasets as one (e.g. recipe demos and `collect --policy` rollouts): episodes
    /// in order, with their instructions and metadata; indices, tasks and stats rebuilt.
    Merge {
        /// The datasets, in the order their episodes are written.
        #[arg(required = true, num_args = 1..)]
        inputs: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        /// Replace an existing dataset at --out.
        #[arg(long)]
        force: bool,
    },
    /// The same dataset with its cameras stored the other way: as MP4 videos (--video) or as
    /// PNG frames in the parquet (without it). Every column, instruction and metadata is kept.
    Convert {
        input: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        video: VideoArgs,
        /// Replace an existing dataset at --out.
        #[arg(long)]
        force: bool,
    },
    /// Training-window throughput (windows/s) with a cold and a warm episode cache.
    Bench {
        dir: PathBuf,
        #[arg(long, default_value_t = 10)]
        history: usize,
        #[arg(long, default_value_t = 5)]
        chunk: usize,
        /// Episode cache budget in MB [default: the decoded dataset, up to half the available
        /// memory, as training sizes it].
        #[arg(long)]
        budget_mb: Option<usize>,
        #[arg(long, default_value_t = 5000)]
        windows: usize,
        #[arg(long)]
        json: bool,
    },
}

pub fn run_import(cmd: ImportCommand) -> Result<()> {
    match cmd {
        ImportCommand::Calvin {
            dir,
            out,
            no_play,
            force,
        } => {
            let opts = reinbot_data::calvin::CalvinOptions {
                play: !no_play,
                overwrite: force,
                ..Default::default()
            };
            let bar = count_bar("import", "episodes");
            let s = reinbot_data::calvin::import(&dir, &out, &opts, &|done, total| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            })
            .with_context(|| format!("importing CALVIN data from {}", dir.display()))?;
            bar.finish_and_clear();
            println!(
                "wrote {}: {} annotated and {} play episodes, {} frames",
                out.display(),
                s.annotated,
                s.play,
                s.written.frames
            );
        }
    }
    Ok(())
}

/// A bar counting `unit`s of a `stage` whose total the first tick sets.
fn count_bar(stage: &str, unit: &str) -> ProgressBar {
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{stage} [{{bar:30}}] {{pos}}/{{len}} {unit}, eta {{eta}}"
        ))
        .expect("static template")
        .progress_chars("=> "),
    );
    bar
}

pub fn run_collect(args: CollectArgs) -> Result<()> {
    if let Some(run) = &args.policy {
        return run_rollouts(&args, run);
    }
    let mut recipe = args.recipe.load()?;
    if let Some(s) = args.seed {
        recipe.seed = s;
    }
    if recipe.policy_rollouts.is_some() {
        return run_recipe_with_rollouts(&args, &recipe);
    }
    let bar = count_bar("collect", "jobs");
    let summary = reinbot_data::collect::collect_shard(
        &recipe,
        args.shard.unwrap_or_default(),
        &args.out,
        args.workers,
        args.force,
        args.video.options(),
        &|done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
    )
    .with_context(|| format!("collecting into {}", args.out.display()))?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "wrote {}: {} episodes, {} frames, {} tasks, {} successes in {:.1} s ({:.0} frames/s)",
            args.out.display(),
            summary.written.episodes,
            summary.written.frames,
            summary.written.tasks,
            summary.successes,
            summary.seconds,
            summary.frames_per_s
        );
    }
    Ok(())
}

/// A recipe with `policy_rollouts` (e.g. `calvin`): its demos, a weak policy trained on them,
/// that policy's noisy rollouts, merged.
fn run_recipe_with_rollouts(args: &CollectArgs, recipe: &Recipe) -> Result<()> {
    if args.shard.is_some() {
        anyhow::bail!(
            "--shard: recipe `{}` trains a policy on all of its demos before the rollouts, so it \
             cannot be split; collect it whole, or shard a copy without `policy_rollouts` and \
             add `reinbot collect --policy` rollouts with `reinbot dataset merge`",
            args.recipe
        );
    }
    let s = reinbot_study::collect_recipe(
        recipe,
        &args.out,
        args.workers,
        args.force,
        args.video.options(),
        !args.json,
    )
    .with_context(|| {
        format!(
            "collecting recipe `{}` into {}",
            args.recipe,
            args.out.display()
        )
    })?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    }
    let rollouts = s.rollouts.as_ref().map_or(0, |r| r.written.episodes);
    let succeeded = s.rollouts.as_ref().map_or(0, |r| r.successes);
    println!(
        "wrote {}: {} episodes ({} from the recipe's parts, {} rollouts of the weak policy, {} of them \
         successes), {} frames in {:.1} s; weak policy: {}",
        args.out.display(),
        s.written.episodes,
        s.demos.written.episodes,
        rollouts,
        succeeded,
        s.written.frames,
        s.seconds,
        s.weak_policy
            .as_ref()
            .map_or("-".into(), |p| p.display().to_string())
    );
    Ok(())
}

/// `reinbot collect --policy RUN`.
fn run_rollouts(args: &CollectArgs, run: &std::path::Path) -> Result<()> {
    use reinbot_eval::{ChunkExecution, NetworkPolicy, RolloutConfig, collect_rollouts};
    if args.noise.iter().any(|n| !(n.is_finite() && *n >= 0.0)) {
        anyhow::bail!(
            "--noise {:?}: expected standard deviations >= 0, e.g. 0.05,0.1,0.15",
            args.noise
        );
    }
    let cfg = RolloutConfig {
        chains: args.chains,
        noise_levels: args.noise.clone(),
        scene: args.scene,
        seed: args.seed.unwrap_or(0),
        tasks: args.tasks.clone(),
        ep_len: args.ep_len,
        envs: 10,
        progress: !args.json,
        video: args.video.options(),
    };
    let mut policy = NetworkPolicy::load(
        run,
        cfg.envs.min(cfg.chains).max(1),
        ChunkExecution::Ensemble,
        args.device,
    )
    .with_context(|| format!("loading the policy {}", run.display()))?;
    let started = std::time::Instant::now();
    let summary = collect_rollouts(
        &mut policy,
        &run.display().to_string(),
        &reinbot_sim::SimConfig::default(),
        &cfg,
        &args.out,
        args.force,
    )
    .with_context(|| format!("collecting rollouts into {}", args.out.display()))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    for (noise, r) in cfg.noise_levels.iter().zip(&summary.per_level) {
        println!(
            "noise {noise}: {} chains in scene {}, average length {:.2}",
            r.chains, r.scene, r.avg_seq_len
        );
    }
    println!(
        "wrote {}: {} rollout episodes ({} succeeded), {} frames in {:.1} s",
        args.out.display(),
        summary.written.episodes,
        summary.successes,
        summary.written.frames,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

pub fn run_dataset(cmd: DatasetCommand) -> Result<()> {
    match cmd {
        DatasetCommand::Convert {
            input,
            out,
            video,
            force,
        } => {
            let bar = count_bar("convert", "episodes");
            let s = reinbot_data::merge::convert(
                &input,
                &out,
                video.options(),
                force,
                &|done, total| {
                    bar.set_length(total as u64);
                    bar.set_position(done as u64);
                },
            )
            .with_context(|| format!("converting {} into {}", input.display(), out.display()))?;
            bar.finish_and_clear();
            reinbot_reward::dataset::merge_reward_meta(std::slice::from_ref(&input), &out)?;
            let size = |p: &std::path::Path| reinbot_data::merge::dir_bytes(p).unwrap_or(0);
            println!(
                "wrote {}: {} episodes, {} frames, cameras as {} ({:.1} MB; {} was {:.1} MB)",
                out.display(),
                s.episodes,
                s.frames,
                video
                    .options()
                    .map_or("PNG frames".to_string(), |v| format!("{} video", v.codec)),
                size(&out) as f64 / 1e6,
                input.display(),
                size(&input) as f64 / 1e6
            );
        }
        DatasetCommand::Merge { inputs, out, force } => {
            let bar = count_bar("merge", "episodes");
            let s = reinbot_data::merge::merge(&inputs, &out, force, &|done, total| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            })
            .with_context(|| format!("merging into {}", out.display()))?;
            bar.finish_and_clear();
            let rewarded = reinbot_reward::dataset::merge_reward_meta(&inputs, &out)?;
            println!(
                "wrote {}: {} episodes, {} frames, {} tasks from {} datasets{}",
                out.display(),
                s.episodes,
                s.frames,
                s.tasks,
                inputs.len(),
                if rewarded {
                    " (reward shards of one dataset: the rewards are kept as computed)"
                } else {
                    ""
                }
            );
        }
        DatasetCommand::Inspect { dir, write, json } => {
            crate::inspect_cmd::run(&dir, write.as_ref(), json)?;
        }
        DatasetCommand::Info { dir, json } => {
            let ds = LeRobotDataset::open(&dir)?;
            let s = summarise(&ds)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            } else {
                let percent = |rate: Option<f64>| match rate {
                    Some(r) => format!("{:.1}%", 100.0 * r),
                    None => "not recorded".to_string(),
                };
                println!(
                    "{}: {} episodes, {} frames at {} fps, success {}",
                    dir.display(),
                    s.episodes,
                    s.frames,
                    s.fps,
                    percent(s.success_rate)
                );
                println!(
                    "  {:<10} {:<5} {:>8} {:>8} {:>10} {:>8}",
                    "source", "scene", "episodes", "frames", "annotated", "success"
                );
                for p in &s.parts {
                    println!(
                        "  {:<10} {:<5} {:>8} {:>8} {:>10} {:>8}",
                        p.source.name(),
                        p.scene.name(),
                        p.episodes,
                        p.frames,
                        p.annotated,
                        percent(p.success_rate)
                    );
                }
                println!("tasks ({}):", s.tasks.len());
                for (k, v) in &s.tasks {
                    let name = if k.is_empty() { "(no instruction)" } else { k };
                    println!("  {v:>5}  {name}");
                }
                println!("features:");
                for (k, v) in &s.features {
                    println!("  {k:<34} {v}");
                }
            }
        }
        DatasetCommand::Bench {
            dir,
            history,
            chunk,
            budget_mb,
            windows,
            json,
        } => {
            use reinbot_data::window::{WindowLoader, WindowSpec};
            let ds = LeRobotDataset::open(&dir)?;
            let spec = WindowSpec {
                history,
                chunk,
                ..Default::default()
            };
            let budget = budget_mb.map_or_else(
                || {
                    use reinbot_data::cache_budget::{
                        auto_budget, available_memory, decoded_bytes,
                    };
                    auto_budget(decoded_bytes(&ds, |_| true, |_| true), available_memory())
                },
                |mb| mb << 20,
            );
            // Budget and cache both in MiB, as `--budget-mb` counts.
            const MIB: f64 = (1u64 << 20) as f64;
            let loader = WindowLoader::new(ds, spec, budget, |_| true);
            anyhow::ensure!(!loader.is_empty(), "{} has no frames", dir.display());
            let n = windows.min(loader.len());
            // A fixed stride through the dataset, like a shuffled epoch touches every episode.
            let stride = (loader.len() / n).max(1);
            let pass = |loader: &WindowLoader| -> Result<f64> {
                let t = std::time::Instant::now();
                for i in 0..n {
                    let w = loader.window((i * stride) % loader.len())?;
                    std::hint::black_box(w.column(reinbot_core::columns::STATE));
                    std::hint::black_box(w.chunks(reinbot_core::columns::ACTION));
                }
                Ok(n as f64 / t.elapsed().as_secs_f64())
            };
            let cold = pass(&loader)?;
            let warm = pass(&loader)?;
            let (reads, cached_mib, budget_mib) = (
                loader.disk_reads(),
                loader.cached_bytes() as f64 / MIB,
                budget >> 20,
            );
            let report = serde_json::json!({
                "windows": n, "history": history, "chunk": chunk,
                "windows_per_s_cold": cold, "windows_per_s_warm": warm,
                "episode_reads": reads, "cached_mb": cached_mib, "budget_mb": budget_mib,
            });
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!(
                    "{n} windows (history {history}, chunk {chunk}): {cold:.0} windows/s cold, {warm:.0} windows/s warm; {reads} episode reads, {cached_mib:.1} MB cached of a {budget_mib} MB budget"
                );
            }
        }
    }
    Ok(())
}

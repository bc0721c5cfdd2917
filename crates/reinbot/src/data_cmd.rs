//! `reinbot collect` and `reinbot dataset ...`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use reinbot_data::collect::{Recipe, collect};
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_data::summary::summarise;

#[derive(Args)]
pub struct CollectArgs {
    /// A built-in recipe (tiny, demo, paper) or a recipe TOML file.
    #[arg(long, default_value = "demo")]
    recipe: String,
    /// Output dataset directory (LeRobot v3.0).
    #[arg(long)]
    out: PathBuf,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    workers: usize,
    /// Override the recipe's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Replace an existing dataset at --out.
    #[arg(long)]
    force: bool,
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Episodes, frames, tasks, sources and success rate of a LeRobot v3 dataset.
    Info {
        dir: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

pub fn load_recipe(name: &str) -> Result<Recipe> {
    if let Some(r) = Recipe::builtin(name) {
        return Ok(r);
    }
    let path = PathBuf::from(name);
    if !path.exists() {
        anyhow::bail!(
            "no built-in recipe `{name}` (have {:?}) and no such file",
            Recipe::BUILTIN
        );
    }
    Ok(Recipe::from_toml(&path)?)
}

pub fn run_collect(args: CollectArgs) -> Result<()> {
    let mut recipe = load_recipe(&args.recipe)?;
    if let Some(s) = args.seed {
        recipe.seed = s;
    }
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template("collect [{bar:30}] {pos}/{len} jobs, eta {eta}")
            .expect("static template")
            .progress_chars("=> "),
    );
    let summary = collect(
        &recipe,
        &args.out,
        args.workers,
        args.force,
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

pub fn run_dataset(cmd: DatasetCommand) -> Result<()> {
    match cmd {
        DatasetCommand::Info { dir, json } => {
            let ds = LeRobotDataset::open(&dir)?;
            let s = summarise(&ds)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            } else {
                println!(
                    "{}: {} episodes, {} frames at {} fps, success rate {:.1}%",
                    dir.display(),
                    s.episodes,
                    s.frames,
                    s.fps,
                    100.0 * s.success_rate
                );
                println!("sources:");
                for (k, v) in &s.sources {
                    println!("  {k:<10} {v}");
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
    }
    Ok(())
}

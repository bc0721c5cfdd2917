//! `reinbot sim ...`

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use reinbot_core::image::{hstack, upscale, write_gif, write_png};
use reinbot_core::{SceneName, Suite};
use reinbot_sim::report::{expert_chains, expert_rates};
use reinbot_sim::{Env, ExpertStyle, SimConfig, Task, Variation, prepare, run_expert};

#[derive(Subcommand)]
pub enum SimCommand {
    /// List the tasks with their training and held-out instructions.
    Tasks {
        #[arg(long)]
        json: bool,
    },
    /// Render both cameras (static | gripper, side by side) at the start of a task.
    Render {
        #[arg(long, default_value = "open_drawer")]
        task: Task,
        #[arg(long, default_value = "sim.png")]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
        /// Nearest-neighbour upscaling of the saved picture.
        #[arg(long, default_value_t = 1)]
        scale: u32,
    },
    /// Record one scripted expert episode as a GIF (both cameras side by side).
    Demo {
        #[arg(long, default_value = "open_drawer")]
        task: Task,
        #[arg(long, default_value = "demo.gif")]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
        /// Gaussian action noise (standard deviation, actions in [-1, 1]).
        #[arg(long, default_value_t = 0.0)]
        noise: f32,
        /// 0 = clean demo, 1 = slow, hesitant, indirect and jerky.
        #[arg(long, default_value_t = 0.3)]
        sloppiness: f32,
        #[arg(long, default_value_t = 2)]
        scale: u32,
    },
    /// Success rate of the scripted expert per task over seeded episodes.
    Experts {
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        #[arg(long, default_value_t = 0.0)]
        noise: f32,
        #[arg(long, default_value_t = 0.3)]
        sloppiness: f32,
        /// Comma-separated task names (default: all).
        #[arg(long, value_delimiter = ',')]
        tasks: Vec<Task>,
        #[command(flatten)]
        common: Common,
        #[arg(long)]
        json: bool,
    },
    /// The scripted expert through CALVIN-protocol chains of 5 tasks.
    Chains {
        #[arg(long, default_value_t = 100)]
        chains: usize,
        #[command(flatten)]
        common: Common,
        #[arg(long)]
        json: bool,
    },
    /// Simulator throughput: physics only, rendered, vectorized.
    Bench {
        #[arg(long, default_value_t = 3000)]
        steps: u64,
        #[arg(long, default_value_t = 16)]
        envs: usize,
        /// Worker threads for the vectorized run (0 = one per core).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        #[command(flatten)]
        common: Common,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args, Clone)]
pub struct Common {
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Simulator config file (TOML, fields of `SimConfig`); defaults otherwise.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Scene variation suite.
    #[arg(long, value_enum, default_value_t = Suite::Standard)]
    suite: Suite,
    /// Table layout (CALVIN's environments A–D); overrides the config file's.
    #[arg(long, value_enum)]
    scene: Option<SceneName>,
}

impl Common {
    fn sim_config(&self) -> Result<SimConfig> {
        let mut cfg = match &self.config {
            Some(path) => load_config(path)?,
            None => SimConfig::default(),
        };
        if self.suite != Suite::Standard {
            cfg.variation = Variation::for_suite(self.suite);
        }
        if let Some(scene) = self.scene {
            cfg.scene = scene;
        }
        match &self.config {
            Some(path) => cfg
                .validate()
                .with_context(|| format!("in sim config {}", path.display()))?,
            None => cfg.validate()?,
        }
        Ok(cfg)
    }
}

fn load_config(path: &Path) -> Result<SimConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading sim config {}", path.display()))?;
    toml::from_str(&text).with_context(|| {
        format!(
            "parsing sim config {} (fields of SimConfig)",
            path.display()
        )
    })
}

fn progress(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {per_sec} eta {eta}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

pub fn run(cmd: SimCommand) -> Result<()> {
    match cmd {
        SimCommand::Tasks { json } => {
            let tasks = Task::all();
            if json {
                let v: Vec<serde_json::Value> = tasks
                    .iter()
                    .map(|t| serde_json::json!({"name": t.name(), "category": t.category(), "train": t.training_instructions(), "heldout": t.heldout_instructions()}))
                    .collect();
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                for t in tasks {
                    println!("{:<26} {}", t.name(), t.training_instructions()[0]);
                }
            }
        }
        SimCommand::Render {
            task,
            out,
            common,
            scale,
        } => {
            let mut env = Env::new(common.sim_config()?)?;
            prepare(&mut env, task, common.seed)?;
            let [s, g] = env.render();
            let picture = upscale(&hstack(&[&s, &g], 4), scale.max(1));
            write_png(&out, &picture)?;
            println!(
                "wrote {} ({}x{})",
                out.display(),
                picture.width,
                picture.height
            );
        }
        SimCommand::Demo {
            task,
            out,
            common,
            noise,
            sloppiness,
            scale,
        } => {
            let cfg = common.sim_config()?;
            let mut env = Env::new(cfg.clone())?;
            prepare(&mut env, task, common.seed)?;
            let mut rng =
                <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(common.seed);
            let style = ExpertStyle::sample(&mut rng, sloppiness, noise);
            let mut frames = Vec::new();
            let ep = run_expert(
                &mut env,
                task,
                style,
                common.seed,
                cfg.ep_len,
                false,
                |env, _| {
                    let [s, g] = env.render();
                    frames.push(upscale(&hstack(&[&s, &g], 4), scale.max(1)));
                },
            )?;
            let [s, g] = env.render();
            frames.push(upscale(&hstack(&[&s, &g], 4), scale.max(1)));
            let delay = (100.0 / cfg.control_hz).round() as u16;
            write_gif(&out, &frames, delay)?;
            println!(
                "wrote {} ({} frames); {}: {} in {} steps; sub-goals at steps {:?}",
                out.display(),
                frames.len(),
                task.name(),
                if ep.success { "success" } else { "failure" },
                ep.steps,
                ep.boundaries.iter().map(|b| b.step).collect::<Vec<_>>()
            );
        }
        SimCommand::Experts {
            episodes,
            noise,
            sloppiness,
            tasks,
            common,
            json,
        } => {
            let cfg = common.sim_config()?;
            let tasks = if tasks.is_empty() { Task::all() } else { tasks };
            if episodes == 0 {
                bail!("--episodes must be at least 1");
            }
            let bar = progress((tasks.len() * episodes) as u64, "expert episodes");
            let report = expert_rates(
                &cfg,
                &tasks,
                episodes,
                noise,
                sloppiness,
                common.seed,
                &|| bar.inc(1),
            )?;
            bar.finish_and_clear();
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!(
                    "noise {noise}, sloppiness {sloppiness}, {episodes} episodes per task, seed {}",
                    common.seed
                );
                println!("{:<26} {:>8} {:>10}", "task", "success", "mean steps");
                for (name, r) in &report.tasks {
                    println!(
                        "{:<26} {:>7.1}% {:>10.1}",
                        name,
                        100.0 * r.success_rate,
                        r.mean_steps
                    );
                }
                println!("{:<26} {:>7.1}%", "mean", 100.0 * report.mean_success_rate);
            }
        }
        SimCommand::Chains {
            chains,
            common,
            json,
        } => {
            let cfg = common.sim_config()?;
            let bar = progress(chains as u64, "expert chains");
            let report = expert_chains(&cfg, chains, common.seed, &|| bar.inc(1))?;
            bar.finish_and_clear();
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!("{} chains, seed {}", report.chains, report.seed);
                for (k, sr) in report.chain_sr.iter().enumerate() {
                    println!("  {} task(s) in a row: {:>5.1}%", k + 1, 100.0 * sr);
                }
                println!("  average length: {:.2}", report.avg_seq_len);
            }
        }
        SimCommand::Bench {
            steps,
            envs,
            threads,
            common,
            json,
        } => {
            let cfg = common.sim_config()?;
            let report = reinbot_sim::bench::run(&cfg, steps, envs.max(1), threads)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!(
                    "physics only, 1 env:       {:>9.0} steps/s",
                    report.steps_per_s_physics
                );
                println!(
                    "both cameras, 1 env:       {:>9.0} steps/s",
                    report.steps_per_s_rendered
                );
                println!(
                    "both cameras, {} envs / {} threads: {:>9.0} steps/s ({:.2}x one env)",
                    report.vectorized_envs,
                    report.vectorized_threads,
                    report.steps_per_s_vectorized,
                    report.vectorized_speedup
                );
            }
        }
    }
    Ok(())
}

//! `reinbot reward ...`

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use reinbot_core::RewardPreset;
use reinbot_reward::dataset::{reward_dataset, summarise};
use reinbot_reward::metrics::{mse, ssim};
use reinbot_reward::orb::{OrbConfig, orb_match};
use reinbot_reward::reward::RewardConfig;

/// What `reinbot reward` rewards a dataset with when nothing says otherwise: of the presets,
/// the one whose return ranks behaviour within a task best (`reinbot-lab bench returns`,
/// docs/reward.md) and that every study here trains on.
const DEFAULT_PRESET: RewardPreset = RewardPreset::Ranked;

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct RewardArgs {
    #[command(subcommand)]
    command: Option<RewardCommand>,
    /// Dataset to compute rewards, sub-goals and returns-to-go for (stored as columns).
    dir: Option<PathBuf>,
    /// Reward config (TOML, fields of RewardConfig) [default: the config the dataset's rewards
    /// were computed with, else the `--rewards` preset].
    #[arg(long, conflicts_with = "rewards")]
    config: Option<PathBuf>,
    /// A named reward config instead of a file [default: the config the dataset's rewards were
    /// computed with, else `ranked`, the return that ranks behaviour (docs/reward.md)].
    #[arg(long, value_name = "PRESET")]
    rewards: Option<reinbot_core::RewardPreset>,
    /// Recompute even if the dataset has rewards under the same config.
    #[arg(long)]
    force: bool,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    workers: usize,
    /// Reward part I of N of the episodes (from 0; e.g. a Slurm array task) into a new dataset
    /// at --shard-out, with the whole dataset's normalisation; `reinbot dataset merge` of the
    /// parts in order gives what the unsharded pass writes, rewards included.
    #[arg(long, value_name = "I/N", requires = "shard_out")]
    shard: Option<reinbot_core::Shard>,
    /// Where --shard writes its part (--force replaces an existing one).
    #[arg(long, value_name = "DIR", requires = "shard")]
    shard_out: Option<PathBuf>,
    /// Where each episode's success comes from [default: the config's, `recorded`: the data's
    /// `next.success` or reinbot metadata, an error where there is neither].
    #[arg(long, value_name = "RULE")]
    success: Option<reinbot_core::SuccessRule>,
    /// With `--success from_reward`: the recorded `next.reward` at or above which a frame
    /// counts as a success (config field `success_threshold`).
    #[arg(long, value_name = "X")]
    success_threshold: Option<f32>,
    /// Print return statistics per data source and task.
    #[arg(long)]
    summary: bool,
    /// Draw this episode's joints, sub-goals and reward components, and the return histogram
    /// by data source, as PNGs under --out.
    #[arg(long, value_name = "EPISODE")]
    plot: Option<usize>,
    /// Where --plot writes its figures.
    #[arg(long, default_value = "plots")]
    out: PathBuf,
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
pub enum RewardCommand {
    /// MSE, SSIM and ORB similarity of two images.
    Compare {
        a: PathBuf,
        b: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

fn load_png(path: &Path) -> Result<reinbot_core::Image> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    reinbot_core::image::decode_png(&bytes)
        .map_err(|e| anyhow::anyhow!("{}: not a readable PNG: {e}", path.display()))
}

/// Which of the sub-goal fields taken from the embodiment (`subgoals.joints`,
/// `subgoals.gripper`) the reward config file at `path` leaves unset.
fn unset_subgoal_fields(path: &Path) -> Result<(bool, bool)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading reward config {}", path.display()))?;
    let table: toml::Table =
        toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let sub = table.get("subgoals").and_then(|v| v.as_table());
    let unset = |k: &str| sub.is_none_or(|t| !t.contains_key(k));
    Ok((unset("joints"), unset("gripper")))
}

/// A preset's discount is per step, chosen at the built-in simulator's control rate: at another
/// rate it spans another time. Says so, with the discount that keeps the preset's horizon in
/// seconds, rather than assume either.
fn warn_of_the_discount_rate(dir: &Path, preset: RewardPreset, cfg: &RewardConfig) -> Result<()> {
    let fps = reinbot_data::lerobot::LeRobotDataset::open(dir)?.fps() as f32;
    let preset_hz = reinbot_sim::SimConfig::default().control_hz;
    if cfg.discount >= 1.0 || (fps - preset_hz).abs() < 0.5 {
        return Ok(());
    }
    let seconds = |hz: f32| 1.0 / ((1.0 - cfg.discount) * hz);
    eprintln!(
        "{}: the `{preset}` preset discounts by γ = {} per step, a horizon of {:.2} s at the \
         {preset_hz} Hz it was chosen at and of {:.2} s at this data's {fps} Hz; `discount = {:.4}` \
         in a --config file keeps {:.2} s",
        dir.display(),
        cfg.discount,
        seconds(preset_hz),
        seconds(fps),
        cfg.discount.powf(preset_hz / fps),
        seconds(preset_hz),
    );
    Ok(())
}

/// Sets the sub-goal joints (`joints`) and the gripper signal and its threshold (`gripper`)
/// from the dataset's embodiment (stored beside it, or inferred and printed).
fn fill_from_embodiment(
    dir: &Path,
    cfg: &mut RewardConfig,
    joints: bool,
    gripper: bool,
) -> Result<()> {
    if !joints && !gripper {
        return Ok(());
    }
    let ds = reinbot_data::lerobot::LeRobotDataset::open(dir)?;
    let r = reinbot_data::embodiment::resolve(&ds, None).with_context(|| {
        format!(
            "{}: the reward pass needs the state values that mark sub-goals and the gripper: \
             give a reward config (--config, `subgoals.joints` and `subgoals.gripper`) or an \
             embodiment (meta/embodiment.toml)",
            dir.display()
        )
    })?;
    if r.origin != reinbot_data::embodiment::Origin::Stored {
        eprint!("{}", r.report(dir));
    }
    if joints {
        cfg.subgoals.joints = r.embodiment.subgoal_joints;
    }
    if gripper {
        let g = r.embodiment.gripper.action;
        cfg.subgoals.gripper = reinbot_reward::subgoal::GripperSignal::Action(g.index);
        cfg.subgoals.gripper_threshold = (g.open + g.closed) / 2.0;
    }
    Ok(())
}

pub fn run(args: RewardArgs) -> Result<()> {
    match args.command {
        Some(RewardCommand::Compare { a, b, json }) => {
            let (ia, ib) = (load_png(&a)?, load_png(&b)?);
            anyhow::ensure!(
                ia.width == ib.width && ia.height == ib.height,
                "{} is {}x{} but {} is {}x{}: compare images of one size",
                a.display(),
                ia.width,
                ia.height,
                b.display(),
                ib.width,
                ib.height
            );
            let orb = orb_match(&ia, &ib, &OrbConfig::default());
            let v = serde_json::json!({"mse": mse(&ia, &ib), "ssim": ssim(&ia, &ib), "orb": orb.ratio, "orb_keypoints": [orb.kp_a, orb.kp_b], "orb_matches": orb.matches});
            if json {
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                println!(
                    "mse {:.6}  ssim {:.4}  orb {:.3} ({} matches of {}/{} keypoints)",
                    v["mse"].as_f64().unwrap_or(0.0),
                    v["ssim"].as_f64().unwrap_or(0.0),
                    orb.ratio,
                    orb.matches,
                    orb.kp_a,
                    orb.kp_b
                );
            }
        }
        None => {
            let dir = args.dir.context(
                "give a dataset directory (`reinbot reward DIR`) or a subcommand (compare)",
            )?;
            // Without --config, rewards already in the dataset keep the config they were made
            // with (so --summary or --plot never silently recompute them with the defaults).
            // Sub-goal fields a new config does not set come from the dataset's embodiment.
            let recorded = reinbot_reward::dataset::recorded(&dir);
            let mut cfg = match (&args.config, args.rewards, recorded) {
                (None, None, Some(recorded)) => recorded,
                (Some(path), _, _) => {
                    let mut cfg = RewardConfig::from_toml_file(path)?;
                    let (joints, gripper) = unset_subgoal_fields(path)?;
                    fill_from_embodiment(&dir, &mut cfg, joints, gripper)?;
                    cfg
                }
                (None, preset, _) => {
                    let preset = preset.unwrap_or_else(|| {
                        eprintln!(
                            "{}: rewarding with the `{DEFAULT_PRESET}` preset, the default \
                             (--rewards paper for the paper's weights, --config FILE for your own)",
                            dir.display()
                        );
                        DEFAULT_PRESET
                    });
                    let mut cfg = RewardConfig::preset(preset);
                    fill_from_embodiment(&dir, &mut cfg, true, true)?;
                    warn_of_the_discount_rate(&dir, preset, &cfg)?;
                    cfg
                }
            };
            if let Some(x) = args.success_threshold {
                cfg.success_threshold = Some(x);
            }
            if let Some(rule) = args.success {
                cfg.success = rule;
            }
            let bar = ProgressBar::new(1);
            bar.set_style(
                ProgressStyle::with_template("reward [{bar:30}] {pos}/{len} episodes, eta {eta}")
                    .expect("static template")
                    .progress_chars("=> "),
            );
            let tick = |done: usize, total: usize| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            };
            let s = match (args.shard, &args.shard_out) {
                (Some(shard), Some(out)) => {
                    let s = reinbot_reward::dataset::reward_shard(
                        &dir,
                        &cfg,
                        shard,
                        out,
                        args.force,
                        args.workers,
                        &tick,
                    )
                    .with_context(|| {
                        format!("computing rewards for shard {shard} of {}", dir.display())
                    })?;
                    bar.finish_and_clear();
                    eprintln!(
                        "{}: shard {shard}, rewards for {} episodes, {} frames in {:.1} s → {}",
                        dir.display(),
                        s.episodes,
                        s.frames,
                        s.seconds,
                        out.display()
                    );
                    return Ok(());
                }
                _ => reward_dataset(&dir, &cfg, args.force, args.workers, &tick)
                    .with_context(|| format!("computing rewards for {}", dir.display()))?,
            };
            bar.finish_and_clear();
            if !args.json || !args.summary {
                if s.computed {
                    eprintln!(
                        "{}: rewards for {} episodes, {} frames in {:.1} s ({:.0} frames/s)",
                        dir.display(),
                        s.episodes,
                        s.frames,
                        s.seconds,
                        s.frames_per_s
                    );
                } else {
                    eprintln!(
                        "{}: rewards already computed with this config (--force recomputes)",
                        dir.display()
                    );
                }
            }
            if let Some(e) = args.plot {
                for path in plot(&dir, e, &args.out, &cfg)? {
                    eprintln!("wrote {}", path.display());
                }
            }
            if args.summary {
                let sum = summarise(&dir)?;
                if args.json {
                    let v = serde_json::json!({"by_source": sum.by_source, "by_task": sum.by_task});
                    println!("{}", serde_json::to_string_pretty(&v)?);
                } else {
                    println!(
                        "{:<16} {:<10} {:>8} {:>9} {:>8}",
                        "mode", "source", "episodes", "mean g0", "std"
                    );
                    for (mode, by) in &sum.by_source {
                        for (src, st) in by {
                            println!(
                                "{:<16} {:<10} {:>8} {:>9.3} {:>8.3}",
                                mode, src, st.episodes, st.mean, st.std
                            );
                        }
                    }
                }
            } else if args.json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            }
        }
    }
    Ok(())
}

/// Writes `episode_<e>.png` and `rtg_by_source.png` under `out`.
fn plot(dir: &Path, e: usize, out: &Path, cfg: &RewardConfig) -> Result<Vec<PathBuf>> {
    use reinbot_core::plot::histogram_figure;
    use reinbot_core::vocab::{PerComponent, RewardComponent};
    use reinbot_data::Column;
    use reinbot_reward::dataset::{COMPONENTS, IS_SUBGOAL};
    use reinbot_reward::plot::episode_figure;
    let ds = reinbot_data::LeRobotDataset::open(dir)?;
    let ep = ds.read_episode(e)?;
    let comps = match ep.columns.get(COMPONENTS) {
        Some(Column::F32 { values, .. }) => values
            .chunks_exact(RewardComponent::COUNT)
            .map(|c| std::array::from_fn(|i| c[i]))
            .collect::<Vec<PerComponent<f32>>>(),
        _ => anyhow::bail!(
            "{}: episode {e} has no `{COMPONENTS}` column; run `reinbot reward {}` first",
            dir.display(),
            dir.display()
        ),
    };
    let total: Vec<f32> = ep
        .columns
        .get(reinbot_core::columns::REWARD)
        .map(|c| (0..c.len()).map(|t| c.row(t)[0]).collect())
        .unwrap_or_default();
    let subgoals: Vec<usize> = match ep.columns.get(IS_SUBGOAL) {
        Some(Column::Bool(v)) => v
            .iter()
            .enumerate()
            .filter(|(_, b)| **b)
            .map(|(t, _)| t)
            .collect(),
        _ => Vec::new(),
    };
    let [j0, j1] = cfg.subgoals.joints;
    let state = ep
        .columns
        .get(reinbot_core::columns::STATE)
        .with_context(|| format!("no {} column", reinbot_core::columns::STATE))?;
    let joints: Vec<Vec<f32>> = (0..state.len())
        .map(|t| {
            let r = state.row(t);
            r[j0.min(r.len())..j1.min(r.len())].to_vec()
        })
        .collect();
    // reinbot-sim's gantry joints have names; other robots get indices.
    let sim_names = ["joint x", "joint y", "joint z", "joint yaw"];
    let names: Vec<String> = (j0..j1)
        .map(|j| {
            if state.dim() == reinbot_sim::ROBOT_OBS_DIM && (7..11).contains(&j) {
                sim_names[j - 7].to_string()
            } else {
                format!("state[{j}]")
            }
        })
        .collect();
    let name_refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    let title = format!(
        "episode {e}: {} ({}{}, {} steps, {} sub-goals)",
        if ep.instruction.is_empty() {
            "unlabeled play"
        } else {
            &ep.instruction
        },
        ep.meta.source.name(),
        if ep.meta.success {
            ", success"
        } else {
            ", failure"
        },
        ep.len(),
        subgoals.len()
    );
    let fig = episode_figure(&title, &joints, &name_refs, &subgoals, &comps, &total);
    let ep_path = out.join(format!("episode_{e}.png"));
    reinbot_core::image::write_png(&ep_path, &fig)?;
    let sum = summarise(dir)?;
    let mut groups: std::collections::BTreeMap<String, Vec<f64>> =
        std::collections::BTreeMap::new();
    for (src, g) in sum.episode_returns {
        groups.entry(src).or_default().push(g);
    }
    let groups: Vec<(String, Vec<f64>)> = groups.into_iter().collect();
    let hist = histogram_figure(
        &format!("return-to-go g0 by data source ({})", dir.display()),
        "g0 (dense, length-normalised)",
        "episodes",
        &groups,
        30,
    );
    let hist_path = out.join("rtg_by_source.png");
    reinbot_core::image::write_png(&hist_path, &hist)?;
    Ok(vec![ep_path, hist_path])
}

//! `reinbot train` and `reinbot plot`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use reinbot_core::{
    Preset, RewardComponent, RewardMode, RtgConditioning, RtgScale, RwrWeighting, Stage, Variant,
};
use reinbot_train::{TrainConfig, TrainOptions, train};

#[derive(Args)]
pub struct TrainArgs {
    /// Run config (TOML). Without it, the preset's defaults; flags override either.
    #[arg(long)]
    config: Option<PathBuf>,
    /// The dataset (after `reinbot reward`).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Run directory [default: runs/<variant>-<preset>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Model preset when no config is given.
    #[arg(long, value_enum, default_value_t = Preset::Small)]
    preset: Preset,
    /// What is trained [default: reinbot].
    #[arg(long, value_enum)]
    variant: Option<Variant>,
    /// Which episodes [default: pretrain].
    #[arg(long, value_enum)]
    stage: Option<Stage>,
    /// Start from this run or model directory (fine-tuning).
    #[arg(long)]
    init_from: Option<PathBuf>,
    /// Which return the RTG head learns (and RWR weights by) [default: dense_full].
    #[arg(long, value_enum)]
    reward_mode: Option<RewardMode>,
    /// Drop reward component r_i (i = 1..4) from the RTG ("w/o r_i"); repeatable.
    #[arg(long)]
    without: Vec<usize>,
    /// Expectile m of the RTG loss.
    #[arg(long)]
    expectile: Option<f64>,
    /// λ, the weight of the RTG loss (L_RTG is on the raw return scale whatever --rtg-scale).
    #[arg(long)]
    rtg_weight: Option<f64>,
    /// Weight each step's action loss by exp(β·advantage), the advantage being the true minus
    /// the RTG head's predicted return-to-go, standardised per batch (ours; 0: the paper's).
    #[arg(long, value_name = "BETA")]
    advantage_beta: Option<f64>,
    /// What that advantage measures: `return` (the RTG vector) or `outcome` (the episode's
    /// success; the RTG head then also predicts it).
    #[arg(long, value_enum, requires = "advantage_beta")]
    advantage_signal: Option<reinbot_core::AdvantageSignal>,
    /// What the RTG head's targets are divided by [default: raw, the paper's scale].
    #[arg(long, value_enum)]
    rtg_scale: Option<RtgScale>,
    /// What conditions the action decoder besides [ACTION] [default: hidden].
    #[arg(long, value_enum)]
    rtg_conditioning: Option<RtgConditioning>,
    /// With value conditioning: probability of zeroing a training window's return.
    #[arg(long)]
    value_dropout: Option<f64>,
    /// The action decoder does not read ĝ_hidden (the RTG head becomes auxiliary; with value,
    /// outcome or success conditioning the value is all it reads of the return).
    #[arg(long)]
    no_hidden_to_actions: bool,
    /// The RTG decoder's gradient stops at the backbone: the return is estimated from features
    /// the action loss alone shapes (ours; the paper lets it through).
    #[arg(long)]
    detach_rtg: bool,
    /// Weight of the outcome loss with outcome or success conditioning [default: 1].
    #[arg(long)]
    outcome_weight: Option<f64>,
    /// How RWR weighs the action loss by the discounted return [default: return].
    #[arg(long, value_enum)]
    rwr_weighting: Option<RwrWeighting>,
    /// Seed of every random choice (init, order, augmentation, noise).
    #[arg(long)]
    seed: Option<u64>,
    /// Stop after this many optimiser steps (overrides --epochs).
    #[arg(long)]
    steps: Option<usize>,
    /// Passes over the training windows.
    #[arg(long)]
    epochs: Option<f64>,
    /// Windows per step.
    #[arg(long)]
    batch: Option<usize>,
    /// Threads each step's batch is split over (data-parallel shards; default 2).
    #[arg(long)]
    shards: Option<usize>,
    /// Windows per forward pass within a shard (gradients summed; bounds memory).
    #[arg(long)]
    micro_batch: Option<usize>,
    /// Peak learning rate (after warm-up, before the cosine decay).
    #[arg(long)]
    lr: Option<f64>,
    /// Write a checkpoint every N steps (the last few are kept).
    #[arg(long)]
    checkpoint_every: Option<usize>,
    /// Cameras to use (comma-separated dataset keys or their last part, e.g. `corner`; `none`
    /// for a proprio + language policy without vision) [default: the embodiment's, which
    /// inferred is every camera the dataset has].
    #[arg(long, value_delimiter = ',')]
    cameras: Vec<String>,
    /// The robot's conventions (TOML: `reinbot dataset inspect DIR --write FILE` writes one)
    /// [default: the config's [embodiment], else the dataset's meta/embodiment.toml, else
    /// inferred from the data and printed].
    #[arg(long, value_name = "FILE")]
    embodiment: Option<PathBuf>,
    /// Give the network the scene-state token: the dataset's `observation.environment_state`
    /// (the simulator's `scene_obs`: the drawer's, door's, button's, switch's, LED's and bulb's
    /// states and the blocks' poses), as the robot's state is given.
    #[arg(long)]
    scene_state: bool,
    /// Continue the run in --out from its latest checkpoint.
    #[arg(long)]
    resume: bool,
    /// Print the resolved config and stop.
    #[arg(long)]
    dry_run: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

pub fn resolve(args: &TrainArgs) -> Result<TrainConfig> {
    let mut cfg = match &args.config {
        Some(path) => TrainConfig::from_toml(path)?,
        None => {
            let dataset = args
                .dataset
                .clone()
                .context("give --dataset (or a --config that names one)")?;
            let variant = args.variant.unwrap_or(Variant::Reinbot);
            let out = args
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from(format!("runs/{variant}-{}", args.preset)));
            TrainConfig::for_preset(args.preset, &dataset, &out)
        }
    };
    if let Some(d) = &args.dataset {
        cfg.data.dataset = d.clone();
    }
    if let Some(o) = &args.out {
        cfg.out = o.clone();
    }
    if let Some(v) = args.variant {
        cfg.variant = v;
    }
    if let Some(s) = args.stage {
        cfg.stage = s;
    }
    if let Some(p) = &args.init_from {
        cfg.init_from = Some(p.clone());
    }
    if let Some(m) = args.reward_mode {
        cfg.reward_mode = m;
    }
    for &i in &args.without {
        let Some(c) = RewardComponent::from_number(i) else {
            bail!(
                "--without takes a reward component 1..{}, got {i}",
                RewardComponent::COUNT
            );
        };
        cfg.components[c.index()] = false;
    }
    if let Some(m) = args.expectile {
        cfg.model.loss.expectile = m;
    }
    if let Some(l) = args.rtg_weight {
        cfg.model.loss.rtg = l;
    }
    if let Some(beta) = args.advantage_beta {
        let signal = args
            .advantage_signal
            .unwrap_or(cfg.model.loss.advantage_signal);
        cfg.model.weight_actions_by_advantage(beta, signal);
    }
    if let Some(s) = args.rtg_scale {
        cfg.data.rtg_scale = s;
    }
    if let Some(w) = args.rwr_weighting {
        cfg.rwr_weighting = w;
    }
    if let Some(r) = cfg.model.rtg.as_mut() {
        if let Some(c) = args.rtg_conditioning {
            r.conditioning = c;
        }
        if let Some(p) = args.value_dropout {
            r.value_dropout = p;
        }
        if args.no_hidden_to_actions {
            r.hidden_to_actions = false;
        }
        if args.detach_rtg {
            r.detach_backbone = true;
        }
    }
    if let Some(w) = args.outcome_weight {
        cfg.model.loss.outcome = w;
    }
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    if let Some(s) = args.steps {
        cfg.optim.max_steps = Some(s);
    }
    if let Some(e) = args.epochs {
        cfg.optim.epochs = e;
        if args.steps.is_none() {
            cfg.optim.max_steps = None;
        }
    }
    if let Some(s) = args.shards {
        cfg.optim.shards = s.max(1);
    }
    if args.micro_batch.is_some() {
        cfg.optim.micro_batch = args.micro_batch;
    }
    if let Some(b) = args.batch {
        cfg.optim.batch = b;
    }
    if let Some(lr) = args.lr {
        cfg.optim.lr = lr;
    }
    if let Some(c) = args.checkpoint_every {
        cfg.checkpoint_every = c;
    }
    if let Some(path) = &args.embodiment {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the embodiment {}", path.display()))?;
        cfg.embodiment = Some(
            reinbot_core::Embodiment::from_toml_str(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?,
        );
    }
    // The embodiment (given, stored beside the data, or inferred) fits the network to the data.
    let ds = reinbot_data::lerobot::LeRobotDataset::open(&cfg.data.dataset)
        .with_context(|| format!("opening the training data {}", cfg.data.dataset.display()))?;
    let resolved = cfg.fit_to_dataset(&ds)?;
    eprint!("{}", resolved.report(&cfg.data.dataset));
    if !args.cameras.is_empty() {
        cfg.use_cameras(&args.cameras)?;
    }
    if args.scene_state {
        cfg.use_scene_state(&reinbot_data::lerobot::LeRobotDataset::open(
            &cfg.data.dataset,
        )?)?;
    }
    Ok(cfg)
}

pub fn run(args: TrainArgs) -> Result<()> {
    let cfg = resolve(&args)?;
    if args.dry_run {
        print!("{}", cfg.to_toml());
        return Ok(());
    }
    eprintln!(
        "training {} ({} preset, {} stage, reward {}) on {} → {}",
        cfg.variant,
        cfg.model.preset,
        cfg.stage,
        cfg.reward_mode,
        cfg.data.dataset.display(),
        cfg.out.display()
    );
    let s = train(
        &cfg,
        &TrainOptions {
            resume: args.resume,
            progress: true,
            stop_after: None,
        },
    )?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        let first = s.losses.first().copied().unwrap_or(f32::NAN);
        let last = s.losses.last().copied().unwrap_or(f32::NAN);
        println!(
            "{} steps ({} windows) in {:.0} s, {:.1} samples/s; train loss {first:.4} → {last:.4}; validation {} → {}",
            s.steps,
            s.train_windows,
            s.seconds,
            s.samples_per_s,
            s.first_val_loss.map_or("-".into(), |v| format!("{v:.4}")),
            s.last_val_loss.map_or("-".into(), |v| format!("{v:.4}")),
        );
        println!(
            "model: {}  curves: {}",
            s.run_dir.join("model").display(),
            s.run_dir.join("loss.png").display()
        );
    }
    Ok(())
}

#[derive(Args)]
pub struct PlotArgs {
    /// A run directory.
    run: PathBuf,
}

pub fn plot(args: PlotArgs) -> Result<()> {
    let metrics = args.run.join(reinbot_train::run::METRICS);
    let img = reinbot_train::plot::loss_figure(&metrics, &args.run.display().to_string())?;
    let out = args.run.join("loss.png");
    reinbot_core::image::write_png(&out, &img)?;
    println!("{}", out.display());
    Ok(())
}

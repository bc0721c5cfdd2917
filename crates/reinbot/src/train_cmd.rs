//! `reinbot train` and `reinbot plot`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use reinbot_core::{Preset, Variant};
use reinbot_train::{TrainConfig, TrainOptions, TrainOverrides, train};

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
    /// Changes to the config: variant, return, losses, budget.
    #[command(flatten)]
    overrides: TrainOverrides,
    /// Cameras to use (comma-separated dataset keys or their last part, e.g. `corner`; `none`
    /// for a proprio + language policy without vision) [default: the embodiment's, which
    /// inferred is every camera the dataset has].
    #[arg(long)]
    cameras: Option<reinbot_core::CameraChoice>,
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
    /// The frozen image encoder: a ViT-MAE folder as transformers saves it (config.json,
    /// model.safetensors, preprocessor_config.json). The paper's: `huggingface-cli download
    /// facebook/vit-mae-base --local-dir DIR`. Its sizes and input size override the preset's.
    #[arg(long, value_name = "DIR")]
    vision_weights: Option<PathBuf>,
    /// The frozen text encoder: a CLIP folder as transformers saves it (config.json,
    /// model.safetensors, vocab.json, merges.txt). The paper's: `huggingface-cli download
    /// openai/clip-vit-base-patch32 --local-dir DIR`.
    #[arg(long, value_name = "DIR")]
    text_weights: Option<PathBuf>,
    /// Where the model asks for pretrained encoders and none are given, freeze a random ViT
    /// and give each instruction a fixed random vector (checks the pipeline at the real sizes;
    /// the result means nothing).
    #[arg(long)]
    random_encoders: bool,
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
            let variant = args.overrides.variant_over(Variant::Reinbot);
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
    args.overrides.apply(&mut cfg)?;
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
    if let Some(cameras) = &args.cameras {
        cfg.use_cameras(cameras)?;
    }
    if args.scene_state {
        cfg.use_scene_state(&ds)?;
    }
    cfg.random_encoders |= args.random_encoders;
    let fitted = cfg.use_encoders(args.vision_weights.as_deref(), args.text_weights.as_deref())?;
    for line in fitted {
        eprintln!("encoders: {line}");
    }
    // Refuses missing weights (saying where to get them) before anything is written.
    cfg.resolved_model()?;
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

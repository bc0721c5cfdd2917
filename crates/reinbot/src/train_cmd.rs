//! `reinbot train`, `reinbot features` and `reinbot plot`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use reinbot_core::{Preset, Variant};
use reinbot_train::feature_store::FeatureDtype;
use reinbot_train::{TrainConfig, TrainOptions, TrainOverrides, train};

/// What fixes the network and how it sees the data: shared by `train` and `features`, so that a
/// feature store is made for exactly the cameras and encoder a run uses.
#[derive(Args)]
pub struct ModelSetup {
    /// Run config (TOML). Without it, the preset's defaults; flags override either.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Model preset when no config is given.
    #[arg(long, value_enum, default_value_t = Preset::Small)]
    preset: Preset,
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
}

#[derive(Args)]
pub struct TrainArgs {
    /// The dataset (after `reinbot reward`).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Run directory [default: runs/<variant>-<preset>].
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    setup: ModelSetup,
    /// Changes to the config: variant, return, losses, budget.
    #[command(flatten)]
    overrides: TrainOverrides,
    /// Read the frozen ViT's features from the dataset's store (`reinbot features`, same
    /// flags) instead of computing them.
    #[arg(long)]
    feature_store: bool,
    /// Continue the run in --out from its latest checkpoint.
    #[arg(long)]
    resume: bool,
    /// Where the step runs: cpu, wgpu[:N], vulkan[:N] or cuda[:N]; several joined by commas
    /// (`wgpu:0,wgpu:1`) split each batch over them (`reinbot devices` lists what there is).
    #[arg(long, default_value = "cpu")]
    device: reinbot_core::Devices,
    /// Print the resolved config and stop.
    #[arg(long)]
    dry_run: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

impl ModelSetup {
    /// The run config these flags, `dataset`, `out` and `overrides` make, fitted to the data
    /// and to the encoders' weights (each inference printed); missing weights are refused here.
    pub fn resolve(
        &self,
        dataset: Option<&PathBuf>,
        out: Option<&PathBuf>,
        overrides: &TrainOverrides,
    ) -> Result<TrainConfig> {
        let mut cfg = match &self.config {
            Some(path) => TrainConfig::from_toml(path)?,
            None => {
                let dataset = dataset.context("give --dataset (or a --config that names one)")?;
                let variant = overrides.variant_over(Variant::Reinbot);
                let out = out
                    .cloned()
                    .unwrap_or_else(|| PathBuf::from(format!("runs/{variant}-{}", self.preset)));
                TrainConfig::for_preset(self.preset, dataset, &out)
            }
        };
        if let Some(d) = dataset {
            cfg.data.dataset = d.clone();
        }
        if let Some(o) = out {
            cfg.out = o.clone();
        }
        overrides.apply(&mut cfg)?;
        if let Some(path) = &self.embodiment {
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
        if let Some(cameras) = &self.cameras {
            cfg.use_cameras(cameras)?;
        }
        if self.scene_state {
            cfg.use_scene_state(&ds)?;
        }
        cfg.random_encoders |= self.random_encoders;
        let fitted =
            cfg.use_encoders(self.vision_weights.as_deref(), self.text_weights.as_deref())?;
        for line in fitted {
            eprintln!("encoders: {line}");
        }
        // Refuses missing weights (saying where to get them) before anything is written.
        cfg.resolved_model()?;
        Ok(cfg)
    }
}

pub fn resolve(args: &TrainArgs) -> Result<TrainConfig> {
    let mut cfg = args
        .setup
        .resolve(args.dataset.as_ref(), args.out.as_ref(), &args.overrides)?;
    cfg.data.feature_store |= args.feature_store;
    Ok(cfg)
}

#[derive(Args)]
pub struct FeaturesArgs {
    /// The dataset (after `reinbot reward`); the store goes to DATASET/features.
    dataset: PathBuf,
    /// The network the features are for: give the flags (or --config) the training will get.
    #[command(flatten)]
    setup: ModelSetup,
    /// How the features are stored.
    #[arg(long, value_enum, default_value_t)]
    dtype: FeatureDtype,
    /// Where the ViT runs: cpu, wgpu[:N], vulkan[:N] or cuda[:N] (`reinbot devices`).
    #[arg(long, default_value = "cpu")]
    device: reinbot_core::DeviceSpec,
}

/// `reinbot features`: every frame through the frozen ViT once, into the dataset's store.
pub fn features(args: FeaturesArgs) -> Result<()> {
    let cfg = args
        .setup
        .resolve(Some(&args.dataset), None, &TrainOverrides::default())?;
    let bar = indicatif::ProgressBar::new(0).with_style(
        indicatif::ProgressStyle::with_template("features {bar:30} {pos}/{len} frames {eta}")
            .expect("template"),
    );
    let started = std::time::Instant::now();
    let meta = reinbot_train::feature_store::write_store(
        &cfg,
        args.dtype,
        args.device,
        &|done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
    )?;
    bar.finish_and_clear();
    let frames: usize = meta.frames.iter().sum();
    let bytes = frames * meta.cameras.len() * meta.tokens * meta.width * args.dtype.bytes();
    println!(
        "{} frames × {} cameras × {}×{} {} ({:.1} MB) in {:.1} s → {}",
        frames,
        meta.cameras.len(),
        meta.tokens,
        meta.width,
        format!("{:?}", meta.dtype).to_lowercase(),
        bytes as f64 / 1e6,
        started.elapsed().as_secs_f64(),
        args.dataset
            .join(reinbot_train::feature_store::STORE_DIR)
            .display()
    );
    Ok(())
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
            device: args.device.clone(),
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

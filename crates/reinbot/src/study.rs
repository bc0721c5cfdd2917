//! Studies that train and evaluate several variants on one mixed dataset: `reinbot demo`
//! (ReinboT vs GR-1, small), `reinbot bench table1` (the paper's Table 1 rows) and
//! `reinbot bench table2` (reward ablations).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use reinbot_data::collect::collect;
use reinbot_eval::{EvalConfig, EvalResults, NetworkPolicy, evaluate, table};
use reinbot_reward::reward::RewardConfig;
use reinbot_sim::config::SimConfig;
use reinbot_train::{Stage, TrainConfig, TrainOptions, Variant, train};
use serde::Serialize;

#[derive(Args, Clone)]
pub struct StudyArgs {
    /// Output folder (dataset, runs, tables, plots).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Data recipe: tiny, demo, articulated, paper or a TOML file.
    #[arg(long, default_value = "demo")]
    pub recipe: String,
    /// Model preset.
    #[arg(long, default_value = "small")]
    pub preset: String,
    /// Pre-training steps on all data.
    #[arg(long, default_value_t = 150)]
    pub pretrain_steps: usize,
    /// Fine-tuning steps on the annotated episodes.
    #[arg(long, default_value_t = 50)]
    pub finetune_steps: usize,
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    /// Evaluation chains per variant.
    #[arg(long, default_value_t = 20)]
    pub chains: usize,
    #[arg(long, default_value_t = 240)]
    pub ep_len: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value_t = 10)]
    pub envs: usize,
    /// How predicted chunks become actions: first (re-plan every step, GR-1's loop), chunk
    /// (open loop), ensemble (ACT's temporal ensembling). Ensemble is the default because
    /// re-planning every step hesitates where the data hesitates (`turn_on_led`, 30 clean
    /// demos, tiny GR-1: first 0/16, ensemble 16/16).
    #[arg(long, value_parser = ["first", "chunk", "ensemble"], default_value = "ensemble")]
    pub execution: String,
    /// Collect and evaluate these tasks only (comma-separated; default: the recipe's, else
    /// all 27). Chains of five need at least five task categories.
    #[arg(long, value_delimiter = ',')]
    pub tasks: Vec<String>,
    /// Run only the rows whose name contains one of these (comma-separated, case-insensitive).
    #[arg(long, value_delimiter = ',')]
    pub rows: Vec<String>,
    /// Cameras the networks use (comma-separated keys, or `none`: proprio + language only)
    /// [default: both of the simulator's].
    #[arg(long, value_delimiter = ',')]
    pub cameras: Vec<String>,
    /// Recollect the dataset and retrain everything.
    #[arg(long)]
    pub force: bool,
}

impl StudyArgs {
    /// The tasks the study collects and evaluates: `--tasks`, else the recipe's.
    pub fn tasks(&self) -> Result<Vec<String>> {
        if !self.tasks.is_empty() {
            return Ok(self.tasks.clone());
        }
        Ok(crate::data_cmd::load_recipe(&self.recipe)?.tasks)
    }

    /// The rows `--rows` selects (all when it is empty); an error when it selects none.
    pub fn select(&self, rows: Vec<Row>) -> Result<Vec<Row>> {
        if self.rows.is_empty() {
            return Ok(rows);
        }
        let names: Vec<&str> = rows.iter().map(|r| r.name).collect();
        let picked: Vec<Row> = rows
            .iter()
            .filter(|r| {
                self.rows
                    .iter()
                    .any(|p| r.name.to_lowercase().contains(&p.to_lowercase()))
            })
            .cloned()
            .collect();
        anyhow::ensure!(
            !picked.is_empty(),
            "--rows {:?} matches none of the rows: {}",
            self.rows,
            names.join("; ")
        );
        Ok(picked)
    }
}

/// One row of a study.
#[derive(Debug, Clone)]
pub struct Row {
    pub name: &'static str,
    pub variant: Variant,
    pub reward_mode: &'static str,
    pub without: Option<usize>,
    /// GR-1 trained on the annotated episodes only (no pre-training).
    pub annotated_only: bool,
    /// The RTG loss's expectile m (the preset's, 0.9, when `None`).
    pub expectile: Option<f64>,
}

impl Row {
    /// Pre-trained on all data, fine-tuned on the annotated episodes, every reward component.
    pub fn new(name: &'static str, variant: Variant, reward_mode: &'static str) -> Self {
        Self {
            name,
            variant,
            reward_mode,
            without: None,
            annotated_only: false,
            expectile: None,
        }
    }
}

pub fn demo_rows() -> Vec<Row> {
    vec![
        Row::new("ReinboT (dense, full)", Variant::Reinbot, "dense_full"),
        Row::new("GR-1 (all data)", Variant::Gr1, "dense_full"),
    ]
}

pub fn table1_rows() -> Vec<Row> {
    vec![
        Row {
            annotated_only: true,
            ..Row::new("GR-1 (annotated data)", Variant::Gr1, "dense_full")
        },
        Row::new("GR-1 (all data)", Variant::Gr1, "dense_full"),
        Row::new("RWR (sparse)", Variant::Rwr, "sparse"),
        Row::new("RWR (sub-goal sparse)", Variant::Rwr, "subgoal_sparse"),
        Row::new("RWR (dense)", Variant::Rwr, "dense_single"),
        Row::new("ReinboT (sparse)", Variant::Reinbot, "sparse"),
        Row::new(
            "ReinboT (sub-goal sparse)",
            Variant::Reinbot,
            "subgoal_sparse",
        ),
        Row::new("ReinboT (dense, single)", Variant::Reinbot, "dense_single"),
        Row::new("ReinboT (dense, full)", Variant::Reinbot, "dense_full"),
    ]
}

pub fn table2_rows() -> Vec<Row> {
    let without = |name, i| Row {
        without: Some(i),
        ..Row::new(name, Variant::Reinbot, "dense_full")
    };
    vec![
        Row::new("ReinboT (full)", Variant::Reinbot, "dense_full"),
        without("w/o r1 (sub-goal achievement)", 1),
        without("w/o r2 (task progress)", 2),
        without("w/o r3 (behaviour smoothness)", 3),
        without("w/o r4 (task completion)", 4),
        Row::new("w/o ReturnToGo (GR-1)", Variant::Gr1, "dense_full"),
    ]
}

/// Fig. 5: ReinboT trained with several expectiles m; the figure overlays each one's predicted
/// RTG on the dataset's.
pub fn fig5_rows() -> Vec<Row> {
    let m = |name, m| Row {
        expectile: Some(m),
        ..Row::new(name, Variant::Reinbot, "dense_full")
    };
    vec![
        m("ReinboT m = 0.5", 0.5),
        m("ReinboT m = 0.7", 0.7),
        m("ReinboT m = 0.9", 0.9),
        m("ReinboT m = 0.99", 0.99),
    ]
}

#[derive(Serialize)]
struct StudyRecord<'a> {
    rows: Vec<(String, &'a EvalResults, f64)>,
    preset: &'a str,
    recipe: &'a str,
    tasks: &'a [String],
    cameras: &'a [String],
    pretrain_steps: usize,
    finetune_steps: usize,
    batch: usize,
    seed: u64,
    chains: usize,
    execution: &'a str,
    seconds: f64,
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect::<String>()
        .split('-')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}

/// Collects and rewards the study's dataset unless it is already there.
pub fn dataset(args: &StudyArgs, out: &Path) -> Result<PathBuf> {
    let data = out.join("data");
    let rewarded = data.join("meta").join(reinbot_reward::dataset::CONFIG_FILE);
    if rewarded.exists() && !args.force {
        eprintln!("using the dataset in {}", data.display());
        return Ok(data);
    }
    let mut recipe = crate::data_cmd::load_recipe(&args.recipe)?;
    recipe.seed = args.seed;
    recipe.tasks = args.tasks()?;
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template("collect {bar:30} {pos}/{len} episodes [{elapsed} < {eta}]")
            .expect("template"),
    );
    let t = Instant::now();
    let s = collect(&recipe, &data, 0, true, &|d, n| {
        bar.set_length(n as u64);
        bar.set_position(d as u64);
    })?;
    bar.finish_and_clear();
    eprintln!(
        "collected {} episodes ({} frames) in {:.0} s",
        s.written.episodes,
        s.written.frames,
        t.elapsed().as_secs_f64()
    );
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template("reward  {bar:30} {pos}/{len} episodes [{elapsed} < {eta}]")
            .expect("template"),
    );
    let t = Instant::now();
    reinbot_reward::dataset::reward_dataset(&data, &RewardConfig::default(), true, 0, &|d, n| {
        bar.set_length(n as u64);
        bar.set_position(d as u64);
    })?;
    bar.finish_and_clear();
    eprintln!("rewards computed in {:.0} s", t.elapsed().as_secs_f64());
    Ok(data)
}

fn train_row(row: &Row, args: &StudyArgs, data: &Path, dir: &Path) -> Result<PathBuf> {
    let base = |stage: Stage, out: PathBuf, steps: usize| -> Result<TrainConfig> {
        let mut cfg = TrainConfig::for_preset(&args.preset, data, &out)?;
        cfg.variant = row.variant;
        cfg.reward_mode = row.reward_mode.into();
        if let Some(i) = row.without {
            cfg.components[i - 1] = false;
        }
        if let Some(m) = row.expectile {
            cfg.model.loss.expectile = m;
        }
        cfg.stage = stage;
        cfg.seed = args.seed;
        cfg.optim.batch = args.batch;
        cfg.optim.max_steps = Some(steps);
        cfg.optim.warmup_epochs = 0.0;
        cfg.checkpoint_every = steps.max(1);
        cfg.val_every = (steps / 4).max(1);
        cfg.val_windows = 64;
        cfg.adapt_to_dataset(&reinbot_data::lerobot::LeRobotDataset::open(data)?);
        if !args.cameras.is_empty() {
            cfg.use_cameras(&args.cameras)?;
        }
        Ok(cfg)
    };
    let run = |cfg: &TrainConfig| -> Result<()> {
        if cfg.out.join("model").join("model.safetensors").exists() && !args.force {
            return Ok(());
        }
        let _ = std::fs::remove_dir_all(&cfg.out);
        let s = train(
            cfg,
            &TrainOptions {
                progress: true,
                ..Default::default()
            },
        )?;
        eprintln!(
            "  {} steps in {:.0} s ({:.1} samples/s), loss {:.3} → {:.3}",
            s.steps,
            s.seconds,
            s.samples_per_s,
            s.losses.first().copied().unwrap_or(f32::NAN),
            s.losses.last().copied().unwrap_or(f32::NAN)
        );
        Ok(())
    };
    let mut last = None;
    if !row.annotated_only && args.pretrain_steps > 0 {
        let cfg = base(Stage::Pretrain, dir.join("pretrain"), args.pretrain_steps)?;
        eprintln!("{}: pre-training on all data", row.name);
        run(&cfg)?;
        last = Some(cfg.out.clone());
    }
    let ft_steps = if row.annotated_only {
        args.pretrain_steps + args.finetune_steps
    } else {
        args.finetune_steps
    };
    if ft_steps > 0 {
        let mut cfg = base(Stage::Finetune, dir.join("finetune"), ft_steps)?;
        cfg.init_from = last.clone();
        eprintln!("{}: fine-tuning on annotated data", row.name);
        run(&cfg)?;
        last = Some(cfg.out.clone());
    }
    last.context("nothing to train: both step counts are 0")
}

/// Trains and evaluates every row; writes `table.md`, `table.json` and plots into `out`.
pub fn run_study(
    title: &str,
    rows: &[Row],
    args: &StudyArgs,
    out: &Path,
) -> Result<Vec<(String, EvalResults)>> {
    let started = Instant::now();
    let rows = args.select(rows.to_vec())?;
    std::fs::create_dir_all(out)?;
    let data = dataset(args, out)?;
    let tasks = args.tasks()?;
    let mut results = Vec::new();
    for row in &rows {
        let dir = out.join(slug(row.name));
        let model = train_row(row, args, &data, &dir)?;
        let cfg = EvalConfig {
            chains: args.chains,
            seed: args.seed,
            ep_len: args.ep_len,
            suite: "standard".into(),
            envs: args.envs,
            gifs: 2,
            gif_dir: Some(dir.join("gifs")),
            progress: true,
            tasks: tasks.clone(),
            ..EvalConfig::default()
        };
        eprintln!("{}: evaluating {} chains", row.name, cfg.chains);
        let mut policy = NetworkPolicy::load(
            &model,
            cfg.envs.min(cfg.chains).max(1),
            crate::eval_cmd::execution(&args.execution),
        )?;
        let r = evaluate(&mut policy, row.name, &SimConfig::default(), &cfg)?;
        std::fs::write(dir.join("results.json"), serde_json::to_string_pretty(&r)?)?;
        if !r.predicted_rtg.is_empty() {
            let title = format!(
                "{}: predicted RTG during evaluation vs the dataset's RTG",
                r.policy
            );
            let out = dir.join("rtg_predicted_vs_data.png");
            rtg_figure(&data, row.reward_mode, &title, &[&r], &out)?;
        }
        results.push((row.name.to_string(), r));
    }
    // The dense-return rows together, one colour each (Fig. 5 when they differ in m).
    let dense: Vec<&EvalResults> = rows
        .iter()
        .zip(&results)
        .filter(|(row, (_, r))| row.reward_mode == "dense_full" && !r.predicted_rtg.is_empty())
        .map(|(_, (_, r))| r)
        .collect();
    if dense.len() >= 2 {
        let title = "predicted RTG during evaluation vs the dataset's RTG (dense, full)";
        rtg_figure(
            &data,
            "dense_full",
            title,
            &dense,
            &out.join("rtg_predicted_vs_data.png"),
        )?;
    }
    let seconds = started.elapsed().as_secs_f64();
    let only: Vec<EvalResults> = results.iter().map(|r| r.1.clone()).collect();
    let md = format!(
        "# {title}\n\npreset `{}`, cameras {}, recipe `{}`, tasks: {}, pre-training {} + fine-tuning {} steps at batch {}, seed {}, {} chains of 5, EP_LEN {}, execution `{}`; {:.0} s in all (`{}`).\n\n{}",
        args.preset,
        if args.cameras.is_empty() {
            "all".to_string()
        } else {
            args.cameras.join(", ")
        },
        args.recipe,
        if tasks.is_empty() {
            "all 27".to_string()
        } else {
            tasks.join(", ")
        },
        args.pretrain_steps,
        args.finetune_steps,
        args.batch,
        args.seed,
        args.chains,
        args.ep_len,
        args.execution,
        seconds,
        std::env::args().collect::<Vec<_>>().join(" "),
        table(&only)
    );
    std::fs::write(out.join("table.md"), &md)?;
    let record = StudyRecord {
        rows: results
            .iter()
            .map(|(n, r)| (n.clone(), r, r.avg_seq_len))
            .collect(),
        preset: &args.preset,
        recipe: &args.recipe,
        tasks: &tasks,
        cameras: &args.cameras,
        pretrain_steps: args.pretrain_steps,
        finetune_steps: args.finetune_steps,
        batch: args.batch,
        seed: args.seed,
        chains: args.chains,
        execution: &args.execution,
        seconds,
    };
    std::fs::write(
        out.join("table.json"),
        serde_json::to_string_pretty(&record)?,
    )?;
    println!("{md}");
    println!("{:.0} s; tables and plots in {}", seconds, out.display());
    Ok(results)
}

/// Fig. 5: the RTG each policy predicted during evaluation against the dataset's RTG under
/// `reward_mode`.
fn rtg_figure(
    data: &Path,
    reward_mode: &str,
    title: &str,
    results: &[&EvalResults],
    out: &Path,
) -> Result<()> {
    use reinbot_reward::dataset::{RTG, RTG_SPARSE, RTG_SUBGOAL_SPARSE};
    let key = match reward_mode {
        "sparse" => RTG_SPARSE,
        "subgoal_sparse" => RTG_SUBGOAL_SPARSE,
        _ => RTG,
    };
    let ds = reinbot_data::lerobot::LeRobotDataset::open(data)?;
    let mut data_rtg = Vec::new();
    for e in 0..ds.episodes().len() {
        let ep = ds.read_episode(e)?;
        if let Some((d, v)) = ep.f32(key) {
            data_rtg.extend(v.chunks(d).map(|row| row[0] as f64));
        }
    }
    let mut groups = vec![("dataset".to_string(), data_rtg)];
    for r in results {
        let name = if results.len() == 1 {
            "predicted".to_string()
        } else {
            r.policy.clone()
        };
        groups.push((name, r.predicted_rtg.iter().map(|x| *x as f64).collect()));
    }
    let img =
        reinbot_reward::plot::histogram_figure(title, "return-to-go (total)", "steps", &groups, 40);
    reinbot_sim::image_io::write_png(out, &img)?;
    Ok(())
}

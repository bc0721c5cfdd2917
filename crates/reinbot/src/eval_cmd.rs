//! `reinbot eval`: the CALVIN protocol in the built-in simulator.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use reinbot_core::{ChunkExecution, SceneName, Suite};
use reinbot_eval::{EvalConfig, EvalResults, ExpertPolicy, NetworkPolicy, Policy, evaluate, table};
use reinbot_sim::config::SimConfig;

#[derive(Args)]
pub struct EvalArgs {
    /// A run or model directory to evaluate.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Run the scripted expert through the same harness instead.
    #[arg(long)]
    pub expert: bool,
    #[arg(long, default_value_t = 100)]
    pub chains: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Evaluate under several seeds (seed, seed+1, …) and report the spread.
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// Evaluation suite.
    #[arg(long, value_enum, default_value_t = Suite::Standard)]
    pub suite: Suite,
    /// Table layout the chains run in (CALVIN's environments A–D).
    #[arg(long, value_enum, default_value_t = SceneName::A)]
    pub scene: SceneName,
    /// Steps per subtask.
    #[arg(long, default_value_t = 240)]
    pub ep_len: u32,
    /// Environments stepped together (one batched forward pass for all).
    #[arg(long, default_value_t = 16)]
    pub envs: usize,
    /// How predicted chunks become actions (ensemble is the default, as in the studies:
    /// re-planning every step stalls where the data pauses).
    #[arg(long, value_enum, default_value_t = ChunkExecution::Ensemble)]
    pub execution: ChunkExecution,
    /// Draw chains from these tasks only (comma-separated; default: all 33).
    #[arg(long, value_delimiter = ',')]
    pub tasks: Vec<reinbot_sim::Task>,
    /// Tasks per chain (CALVIN: 5; 1 gives single-task success rates).
    #[arg(long, default_value_t = reinbot_eval::CALVIN_CHAIN_LEN)]
    pub chain_len: usize,
    /// GIFs of the first N chains.
    #[arg(long, default_value_t = 3)]
    pub gifs: usize,
    /// Record the first --rrd-chains chains as rerun recordings in this directory
    /// (chain_000.rrd, …: cameras, state, action, predicted RTG and action chunks; open with
    /// `rerun DIR/chain_000.rrd`). Needs a build with `--features rerun`.
    #[arg(long, value_name = "DIR")]
    pub rrd: Option<PathBuf>,
    /// Chains --rrd records.
    #[arg(long, default_value_t = 3, requires = "rrd")]
    pub rrd_chains: usize,
    /// Where results.json and the GIFs go [default: CHECKPOINT/eval-SUITE, or runs/eval-expert].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print results.json to stdout.
    #[arg(long)]
    pub json: bool,
    /// Where the network acts: cpu, wgpu[:N], vulkan[:N] or cuda[:N] (`reinbot devices`).
    #[arg(long, default_value = "cpu")]
    pub device: reinbot_core::DeviceSpec,
}

/// Evaluates under each seed; the results, one per seed.
pub fn evaluate_args(
    args: &EvalArgs,
    name: &str,
    out: &std::path::Path,
    progress: bool,
) -> Result<Vec<EvalResults>> {
    let mut all = Vec::new();
    for k in 0..args.seeds.max(1) {
        let cfg = EvalConfig {
            chains: args.chains,
            seed: args.seed + k,
            ep_len: args.ep_len,
            suite: args.suite,
            scene: args.scene,
            envs: args.envs,
            gifs: if k == 0 { args.gifs } else { 0 },
            gif_dir: Some(out.join("gifs")),
            progress,
            tasks: args.tasks.clone(),
            chain_len: args.chain_len,
            action_noise: 0.0,
        };
        let mut policy: Box<dyn Policy> = if args.expert {
            Box::new(ExpertPolicy::new(cfg.envs))
        } else {
            let ckpt = args.checkpoint.as_ref().expect("checked");
            Box::new(NetworkPolicy::load(
                ckpt,
                cfg.envs.min(cfg.chains).max(1),
                args.execution,
                args.device,
            )?)
        };
        let sim = SimConfig::default();
        let r = match (&args.rrd, k) {
            (Some(dir), 0) => record(policy.as_mut(), name, &sim, &cfg, dir, args.rrd_chains)?,
            _ => evaluate(policy.as_mut(), name, &sim, &cfg)?,
        };
        all.push(r);
    }
    Ok(all)
}

/// An evaluation whose first `chains` chains are recorded for rerun into `dir`.
#[cfg(feature = "rerun")]
fn record(
    policy: &mut dyn Policy,
    name: &str,
    sim: &SimConfig,
    cfg: &EvalConfig,
    dir: &std::path::Path,
    chains: usize,
) -> Result<EvalResults> {
    let fps = sim.control_hz.round() as u32;
    let mut recorder = crate::viz_cmd::EvalRecorder::new(dir.to_path_buf(), chains, fps)?;
    let r = reinbot_eval::evaluate_recorded(policy, name, sim, cfg, Some(&mut recorder))?;
    let files = recorder.finish()?;
    eprintln!(
        "recorded {} chains to {} (open one with `rerun {}`)",
        files.len(),
        dir.display(),
        files
            .first()
            .map_or(String::new(), |f| f.display().to_string())
    );
    Ok(r)
}

#[cfg(not(feature = "rerun"))]
fn record(
    _: &mut dyn Policy,
    _: &str,
    _: &SimConfig,
    _: &EvalConfig,
    _: &std::path::Path,
    _: usize,
) -> Result<EvalResults> {
    bail!(
        "--rrd needs rerun support, which this build left out; rebuild with \
         `cargo build --release --features rerun`"
    )
}

pub fn run(args: EvalArgs) -> Result<()> {
    if args.expert == args.checkpoint.is_some() {
        bail!("give exactly one of --checkpoint RUN and --expert");
    }
    let name = if args.expert {
        "expert".to_string()
    } else {
        args.checkpoint.as_ref().unwrap().display().to_string()
    };
    let out = args.out.clone().unwrap_or_else(|| match &args.checkpoint {
        Some(c) if args.scene == SceneName::A => c.join(format!("eval-{}", args.suite)),
        Some(c) => c.join(format!("eval-{}-{}", args.scene, args.suite)),
        None => PathBuf::from("runs/eval-expert"),
    });
    std::fs::create_dir_all(&out)?;
    let results = evaluate_args(&args, &name, &out, !args.json)?;
    let lens: Vec<f64> = results.iter().map(|r| r.avg_seq_len).collect();
    let mean = lens.iter().sum::<f64>() / lens.len() as f64;
    let std = (lens.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lens.len() as f64).sqrt();
    let json = serde_json::json!({
        "avg_seq_len": results[0].avg_seq_len,
        "chain_sr": results[0].chain_sr,
        "per_task": results[0].per_task,
        "seed": results[0].seed,
        "interval": results[0].avg_seq_len_interval,
        "seeds": results.iter().map(|r| r.seed).collect::<Vec<_>>(),
        "avg_seq_len_per_seed": lens,
        "avg_seq_len_mean": mean,
        "avg_seq_len_std": std,
        "env_steps_per_s": results[0].env_steps_per_s,
        "results": results,
    });
    let path = out.join("results.json");
    std::fs::write(&path, serde_json::to_string_pretty(&json)?)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        print!("{}", table(&results));
        if results.len() > 1 {
            println!("avg len over {} seeds: {mean:.3} ± {std:.3}", results.len());
        }
        println!(
            "{} env steps/s · results: {}",
            results[0].env_steps_per_s.round(),
            path.display()
        );
    }
    Ok(())
}

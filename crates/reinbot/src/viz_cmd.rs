//! `reinbot viz`: an episode as a rerun recording (built with `--features rerun`).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
#[cfg(feature = "rerun")]
use reinbot_viz::rerun;

#[derive(Args)]
pub struct VizArgs {
    /// A LeRobot v3 dataset (ours or anyone's; rewards and returns are shown where it has them).
    dataset: PathBuf,
    /// The episode to record.
    #[arg(long, default_value_t = 0)]
    episode: usize,
    /// Write the recording to this .rrd file (open it with `rerun FILE`, from
    /// `pip install rerun-sdk==0.36.3`). Default: <episode>.rrd in the working directory.
    #[arg(long, conflicts_with = "spawn")]
    out: Option<PathBuf>,
    /// Start the rerun viewer (`rerun` on the PATH) and stream the episode to it instead.
    #[arg(long)]
    spawn: bool,
    #[arg(long)]
    json: bool,
}

#[cfg(feature = "rerun")]
pub fn run(args: VizArgs) -> Result<()> {
    use anyhow::Context;
    use reinbot_viz::Sink;
    let ds = reinbot_data::LeRobotDataset::open(&args.dataset)?;
    let sink = if args.spawn {
        Sink::Spawn
    } else {
        Sink::File(
            args.out
                .clone()
                .unwrap_or_else(|| PathBuf::from(format!("episode_{:06}.rrd", args.episode))),
        )
    };
    let summary =
        reinbot_viz::record_dataset_episode(&ds, args.episode, &sink).with_context(|| {
            format!(
                "recording episode {} of {}",
                args.episode,
                args.dataset.display()
            )
        })?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    let to = match &sink {
        Sink::File(p) => format!("{} (open it with `rerun {}`)", p.display(), p.display()),
        Sink::Spawn => "the rerun viewer".into(),
    };
    println!(
        "recorded episode {} ({} frames, {} entities) to {to}",
        args.episode,
        summary.frames,
        summary.entities.len()
    );
    Ok(())
}

#[cfg(not(feature = "rerun"))]
pub fn run(_args: VizArgs) -> Result<()> {
    anyhow::bail!(
        "this reinbot was built without rerun support (it adds ~200 crates to the build); \
         rebuild with `cargo build --release --features rerun`, then run `reinbot viz` again"
    )
}

/// `reinbot eval --rrd DIR`: the first chains of an evaluation as rerun recordings, one file per
/// chain (`DIR/chain_000.rrd`, …): both cameras, the state and the executed action, the
/// policy's predicted RTG vector and action chunk at each step, and each subtask's end.
#[cfg(feature = "rerun")]
pub struct EvalRecorder {
    dir: PathBuf,
    chains: usize,
    fps: u32,
    open: std::collections::BTreeMap<usize, ChainRecording>,
    error: Option<String>,
}

#[cfg(feature = "rerun")]
struct ChainRecording {
    rec: rerun::RecordingStream,
    /// Steps since the chain started (the timeline).
    step: usize,
    /// Steps since the current subtask started (the policy's own step count).
    subtask_step: usize,
}

#[cfg(feature = "rerun")]
impl EvalRecorder {
    pub fn new(dir: PathBuf, chains: usize, fps: u32) -> Result<Self> {
        std::fs::create_dir_all(&dir)?;
        Ok(Self {
            dir,
            chains,
            fps,
            open: Default::default(),
            error: None,
        })
    }

    /// Flushes every recording; the first logging error, if any.
    pub fn finish(self) -> Result<Vec<PathBuf>> {
        if let Some(e) = self.error {
            anyhow::bail!("recording the evaluation: {e}");
        }
        let mut files = Vec::new();
        for (chain, c) in self.open {
            c.rec.flush_blocking().map_err(|e| anyhow::anyhow!("{e}"))?;
            files.push(self.dir.join(format!("chain_{chain:03}.rrd")));
        }
        Ok(files)
    }

    fn log_step(
        &mut self,
        chain: usize,
        obs: &reinbot_sim::env::Observation,
        action: &[f32],
        plan: Option<&reinbot_eval::Plan>,
    ) -> Result<(), String> {
        use reinbot_core::RewardComponent;
        let c = match self.open.entry(chain) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                let path = self.dir.join(format!("chain_{chain:03}.rrd"));
                let rec = reinbot_viz::open(
                    &format!("evaluation chain {chain}"),
                    &reinbot_viz::Sink::File(path),
                )
                .map_err(|e| e.to_string())?;
                e.insert(ChainRecording {
                    rec,
                    step: 0,
                    subtask_step: 0,
                })
            }
        };
        let rec = &c.rec;
        let err = |e: rerun::RecordingStreamError| e.to_string();
        reinbot_viz::set_time(rec, c.step, self.fps);
        for (entity, image) in [
            ("cameras/static", &obs.rgb_static),
            ("cameras/gripper", &obs.rgb_gripper),
        ] {
            if let Some(img) = image {
                reinbot_viz::log_image(rec, entity, img).map_err(|e| e.to_string())?;
            }
        }
        rec.log(
            "observation/state",
            &rerun::Scalars::new(obs.robot_obs.iter().map(|v| *v as f64)),
        )
        .map_err(err)?;
        rec.log(
            "action",
            &rerun::Scalars::new(action.iter().map(|v| *v as f64)),
        )
        .map_err(err)?;
        if let Some(plan) = plan {
            if !plan.rtg.is_empty() {
                if c.step == 0 {
                    let names: Vec<String> = std::iter::once("total".to_string())
                        .chain(RewardComponent::ALL.iter().map(|r| r.name().to_string()))
                        .take(plan.rtg.len())
                        .collect();
                    rec.log_static("policy/rtg", &rerun::SeriesLines::new().with_names(names))
                        .map_err(err)?;
                }
                rec.log(
                    "policy/rtg",
                    &rerun::Scalars::new(plan.rtg.iter().map(|v| *v as f64)),
                )
                .map_err(err)?;
            }
            // A chunk is shown when it is made (with ensembling: every step).
            if plan.step == c.subtask_step {
                let k = plan.chunk.len();
                let a = plan.chunk.first().map_or(0, Vec::len);
                let values: Vec<f32> = plan.chunk.iter().flatten().copied().collect();
                let data = rerun::datatypes::TensorData::new(
                    vec![k as u64, a as u64],
                    rerun::datatypes::TensorBuffer::F32(values.into()),
                )
                .with_dim_names(["step ahead", "action"]);
                rec.log("policy/action_chunk", &rerun::Tensor::new(data))
                    .map_err(err)?;
            }
        }
        c.step += 1;
        c.subtask_step += 1;
        Ok(())
    }
}

#[cfg(feature = "rerun")]
impl reinbot_eval::StepRecorder for EvalRecorder {
    fn step(
        &mut self,
        chain: usize,
        obs: &reinbot_sim::env::Observation,
        action: &[f32; reinbot_sim::env::ACTION_DIM],
        plan: Option<&reinbot_eval::Plan>,
    ) {
        if chain >= self.chains || self.error.is_some() {
            return;
        }
        if let Err(e) = self.log_step(chain, obs, action, plan) {
            self.error = Some(e);
        }
    }

    fn wants_images(&self, chain: usize) -> bool {
        chain < self.chains
    }

    fn subtask_end(
        &mut self,
        chain: usize,
        task: reinbot_sim::tasks::Task,
        success: bool,
    ) -> Result<(), reinbot_eval::EvalError> {
        let Some(c) = self.open.get_mut(&chain) else {
            return Ok(());
        };
        c.subtask_step = 0;
        let outcome = if success { "succeeded" } else { "failed" };
        c.rec
            .log(
                "subtasks",
                &rerun::TextLog::new(format!("{}: {outcome}", task.name())),
            )
            .map_err(|e| reinbot_eval::EvalError::Policy(format!("recording: {e}")))
    }
}

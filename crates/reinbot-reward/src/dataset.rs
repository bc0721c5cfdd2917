//! `reinbot reward DIR`: rewards, sub-goals and returns-to-go stored as dataset columns.
//!
//! The dataset is rewritten with the new columns into a temporary directory and renamed over
//! the old one, so a crash leaves it as it was. The reward config is recorded in
//! `meta/reinbot_reward.json`; running again with the same config does nothing unless forced.

use std::collections::BTreeMap;
use std::path::Path;

use rayon::prelude::*;
use reinbot_core::Shard;
use reinbot_data::episode::{ACTION, REWARD, STATE};
use reinbot_data::lerobot::{DatasetWriter, LeRobotDataset, WriterOptions};
use reinbot_data::{Column, DataError, Episode};
use serde::Serialize;
use serde_json::json;

use crate::reference::{Candidate, Keyframes, ReferenceDemo, References, choose, task_of};
use crate::reward::{
    EpisodeRewards, RewardConfig, RewardMode, SubgoalSource, Trajectory, episode_rewards,
    normalised, own_subgoals, rtg_for_mode, weighted,
};

/// Columns the reward pass adds.
pub use reinbot_core::columns::{
    COMPONENTS, IS_SUBGOAL, RTG, RTG_SPARSE, RTG_SUBGOAL_SPARSE, SPARSE, SUBGOAL_INDEX,
    SUBGOAL_SPARSE,
};
pub const CONFIG_FILE: &str = "reinbot_reward.json";

pub use crate::RewardError;

/// What a reward pass did.
#[derive(Debug, Clone, Serialize)]
pub struct RewardSummary {
    pub episodes: usize,
    pub frames: usize,
    pub seconds: f64,
    pub frames_per_s: f64,
    /// False when the dataset already had rewards under the same config.
    pub computed: bool,
}

fn rows(col: &Column) -> Vec<Vec<f32>> {
    (0..col.len()).map(|t| col.row(t)).collect()
}

/// What the reward pass reads of every episode besides the episode: the dataset's frame rate
/// and state normalisation, and (with reference sub-goals) its clean demos' keyframes.
pub struct RewardContext {
    pub fps: f32,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
    pub references: References,
    /// Where errors say the data came from.
    pub file: String,
}

impl RewardContext {
    /// From the whole dataset at `root`, so that every shard of it is rewarded alike.
    fn of(
        ds: &LeRobotDataset,
        root: &Path,
        cfg: &RewardConfig,
        success: &SuccessFrom,
        pool: &rayon::ThreadPool,
    ) -> Result<Self, RewardError> {
        let (mean, std) = state_normalisation(ds, root)?;
        let mut ctx = Self {
            fps: ds.fps() as f32,
            mean,
            std,
            references: References::default(),
            file: root.join("data").display().to_string(),
        };
        ctx.references = references(ds, &ctx, cfg, success, pool)?;
        Ok(ctx)
    }
}

/// Per-step rows of one column.
type Rows = Vec<Vec<f32>>;

/// An episode's state and action rows.
fn state_action_rows(ep: &Episode, file: &str) -> Result<(Rows, Rows), RewardError> {
    let state = ep.columns.get(STATE).ok_or_else(|| RewardError::Missing {
        file: file.into(),
        what: format!("a `{STATE}` (proprio) column"),
    })?;
    let action = ep.columns.get(ACTION).ok_or_else(|| RewardError::Missing {
        file: file.into(),
        what: format!("an `{ACTION}` column"),
    })?;
    Ok((rows(state), rows(action)))
}

/// Rewards of dataset episode `index`.
pub fn rewards_of(
    ep: &Episode,
    index: usize,
    ctx: &RewardContext,
    cfg: &RewardConfig,
) -> Result<EpisodeRewards, RewardError> {
    // A state-only dataset (e.g. Meta-World without rendering) keeps r1's proprio term alone.
    let (states, actions) = state_action_rows(ep, &ctx.file)?;
    let cameras: Vec<&[reinbot_core::Image]> = ep.images.values().map(|v| v.as_slice()).collect();
    let mut traj = Trajectory {
        states: &states,
        actions: &actions,
        cameras,
        success: ep.meta.success,
        fps: ctx.fps,
        state_mean: &ctx.mean,
        state_std: &ctx.std,
        reference: None,
    };
    if cfg.subgoal_source == SubgoalSource::Reference
        && let Some(first) = states.first()
    {
        let start = normalised(first, &ctx.mean, &ctx.std);
        traj.reference = ctx.references.nearest(
            index,
            task_of(&ep.meta, &ep.instruction),
            ep.meta.scene,
            &start,
        );
    }
    Ok(episode_rewards(&traj, cfg))
}

/// The dataset's reference demos (chosen by `cfg.reference_pool`) with their own sub-goals as
/// keyframes; none unless `cfg` takes sub-goals from references.
fn references(
    ds: &LeRobotDataset,
    ctx: &RewardContext,
    cfg: &RewardConfig,
    success: &SuccessFrom,
    pool: &rayon::ThreadPool,
) -> Result<References, RewardError> {
    if cfg.subgoal_source != SubgoalSource::Reference {
        return Ok(References::default());
    }
    let flags = success.flags(ds, &ctx.file)?;
    let candidates: Vec<Candidate> = ds
        .episodes()
        .iter()
        .zip(flags)
        .enumerate()
        .map(|(e, (entry, ok))| {
            let instruction = entry.tasks.first().map_or("", String::as_str);
            Candidate::of(&ds.episode_meta(e), instruction, ok)
        })
        .collect();
    let (chosen, report) = choose(cfg.reference_pool, &candidates);
    tracing::info!(
        "reference sub-goals ({}): {} tasks scored against labelled expert demos, {} against \
         their successful episodes{}",
        cfg.reference_pool,
        report.from_experts,
        report.from_successes,
        if report.without.is_empty() {
            String::new()
        } else {
            format!(
                "; {} with no reference use their own sub-goals: {}",
                report.without.len(),
                report.without.join(", ")
            )
        }
    );
    let demos: Vec<Option<ReferenceDemo>> = pool.install(|| {
        chosen
            .par_iter()
            .map(|&e| {
                let ep = ds.read_episode(e)?;
                let (states, actions) = state_action_rows(&ep, &ctx.file)?;
                if states.is_empty() {
                    return Ok(None);
                }
                let norm: Rows = states
                    .iter()
                    .map(|s| normalised(s, &ctx.mean, &ctx.std))
                    .collect();
                let keys = own_subgoals(&states, &actions, ctx.fps, &cfg.subgoals);
                Ok(Some(ReferenceDemo {
                    episode: e,
                    task: task_of(&ep.meta, &ep.instruction).to_string(),
                    scene: ep.meta.scene,
                    start: norm[0].clone(),
                    keyframes: Keyframes {
                        states: keys.iter().map(|k| norm[*k].clone()).collect(),
                        frames: ep
                            .images
                            .values()
                            .map(|v| keys.iter().map(|k| v[*k].clone()).collect())
                            .collect(),
                    },
                }))
            })
            .collect::<Result<_, RewardError>>()
    })?;
    Ok(References {
        demos: demos.into_iter().flatten().collect(),
    })
}

/// Adds the reward columns to an episode.
pub fn attach(ep: &mut Episode, r: &EpisodeRewards, cfg: &RewardConfig) {
    let n = r.components.len();
    let flat = |v: Vec<Vec<f32>>| v.into_iter().flatten().collect::<Vec<f32>>();
    ep.columns.insert(
        COMPONENTS.into(),
        Column::F32 {
            dim: reinbot_core::RewardComponent::COUNT,
            values: r.components.iter().flatten().copied().collect(),
        },
    );
    ep.columns.insert(
        SUBGOAL_INDEX.into(),
        Column::I64(r.segment.iter().map(|s| *s as i64).collect()),
    );
    ep.columns.insert(
        IS_SUBGOAL.into(),
        Column::Bool((0..n).map(|t| r.subgoals.contains(&t)).collect()),
    );
    ep.columns.insert(
        SPARSE.into(),
        Column::F32 {
            dim: 1,
            values: r.sparse.clone(),
        },
    );
    ep.columns.insert(
        SUBGOAL_SPARSE.into(),
        Column::F32 {
            dim: 1,
            values: r.subgoal_sparse.clone(),
        },
    );
    let k = crate::reward::length_scale(n, cfg);
    let total: Vec<f32> = weighted(&r.components, cfg)
        .iter()
        .map(|c| c.iter().sum::<f32>() * k)
        .collect();
    ep.columns.insert(
        REWARD.into(),
        Column::F32 {
            dim: 1,
            values: total,
        },
    );
    // One return-to-go column per reward mode (dense_single is dense_full's first value).
    for mode in [
        RewardMode::DenseFull,
        RewardMode::Sparse,
        RewardMode::SubgoalSparse,
    ] {
        ep.columns.insert(
            mode.rtg_column().into(),
            Column::F32 {
                dim: mode.rtg_dim(),
                values: flat(rtg_for_mode(r, cfg, mode)),
            },
        );
    }
}

/// The reward config a dataset's rewards were computed with, when it has rewards.
pub fn recorded(root: &Path) -> Option<RewardConfig> {
    serde_json::from_value(recorded_config(root)?.get("config")?.clone()).ok()
}

fn recorded_config(root: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(root.join("meta").join(CONFIG_FILE)).ok()?;
    serde_json::from_str(&text).ok()
}

/// Per-dimension mean and std of the proprio state, from `meta/stats.json`.
fn state_normalisation(
    ds: &LeRobotDataset,
    root: &Path,
) -> Result<(Vec<f32>, Vec<f32>), RewardError> {
    let stats = ds.stats(STATE).ok_or_else(|| RewardError::Missing {
        file: root.join("meta/stats.json").display().to_string(),
        what: format!("statistics of `{STATE}`"),
    })?;
    let f32s = |v: &[f64]| v.iter().map(|x| *x as f32).collect();
    Ok((f32s(&stats.mean), f32s(&stats.std)))
}

fn worker_pool(threads: usize) -> Result<rayon::ThreadPool, RewardError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| DataError::Invalid(format!("cannot start {threads} workers: {e}")).into())
}

/// Computes rewards for every episode of the dataset at `root` and stores them in it.
/// `workers = 0` uses every core; `tick(done, total)` reports episodes done.
pub fn reward_dataset(
    root: &Path,
    cfg: &RewardConfig,
    force: bool,
    workers: usize,
    tick: &(dyn Fn(usize, usize) + Sync),
) -> Result<RewardSummary, RewardError> {
    let ds = LeRobotDataset::open(root)?;
    let cfg_json = serde_json::to_value(cfg).expect("config serialises");
    if !force && recorded_config(root).is_some_and(|v| v["config"] == cfg_json) {
        return Ok(RewardSummary {
            episodes: ds.num_episodes(),
            frames: ds.num_frames(),
            seconds: 0.0,
            frames_per_s: 0.0,
            computed: false,
        });
    }
    // Written next to the dataset, then renamed over it.
    reward_into(ds, root, cfg, Shard::WHOLE, root, true, workers, tick)
}

/// Rewards one part of the dataset at `root` into a new dataset at `out` (its episodes only,
/// atomically), with the whole dataset's state normalisation, so that merging the parts in
/// order (`reinbot dataset merge`) gives what [`reward_dataset`] writes. An existing `out` is
/// replaced only with `overwrite`.
#[allow(clippy::too_many_arguments)]
pub fn reward_shard(
    root: &Path,
    cfg: &RewardConfig,
    shard: Shard,
    out: &Path,
    overwrite: bool,
    workers: usize,
    tick: &(dyn Fn(usize, usize) + Sync),
) -> Result<RewardSummary, RewardError> {
    let ds = LeRobotDataset::open(root)?;
    if reinbot_data::merge::same_file(root, out) {
        return Err(DataError::Invalid(format!(
            "{}: a shard's rewards go to a new dataset (--shard-out), not over the input",
            out.display()
        ))
        .into());
    }
    if shard.range(ds.num_episodes()).is_empty() {
        return Err(DataError::Invalid(format!(
            "{}: shard {shard} of its {} episodes is empty (use fewer shards)",
            root.display(),
            ds.num_episodes()
        ))
        .into());
    }
    reward_into(ds, root, cfg, shard, out, overwrite, workers, tick)
}

/// Which episodes succeeded, as the config's rule decides it (checked against the data once).
enum SuccessFrom {
    Recorded,
    Assumed(bool),
    Reward(f32),
}

impl SuccessFrom {
    fn of(ds: &LeRobotDataset, root: &Path, cfg: &RewardConfig) -> Result<Self, RewardError> {
        use reinbot_core::SuccessRule;
        use reinbot_core::columns::{REWARD, SUCCESS};
        let missing = |what: String| RewardError::Missing {
            file: root.display().to_string(),
            what,
        };
        let (from, assumed) = match cfg.success {
            SuccessRule::Recorded if !ds.records_success() => {
                return Err(missing(format!(
                    "to know which episodes succeeded, and the data has no `{SUCCESS}` column and \
                     no reinbot metadata: say what to assume (`--success last_frame | never | \
                     from_reward`, config field `success`)"
                )));
            }
            SuccessRule::Recorded => return Ok(Self::Recorded),
            SuccessRule::LastFrame => (Self::Assumed(true), "a success at its last frame".into()),
            SuccessRule::Never => (Self::Assumed(false), "a failure".into()),
            SuccessRule::FromReward => {
                let Some(x) = cfg.success_threshold.filter(|x| x.is_finite()) else {
                    return Err(missing(
                        "`success_threshold` (`--success-threshold X`): `success = from_reward` \
                         needs the reward at or above which a frame succeeds"
                            .into(),
                    ));
                };
                if !ds.features().iter().any(|(k, _)| k == REWARD) {
                    return Err(missing(format!(
                        "a `{REWARD}` column for `success = from_reward`: choose another rule"
                    )));
                }
                let assumed = format!("a success from its first frame whose `{REWARD}` is ≥ {x}");
                (Self::Reward(x), assumed)
            }
        };
        tracing::warn!(
            "{}: every episode is taken as {assumed} (success = {}), not as the data record it",
            root.display(),
            cfg.success
        );
        Ok(from)
    }

    /// Whether each episode of `ds` succeeded, without decoding its cameras.
    fn flags(&self, ds: &LeRobotDataset, file: &str) -> Result<Vec<bool>, RewardError> {
        let n = ds.num_episodes();
        match *self {
            Self::Recorded => ds.success_flags()?.ok_or_else(|| RewardError::Missing {
                file: file.into(),
                what: "a recorded success (`next.success` or reinbot metadata)".into(),
            }),
            Self::Assumed(success) => Ok(vec![success; n]),
            Self::Reward(x) => (0..n)
                .map(|e| {
                    let ep =
                        ds.read_episode_features(e, &|k| k == reinbot_core::columns::REWARD)?;
                    Ok(first_success(&ep, x, file, e)?.is_some())
                })
                .collect(),
        }
    }

    /// Sets `ep`'s success in its metadata and its `next.success` column (added where absent).
    fn apply(&self, ep: &mut Episode, root: &Path, episode: usize) -> Result<(), RewardError> {
        let n = ep.len();
        let flags: Vec<bool> = match *self {
            Self::Recorded => return Ok(()),
            Self::Assumed(success) => (0..n).map(|t| success && t + 1 == n).collect(),
            Self::Reward(x) => {
                let first = first_success(ep, x, &root.display().to_string(), episode)?;
                (0..n).map(|t| first.is_some_and(|f| t >= f)).collect()
            }
        };
        ep.meta.success = flags.iter().any(|&f| f);
        ep.columns.insert(
            reinbot_core::columns::SUCCESS.to_string(),
            Column::Bool(flags),
        );
        Ok(())
    }
}

/// The first step of `ep` whose recorded `next.reward` reaches `threshold` (`None`: it never
/// does); an error naming `file` where episode `index` has no reward column.
fn first_success(
    ep: &Episode,
    threshold: f32,
    file: &str,
    index: usize,
) -> Result<Option<usize>, RewardError> {
    let Some((_, rewards)) = ep.f32(reinbot_core::columns::REWARD) else {
        return Err(RewardError::Missing {
            file: file.into(),
            what: format!("`{}` in episode {index}", reinbot_core::columns::REWARD),
        });
    };
    Ok(rewards.iter().position(|&v| v >= threshold))
}

#[allow(clippy::too_many_arguments)]
fn reward_into(
    ds: LeRobotDataset,
    root: &Path,
    cfg: &RewardConfig,
    shard: Shard,
    out: &Path,
    overwrite: bool,
    workers: usize,
    tick: &(dyn Fn(usize, usize) + Sync),
) -> Result<RewardSummary, RewardError> {
    let success = SuccessFrom::of(&ds, root, cfg)?;
    let pool = worker_pool(workers)?;
    let start = std::time::Instant::now();
    let ctx = RewardContext::of(&ds, root, cfg, &success, &pool)?;
    let mut writer = DatasetWriter::create(out, WriterOptions::like(&ds, overwrite)?)?;
    let episodes: Vec<usize> = shard.range(ds.num_episodes()).collect();
    let n = episodes.len();
    let batch = pool.current_num_threads() * 4;
    let (mut done, mut frames) = (0, 0);
    for chunk in episodes.chunks(batch) {
        let results: Vec<Result<Episode, RewardError>> = pool.install(|| {
            chunk
                .par_iter()
                .map(|&i| {
                    let mut ep = ds.read_episode(i)?;
                    success.apply(&mut ep, root, i)?;
                    let r = rewards_of(&ep, i, &ctx, cfg)?;
                    attach(&mut ep, &r, cfg);
                    Ok(ep)
                })
                .collect()
        });
        for (ep, &i) in results.into_iter().zip(chunk) {
            let ep = ep?;
            frames += ep.len();
            // Video-backed cameras keep their files: the rewards add columns only.
            writer.add_from(&ep, &ds, i)?;
            done += 1;
        }
        tick(done, n);
    }
    drop(ds);
    writer.finish()?;
    let meta = json!({
        "config": serde_json::to_value(cfg).expect("config serialises"),
        "columns": [COMPONENTS, SUBGOAL_INDEX, IS_SUBGOAL, SPARSE, SUBGOAL_SPARSE, REWARD, RTG, RTG_SPARSE, RTG_SUBGOAL_SPARSE],
        // What the rewards depend on beyond the episode itself: parts of one dataset share it.
        "state_normalisation": { "mean": ctx.mean, "std": ctx.std },
        "reference_episodes": ctx.references.demos.iter().map(|d| d.episode).collect::<Vec<_>>(),
    });
    write_reward_meta(
        out,
        serde_json::to_string_pretty(&meta)
            .expect("serialises")
            .as_bytes(),
    )?;
    let seconds = start.elapsed().as_secs_f64();
    Ok(RewardSummary {
        episodes: n,
        frames,
        seconds,
        frames_per_s: frames as f64 / seconds,
        computed: true,
    })
}

/// `meta/reinbot_reward.json`, written to a temporary name and renamed into place.
fn write_reward_meta(root: &Path, bytes: &[u8]) -> Result<(), RewardError> {
    let path = root.join("meta").join(CONFIG_FILE);
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, bytes).map_err(|e| DataError::Io {
        path: tmp.display().to_string(),
        source: e,
    })?;
    std::fs::rename(&tmp, &path).map_err(|e| DataError::Io {
        path: path.display().to_string(),
        source: e,
    })?;
    Ok(())
}

/// After `reinbot dataset merge` of reward shards: when every input's rewards come from the
/// same config and the same whole-dataset normalisation (the parts of one dataset: their
/// `meta/reinbot_reward.json` files are identical), the merged dataset records them as its
/// own, as the unsharded pass would; otherwise it records none (a study then recomputes
/// them). Returns whether it did.
pub fn merge_reward_meta(inputs: &[std::path::PathBuf], out: &Path) -> Result<bool, RewardError> {
    let read = |p: &std::path::PathBuf| std::fs::read(p.join("meta").join(CONFIG_FILE)).ok();
    let Some(first) = inputs.first().and_then(read) else {
        return Ok(false);
    };
    let shards_of_one = inputs.iter().all(|p| read(p).as_ref() == Some(&first))
        && serde_json::from_slice::<serde_json::Value>(&first)
            .is_ok_and(|v| v.get("state_normalisation").is_some());
    if !shards_of_one {
        return Ok(false);
    }
    write_reward_meta(out, &first)?;
    Ok(true)
}

/// Mean, std, min and max of g_0 (the whole-episode return) for a group of episodes.
#[derive(Debug, Clone, Serialize)]
pub struct RtgStats {
    pub episodes: usize,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
}

fn stats_of(v: &[f64]) -> RtgStats {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    RtgStats {
        episodes: v.len(),
        mean,
        std,
        min: v.iter().copied().fold(f64::INFINITY, f64::min),
        max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    }
}

/// Return statistics per data source and per task.
#[derive(Debug, Clone, Serialize)]
pub struct RtgSummary {
    /// Per mode (dense, sparse, subgoal_sparse): per source.
    pub by_source: BTreeMap<String, BTreeMap<String, RtgStats>>,
    /// Dense returns per simulator task (or instruction), per source.
    pub by_task: BTreeMap<String, BTreeMap<String, RtgStats>>,
    /// Every episode's (source, dense g_0): the data behind the histograms.
    pub episode_returns: Vec<(String, f64)>,
}

pub fn summarise(root: &Path) -> Result<RtgSummary, RewardError> {
    let ds = LeRobotDataset::open(root)?;
    let mut groups: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    let mut tasks: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    let mut episode_returns = Vec::new();
    for i in 0..ds.num_episodes() {
        let ep = ds.read_episode(i)?;
        let meta = &ep.meta;
        let src = meta.source.name().to_string();
        for (mode, key) in [
            ("dense", RTG),
            ("sparse", RTG_SPARSE),
            ("subgoal_sparse", RTG_SUBGOAL_SPARSE),
        ] {
            let col = ep.columns.get(key).ok_or_else(|| RewardError::Missing {
                file: root.display().to_string(),
                what: format!(
                    "column `{key}`: run `reinbot reward {}` first",
                    root.display()
                ),
            })?;
            let g0 = col.row(0)[0] as f64;
            groups
                .entry((mode.into(), src.clone()))
                .or_default()
                .push(g0);
            if mode == "dense" {
                let task = if meta.sim_task.is_empty() {
                    ep.instruction.clone()
                } else {
                    meta.sim_task.clone()
                };
                tasks
                    .entry((
                        if task.is_empty() {
                            "(play)".into()
                        } else {
                            task
                        },
                        src.clone(),
                    ))
                    .or_default()
                    .push(g0);
                episode_returns.push((src.clone(), g0));
            }
        }
    }
    let mut by_source: BTreeMap<String, BTreeMap<String, RtgStats>> = BTreeMap::new();
    for ((mode, src), v) in groups {
        by_source.entry(mode).or_default().insert(src, stats_of(&v));
    }
    let mut by_task: BTreeMap<String, BTreeMap<String, RtgStats>> = BTreeMap::new();
    for ((task, src), v) in tasks {
        by_task.entry(task).or_default().insert(src, stats_of(&v));
    }
    Ok(RtgSummary {
        by_source,
        by_task,
        episode_returns,
    })
}

/// Reward-pass throughput without writing: frames/s with `threads` workers over the first
/// `max_episodes` episodes.
pub fn bench(
    root: &Path,
    cfg: &RewardConfig,
    threads: usize,
    max_episodes: usize,
) -> Result<(usize, f64), RewardError> {
    let ds = LeRobotDataset::open(root)?;
    let n = ds.num_episodes().min(max_episodes);
    let episodes: Vec<Episode> = (0..n)
        .map(|i| ds.read_episode(i))
        .collect::<Result<_, _>>()?;
    let pool = worker_pool(threads)?;
    let frames: usize = episodes.iter().map(|e| e.len()).sum();
    let success = SuccessFrom::of(&ds, root, cfg)?;
    let ctx = RewardContext::of(&ds, root, cfg, &success, &pool)?;
    let start = std::time::Instant::now();
    pool.install(|| {
        episodes
            .par_iter()
            .enumerate()
            .map(|(i, ep)| rewards_of(ep, i, &ctx, cfg).map(|_| ()))
            .collect::<Result<Vec<()>, _>>()
    })?;
    Ok((frames, frames as f64 / start.elapsed().as_secs_f64()))
}

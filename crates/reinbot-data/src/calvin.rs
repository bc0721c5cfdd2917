//! `reinbot import calvin DIR --out OUT`: CALVIN's per-frame `episode_XXXXXXX.npz` files
//! (`rgb_static`, `rgb_gripper`, `robot_obs`, `rel_actions`, `scene_obs`),
//! `ep_start_end_ids.npy` and `lang_annotations/auto_lang_ann.npy` into a LeRobot v3 dataset.
//!
//! Every language annotation (start, end, instruction, task) becomes an annotated episode;
//! with `play` set, every `ep_start_end_ids` segment also becomes an unlabeled play episode.

use std::path::Path;

use reinbot_core::Image;
use reinbot_core::columns::{GRIPPER_CAMERA, STATIC_CAMERA};
use serde::Serialize;

use crate::DataError;
use crate::episode::{
    ACTION, Column, DONE, ENV_STATE, Episode, EpisodeMeta, STATE, SUCCESS, Source,
};
use crate::lerobot::{DatasetWriter, WriteSummary, WriterOptions};
use crate::npy::{NpyData, read, read_npz};
use crate::pickle::Value;

pub const FRAME_KEYS: [&str; 5] = [
    "rgb_static",
    "rgb_gripper",
    "robot_obs",
    "rel_actions",
    "scene_obs",
];

#[derive(Debug, Clone)]
pub struct CalvinOptions {
    /// Also import the unlabeled segments of `ep_start_end_ids.npy`.
    pub play: bool,
    /// CALVIN records at 30 Hz.
    pub fps: u32,
    pub overwrite: bool,
}

impl Default for CalvinOptions {
    fn default() -> Self {
        Self {
            play: true,
            fps: 30,
            overwrite: false,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct CalvinSummary {
    #[serde(flatten)]
    pub written: WriteSummary,
    pub annotated: usize,
    pub play: usize,
}

/// One language annotation.
#[derive(Debug, Clone, PartialEq)]
pub struct Annotation {
    pub start: usize,
    pub end: usize,
    pub instruction: String,
    pub task: String,
}

fn bad(path: &Path, what: impl Into<String>) -> DataError {
    DataError::Invalid(format!("{}: {}", path.display(), what.into()))
}

/// Reads `lang_annotations/auto_lang_ann.npy` (a pickled dict with `language.ann`,
/// `language.task` and `info.indx`).
pub fn read_annotations(path: &Path) -> Result<Vec<Annotation>, DataError> {
    let bytes = std::fs::read(path).map_err(crate::open_error(path))?;
    parse_annotations(&bytes, path)
}

/// [`read_annotations`] on the file's bytes; `path` names it in errors.
pub fn parse_annotations(bytes: &[u8], path: &Path) -> Result<Vec<Annotation>, DataError> {
    let npy = crate::npy::parse(bytes, &path.display().to_string())?;
    let NpyData::Object(root) = npy.data else {
        return Err(bad(
            path,
            format!(
                "expected a pickled dict (dtype object), found dtype {}",
                npy.descr
            ),
        ));
    };
    let root = root.item();
    let lang = root
        .get("language")
        .ok_or_else(|| bad(path, "no `language` key"))?;
    let info = root.get("info").ok_or_else(|| bad(path, "no `info` key"))?;
    let strs = |v: Option<&Value>, key: &str| -> Result<Vec<String>, DataError> {
        v.and_then(Value::items)
            .ok_or_else(|| bad(path, format!("`{key}` is not a list")))?
            .iter()
            .map(|s| {
                s.as_str()
                    .map(String::from)
                    .ok_or_else(|| bad(path, format!("`{key}` holds a non-string")))
            })
            .collect()
    };
    let ann = strs(lang.get("ann"), "language.ann")?;
    let task = strs(lang.get("task"), "language.task")?;
    let indx = info
        .get("indx")
        .and_then(Value::items)
        .ok_or_else(|| bad(path, "`info.indx` is not a list"))?;
    if ann.len() != indx.len() || task.len() != indx.len() {
        return Err(bad(
            path,
            format!(
                "{} instructions, {} tasks and {} index pairs; expected equal counts",
                ann.len(),
                task.len(),
                indx.len()
            ),
        ));
    }
    indx.iter()
        .zip(ann)
        .zip(task)
        .map(|((pair, instruction), task)| {
            let p = pair
                .items()
                .filter(|p| p.len() == 2)
                .ok_or_else(|| bad(path, "an `info.indx` entry is not a (start, end) pair"))?;
            let (s, e) = (p[0].as_i64(), p[1].as_i64());
            match (s, e) {
                (Some(s), Some(e)) if s >= 0 && e >= s => Ok(Annotation {
                    start: s as usize,
                    end: e as usize,
                    instruction,
                    task,
                }),
                _ => Err(bad(
                    path,
                    "an `info.indx` pair is not two increasing integers",
                )),
            }
        })
        .collect()
}

/// Reads `ep_start_end_ids.npy`: (N, 2) inclusive frame ranges.
pub fn read_segments(path: &Path) -> Result<Vec<(usize, usize)>, DataError> {
    let npy = read(path)?;
    if npy.shape.len() != 2 || npy.shape[1] != 2 {
        return Err(bad(
            path,
            format!("expected shape (N, 2), found {:?}", npy.shape),
        ));
    }
    let v = npy.to_f32();
    Ok(v.chunks_exact(2)
        .map(|c| (c[0] as usize, c[1] as usize))
        .collect())
}

fn frame_path(dir: &Path, i: usize) -> std::path::PathBuf {
    dir.join(format!("episode_{i:07}.npz"))
}

fn image_of(npy: &crate::npy::Npy, path: &Path, key: &str) -> Result<Image, DataError> {
    match (&npy.data, npy.shape.as_slice()) {
        (NpyData::U8(d), [h, w, 3]) => Ok(Image {
            width: *w as u32,
            height: *h as u32,
            data: d.clone(),
        }),
        _ => Err(DataError::Shape {
            file: path.display().to_string(),
            feature: key.into(),
            expected: "uint8 (H, W, 3)".into(),
            found: format!("{} {:?}", npy.descr, npy.shape),
        }),
    }
}

/// Reads frames `start..=end` into an episode.
fn read_range(
    dir: &Path,
    start: usize,
    end: usize,
    instruction: &str,
    meta: EpisodeMeta,
) -> Result<Episode, DataError> {
    let mut ep = Episode::new(instruction, meta);
    let (mut state, mut env, mut act) = (Vec::new(), Vec::new(), Vec::new());
    let (mut stat, mut grip) = (Vec::new(), Vec::new());
    let mut dims = [0usize; 3];
    for i in start..=end {
        let path = frame_path(dir, i);
        let a = read_npz(&path, &FRAME_KEYS)?;
        stat.push(image_of(&a[0], &path, "rgb_static")?);
        grip.push(image_of(&a[1], &path, "rgb_gripper")?);
        for (k, (arr, out)) in [(&a[2], &mut state), (&a[3], &mut act), (&a[4], &mut env)]
            .into_iter()
            .enumerate()
        {
            let v = arr.to_f32();
            if dims[k] == 0 {
                dims[k] = v.len();
            } else if v.len() != dims[k] {
                return Err(DataError::Shape {
                    file: path.display().to_string(),
                    feature: FRAME_KEYS[2 + k].into(),
                    expected: format!("{} values", dims[k]),
                    found: format!("{} values", v.len()),
                });
            }
            out.extend(v);
        }
    }
    let n = end - start + 1;
    ep.columns.insert(
        STATE.into(),
        Column::F32 {
            dim: dims[0],
            values: state,
        },
    );
    ep.columns.insert(
        ACTION.into(),
        Column::F32 {
            dim: dims[1],
            values: act,
        },
    );
    ep.columns.insert(
        ENV_STATE.into(),
        Column::F32 {
            dim: dims[2],
            values: env,
        },
    );
    ep.columns.insert(
        DONE.into(),
        Column::Bool((0..n).map(|t| t == n - 1).collect()),
    );
    let success = ep.meta.success;
    ep.columns.insert(
        SUCCESS.into(),
        Column::Bool((0..n).map(|t| t == n - 1 && success).collect()),
    );
    ep.images.insert(STATIC_CAMERA.into(), stat);
    ep.images.insert(GRIPPER_CAMERA.into(), grip);
    Ok(ep)
}

/// Imports a CALVIN split directory (e.g. `task_ABC_D/training`) into `out`.
pub fn import(
    dir: &Path,
    out: &Path,
    opts: &CalvinOptions,
    tick: &dyn Fn(usize, usize),
) -> Result<CalvinSummary, DataError> {
    let annotations = read_annotations(&dir.join("lang_annotations/auto_lang_ann.npy"))?;
    let segments = if opts.play {
        read_segments(&dir.join("ep_start_end_ids.npy"))?
    } else {
        Vec::new()
    };
    let total = annotations.len() + segments.len();
    let mut writer = DatasetWriter::create(
        out,
        WriterOptions {
            fps: opts.fps,
            robot_type: "franka_calvin".into(),
            overwrite: opts.overwrite,
            feature_names: calvin_names(),
            embodiment: Some(calvin_embodiment()),
            ..Default::default()
        },
    )?;
    for (i, a) in annotations.iter().enumerate() {
        let meta = EpisodeMeta {
            source: Source::Imported,
            sim_task: a.task.clone(),
            noise: 0.0,
            success: true,
            subgoals: Vec::new(),
            ..EpisodeMeta::default()
        };
        writer.add(&read_range(dir, a.start, a.end, &a.instruction, meta)?)?;
        tick(i + 1, total);
    }
    for (j, (s, e)) in segments.iter().enumerate() {
        let meta = EpisodeMeta {
            source: Source::Play,
            sim_task: String::new(),
            noise: 0.0,
            success: true,
            subgoals: Vec::new(),
            ..EpisodeMeta::default()
        };
        writer.add(&read_range(dir, *s, *e, "", meta)?)?;
        tick(annotations.len() + j + 1, total);
    }
    let written = writer.finish()?;
    Ok(CalvinSummary {
        written,
        annotated: annotations.len(),
        play: segments.len(),
    })
}

/// What CALVIN's `robot_obs` and `rel_actions` values are.
fn calvin_names() -> std::collections::BTreeMap<String, serde_json::Value> {
    let state = [
        "tcp_x",
        "tcp_y",
        "tcp_z",
        "tcp_roll",
        "tcp_pitch",
        "tcp_yaw",
        "gripper_width",
        "joint_0",
        "joint_1",
        "joint_2",
        "joint_3",
        "joint_4",
        "joint_5",
        "joint_6",
        "gripper_action",
    ];
    let action = ["dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"];
    [
        (STATE.to_string(), serde_json::json!(state)),
        (ACTION.to_string(), serde_json::json!(action)),
    ]
    .into()
}

/// CALVIN's Franka as GR-1 reads it: the arm is the tcp pose, the gripper state the last
/// gripper command (±1, +1 open), sub-goals from the seven arm joints.
pub fn calvin_embodiment() -> reinbot_core::Embodiment {
    let mut e = reinbot_core::Embodiment::reinbot_sim(&[
        reinbot_core::columns::STATIC_CAMERA,
        reinbot_core::columns::GRIPPER_CAMERA,
    ]);
    e.state_dim = 15;
    e.action_dim = 7;
    e.gripper.state.index = 14;
    e.gripper.action.index = 6;
    e.subgoal_joints = [7, 14];
    e
}

//! A dataset's embodiment ([`reinbot_core::Embodiment`]): the one given, else the one stored
//! beside the dataset (`meta/embodiment.toml`), else one inferred from the features' names and
//! statistics and a look at the episodes, each guess with the reason for it. Where the data
//! cannot tell (no names, two candidate grippers) the error names the field to set.

use std::path::Path;

use reinbot_core::columns::{ACTION, STATE};
use reinbot_core::embodiment::{
    CameraInput, EMBODIMENT_FILE, Embodiment, EmbodimentError, Gripper, GripperChannel,
};
use reinbot_core::{CameraFit, GripperKind};

use crate::DataError;
use crate::lerobot::{Feature, FeatureStats, LeRobotDataset};

/// Where a dataset's embodiment came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// Given by the caller (a config's `[embodiment]`, `--embodiment FILE`).
    Given,
    /// The dataset's `meta/embodiment.toml`.
    Stored,
    /// Inferred from the data; the notes say how.
    Inferred,
}

/// One inferred field: its value and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Note {
    pub field: String,
    pub value: String,
    pub why: String,
}

/// A dataset's embodiment, where it came from, and (inferred) the reasons.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    pub embodiment: Embodiment,
    pub origin: Origin,
    pub notes: Vec<Note>,
}

impl Resolved {
    /// A few lines for a person: the origin, then each inferred field and why.
    pub fn report(&self, dataset: &Path) -> String {
        let mut s = match self.origin {
            Origin::Given => format!(
                "embodiment: as configured, checked against {}\n",
                dataset.display()
            ),
            Origin::Stored => format!("embodiment: {}\n", dataset.join(EMBODIMENT_FILE).display()),
            Origin::Inferred => format!(
                "embodiment inferred from {} (write it with `reinbot dataset inspect {} --write FILE` to fix it):\n",
                dataset.display(),
                dataset.display()
            ),
        };
        for n in &self.notes {
            s.push_str(&format!("  {} = {}  ({})\n", n.field, n.value, n.why));
        }
        s
    }
}

fn invalid(e: EmbodimentError, ds: &LeRobotDataset) -> DataError {
    DataError::Invalid(format!("{}: {e}", ds.root().display()))
}

/// The embodiment of `ds`: `given`, else its stored file, else inferred.
pub fn resolve(ds: &LeRobotDataset, given: Option<&Embodiment>) -> Result<Resolved, DataError> {
    let (embodiment, origin, notes) = match given {
        Some(e) => (e.clone(), Origin::Given, Vec::new()),
        None => match ds.stored_embodiment()? {
            Some(e) => (e, Origin::Stored, Vec::new()),
            None => {
                let (e, notes) = infer(ds)?;
                (e, Origin::Inferred, notes)
            }
        },
    };
    check_against(&embodiment, ds).map_err(|e| invalid(e, ds))?;
    Ok(Resolved {
        embodiment,
        origin,
        notes,
    })
}

/// Writes `e` as TOML to `path` (a temporary name, then a rename).
pub fn write(path: &Path, e: &Embodiment) -> Result<(), DataError> {
    let tmp = path.with_extension("toml.tmp");
    let io = |source| DataError::Io {
        path: path.display().to_string(),
        source,
    };
    std::fs::write(&tmp, e.to_toml()).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Whether `e` fits the dataset: its widths, and cameras the dataset has.
pub fn check_against(e: &Embodiment, ds: &LeRobotDataset) -> Result<(), EmbodimentError> {
    e.validate()?;
    for (key, dim, field) in [
        (STATE, e.state_dim, "state_dim"),
        (ACTION, e.action_dim, "action_dim"),
    ] {
        let f = feature(ds, key)
            .ok_or_else(|| EmbodimentError::new(field, format!("the dataset has no `{key}`")))?;
        if f.numel() != dim {
            return Err(EmbodimentError::new(
                field,
                format!("{dim}, but the dataset's `{key}` has {} values", f.numel()),
            ));
        }
    }
    let cams = cameras(ds);
    for c in &e.cameras {
        if !cams.iter().any(|(k, _)| k == &c.key) {
            return Err(EmbodimentError::new(
                "cameras",
                format!(
                    "`{}` is not a camera of the dataset (it has: {})",
                    c.key,
                    list_or_none(cams.iter().map(|(k, _)| k.as_str()))
                ),
            ));
        }
    }
    Ok(())
}

fn list_or_none<'a>(items: impl Iterator<Item = &'a str>) -> String {
    let v: Vec<&str> = items.collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}

fn feature<'a>(ds: &'a LeRobotDataset, key: &str) -> Option<&'a Feature> {
    ds.features().iter().find(|(k, _)| k == key).map(|(_, f)| f)
}

/// The dataset's camera features, in its order, with their [h, w].
pub fn cameras(ds: &LeRobotDataset) -> Vec<(String, [usize; 2])> {
    ds.features()
        .iter()
        .filter(|(_, f)| f.is_visual() && f.shape.len() == 3)
        .map(|(k, f)| (k.clone(), [f.shape[0], f.shape[1]]))
        .collect()
}

/// A feature's per-value names: a list, or LeRobot's older `{"motors": [...]}` form.
pub fn names_of(f: &Feature) -> Option<Vec<String>> {
    let list = match &f.names {
        serde_json::Value::Array(a) => a.clone(),
        serde_json::Value::Object(o) => o.values().find_map(|v| v.as_array().cloned())?,
        _ => return None,
    };
    let v: Vec<String> = list
        .iter()
        .filter_map(|n| n.as_str().map(str::to_string))
        .collect();
    (v.len() == f.numel()).then_some(v)
}

/// Infers the embodiment, with a note for each field.
pub fn infer(ds: &LeRobotDataset) -> Result<(Embodiment, Vec<Note>), DataError> {
    let fail = |e: EmbodimentError| invalid(e, ds);
    let state = feature(ds, STATE).ok_or_else(|| {
        fail(EmbodimentError::new(
            "state_dim",
            format!("the dataset has no `{STATE}` feature"),
        ))
    })?;
    let action = feature(ds, ACTION).ok_or_else(|| {
        fail(EmbodimentError::new(
            "action_dim",
            format!("the dataset has no `{ACTION}` feature"),
        ))
    })?;
    let (state_dim, action_dim) = (state.numel(), action.numel());
    let mut notes = vec![
        Note {
            field: "state_dim".into(),
            value: state_dim.to_string(),
            why: format!("`{STATE}` shape"),
        },
        Note {
            field: "action_dim".into(),
            value: action_dim.to_string(),
            why: format!("`{ACTION}` shape"),
        },
    ];
    let state_names = names_of(state);
    let action_names = names_of(action);
    let gs = gripper_index(state_names.as_deref(), "state", STATE).map_err(fail)?;
    let ga = gripper_index(action_names.as_deref(), "action", ACTION).map_err(fail)?;
    notes.push(Note {
        field: "gripper.state.index".into(),
        value: gs.to_string(),
        why: format!(
            "the state value named `{}`",
            state_names.as_ref().map_or("", |n| &n[gs])
        ),
    });
    notes.push(Note {
        field: "gripper.action.index".into(),
        value: ga.to_string(),
        why: format!(
            "the action value named `{}`",
            action_names.as_ref().map_or("", |n| &n[ga])
        ),
    });
    let stat = |key: &str| {
        ds.stats(key).ok_or_else(|| {
            DataError::Invalid(format!(
                "{}: meta/stats.json has no `{key}` entry",
                ds.root().display()
            ))
        })
    };
    let (ss, sa) = (stat(STATE)?, stat(ACTION)?);
    let (state_kind, s_lo, s_hi, s_why) = kind_of(&ss, gs);
    let (action_kind, a_lo, a_hi, a_why) = kind_of(&sa, ga);
    notes.push(Note {
        field: "gripper.state.kind".into(),
        value: state_kind.to_string(),
        why: s_why,
    });
    notes.push(Note {
        field: "gripper.action.kind".into(),
        value: action_kind.to_string(),
        why: a_why,
    });
    let state_ch = GripperChannel {
        index: gs,
        closed: s_lo,
        open: s_hi,
        kind: state_kind,
    };
    notes.push(Note {
        field: "gripper.state.open".into(),
        value: format!("{s_hi} (closed = {s_lo})"),
        why: "the larger value, as for a width or a position; a label only: training and serving map values back the same way".into(),
    });
    let corr = command_response(ds, gs, ga)?;
    let same_way = corr.is_none_or(|c| c >= 0.0);
    let action_ch = GripperChannel {
        index: ga,
        closed: if same_way { a_lo } else { a_hi },
        open: if same_way { a_hi } else { a_lo },
        kind: action_kind,
    };
    notes.push(Note {
        field: "gripper.action.open".into(),
        value: format!("{} (closed = {})", action_ch.open, action_ch.closed),
        why: match corr {
            Some(c) => format!("the command correlates {c:+.2} with the next gripper state"),
            None => "assumed to move the state the same way: the episodes do not show it (|correlation| < 0.1)".into(),
        },
    });
    let state_arm: Vec<usize> = (0..state_dim).filter(|&i| i != gs).collect();
    notes.push(Note {
        field: "state_arm".into(),
        value: format!("{} values", state_arm.len()),
        why: "every state value but the gripper's".into(),
    });
    let subgoal_joints = joint_range(state_names.as_deref(), &state_arm, state_dim);
    notes.push(Note {
        field: "subgoal_joints".into(),
        value: format!("[{}, {}]", subgoal_joints.0[0], subgoal_joints.0[1]),
        why: subgoal_joints.1,
    });
    let cams = cameras(ds);
    notes.push(Note {
        field: "cameras".into(),
        value: list_or_none(cams.iter().map(|(k, _)| k.as_str())),
        why: if cams.is_empty() {
            "the dataset has no image or video feature: the policy acts from state and language"
                .into()
        } else {
            format!(
                "every camera feature ({}), each fitted to the network's input by a centre crop",
                cams.iter()
                    .map(|(_, [h, w])| format!("{h}×{w}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        },
    });
    let e = Embodiment {
        state_dim,
        action_dim,
        state_arm,
        gripper: Gripper {
            state: state_ch,
            action: action_ch,
        },
        subgoal_joints: subgoal_joints.0,
        cameras: cams
            .into_iter()
            .map(|(key, _)| CameraInput {
                key,
                fit: CameraFit::Crop,
            })
            .collect(),
    };
    e.validate().map_err(fail)?;
    Ok((e, notes))
}

/// The one value named like a gripper, or an error naming the field to set.
fn gripper_index(
    names: Option<&[String]>,
    side: &str,
    key: &str,
) -> Result<usize, EmbodimentError> {
    let field = format!("gripper.{side}.index");
    let Some(names) = names else {
        return Err(EmbodimentError::new(
            field,
            format!(
                "`{key}` has no per-value names, so the gripper's place is unknown: set it (and the rest of [embodiment]; `reinbot dataset inspect DIR --write FILE` writes a template)"
            ),
        ));
    };
    let hits: Vec<usize> = names
        .iter()
        .enumerate()
        .filter(|(_, n)| n.to_lowercase().contains("grip"))
        .map(|(i, _)| i)
        .collect();
    // A copy from an earlier step (`prev_gripper`, `last_gripper`) is not the gripper now.
    let earlier = |n: &str| {
        ["prev", "last"]
            .iter()
            .any(|p| n.to_lowercase().contains(p))
    };
    let current: Vec<usize> = hits
        .iter()
        .copied()
        .filter(|&i| !earlier(&names[i]))
        .collect();
    let hits = if hits.len() > 1 && current.len() == 1 {
        current
    } else {
        hits
    };
    match hits.as_slice() {
        [i] => Ok(*i),
        [] => Err(EmbodimentError::new(
            field,
            format!(
                "no value of `{key}` is named like a gripper ({}): set the index",
                names.join(", ")
            ),
        )),
        many => Err(EmbodimentError::new(
            field,
            format!(
                "several values of `{key}` could be the gripper ({}): set the one the policy should use",
                many.iter()
                    .map(|&i| format!("{i} `{}`", names[i]))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
    }
}

/// Binary when the value only takes its two extremes: for values in [lo, hi] with mean m the
/// variance is at most (m − lo)(hi − m), reached exactly by a two-valued one.
fn kind_of(s: &FeatureStats, i: usize) -> (GripperKind, f32, f32, String) {
    let (lo, hi, m, sd) = (s.min[i], s.max[i], s.mean[i], s.std[i]);
    let bound = (m - lo) * (hi - m);
    let two_valued = hi > lo && bound > 0.0 && sd * sd >= 0.98 * bound;
    let kind = if two_valued {
        GripperKind::Binary
    } else {
        GripperKind::Continuous
    };
    let why = format!(
        "range [{}, {}], std {sd:.3} {} the {:.3} of a two-valued signal",
        lo as f32,
        hi as f32,
        if two_valued { "≈" } else { "below" },
        bound.max(0.0).sqrt()
    );
    (kind, lo as f32, hi as f32, why)
}

/// Correlation of the gripper command at t with the gripper state at t + 1, over up to 40
/// episodes spread over the dataset (None where either does not vary or it is under 0.1).
fn command_response(ds: &LeRobotDataset, gs: usize, ga: usize) -> Result<Option<f64>, DataError> {
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    // Spread over the dataset: the first episodes are often one task, whose gripper may idle.
    let n_eps = ds.num_episodes();
    let picked = n_eps.min(40);
    for i in (0..picked).map(|k| k * n_eps / picked) {
        let ep = ds.read_episode_features(i, &|k| k == STATE || k == ACTION)?;
        let (Some((sd, s)), Some((ad, a))) = (ep.f32(STATE), ep.f32(ACTION)) else {
            continue;
        };
        let n = (s.len() / sd).min(a.len() / ad);
        for t in 0..n.saturating_sub(1) {
            xs.push(a[t * ad + ga] as f64);
            ys.push(s[(t + 1) * sd + gs] as f64);
        }
    }
    let n = xs.len() as f64;
    if n < 3.0 {
        return Ok(None);
    }
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let cov: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let vx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    let vy: f64 = ys.iter().map(|y| (y - my).powi(2)).sum();
    let corr = (vx > 1e-12 && vy > 1e-12).then(|| cov / (vx * vy).sqrt());
    // A correlation this weak says nothing about the sign.
    Ok(corr.filter(|c| c.abs() >= 0.1))
}

/// The state values whose motion marks sub-goals: those named `joint…` (a contiguous run),
/// else the first contiguous run of arm values.
fn joint_range(names: Option<&[String]>, arm: &[usize], dim: usize) -> ([usize; 2], String) {
    if let Some(names) = names {
        let joints: Vec<usize> = (0..dim)
            .filter(|&i| names[i].to_lowercase().contains("joint"))
            .collect();
        if let (Some(&a), Some(&b)) = (joints.first(), joints.last())
            && b + 1 - a == joints.len()
        {
            return (
                [a, b + 1],
                format!(
                    "the values named like joints, `{}` … `{}`",
                    names[a], names[b]
                ),
            );
        }
    }
    let start = arm.first().copied().unwrap_or(0);
    let mut end = start + 1;
    while arm.contains(&end) {
        end += 1;
    }
    let end = if arm.is_empty() { dim.min(1) } else { end };
    (
        [start, end],
        "no contiguous values named `joint`: the first run of arm values".into(),
    )
}

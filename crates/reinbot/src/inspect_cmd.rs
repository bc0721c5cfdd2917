//! `reinbot dataset inspect DIR`: what a LeRobot v3 dataset holds, and the embodiment reinbot
//! reads from it (stored, or inferred with the reason for each field).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use reinbot_core::columns::{REWARD, SUCCESS};
use reinbot_data::embodiment::{Origin, resolve, write};
use reinbot_data::lerobot::LeRobotDataset;

pub fn run(dir: &Path, write_to: Option<&PathBuf>, json: bool) -> Result<()> {
    let ds = LeRobotDataset::open(dir)?;
    let resolved = resolve(&ds, None);
    if json {
        let features: Vec<serde_json::Value> = ds
            .features()
            .iter()
            .map(|(k, f)| serde_json::json!({"key": k, "dtype": f.dtype, "shape": f.shape, "names": f.names, "codec": codec(f)}))
            .collect();
        let v = serde_json::json!({
            "dataset": dir,
            "fps": ds.fps(),
            "episodes": ds.num_episodes(),
            "frames": ds.num_frames(),
            "features": features,
            "embodiment": resolved.as_ref().ok().map(|r| &r.embodiment),
            "origin": resolved.as_ref().ok().map(|r| format!("{:?}", r.origin).to_lowercase()),
            "notes": resolved.as_ref().ok().map(|r| r.notes.iter().map(|n| serde_json::json!({"field": n.field, "value": n.value, "why": n.why})).collect::<Vec<_>>()),
            "error": resolved.as_ref().err().map(|e| e.to_string()),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "{}: LeRobot {}, {} episodes, {} frames at {} fps, robot `{}`",
            dir.display(),
            ds.info().codebase_version,
            ds.num_episodes(),
            ds.num_frames(),
            ds.fps(),
            ds.info().robot_type.as_deref().unwrap_or("?")
        );
        for (k, f) in ds.features() {
            let names = match reinbot_data::embodiment::names_of(f) {
                Some(n) if n.len() > 6 => {
                    format!("  [{}, … {} more]", n[..6].join(", "), n.len() - 6)
                }
                Some(n) => format!("  [{}]", n.join(", ")),
                None if f.is_visual() => String::new(),
                None => "  (no names)".into(),
            };
            let codec = codec(f).map_or(String::new(), |c| format!("  {c} video"));
            println!("  {k:<32} {:<8} {:?}{names}{codec}", f.dtype, f.shape);
        }
        let has = |k: &str| ds.features().iter().any(|(key, _)| key == k);
        println!(
            "  success: {}; reward: {}",
            if has(SUCCESS) {
                format!("`{SUCCESS}`")
            } else {
                format!("no `{SUCCESS}` column")
            },
            if has(REWARD) {
                format!("`{REWARD}`")
            } else {
                "none recorded".into()
            }
        );
        match &resolved {
            Ok(r) => {
                print!("{}", r.report(dir));
                if r.origin == Origin::Inferred && write_to.is_none() {
                    println!("\n{}", r.embodiment.to_toml());
                }
            }
            Err(e) => println!("embodiment: cannot be inferred: {e}"),
        }
    }
    let r = resolved.with_context(|| {
        format!(
            "{}: write the embodiment by hand (fields as `reinbot dataset inspect` of reinbot's own data prints them) and pass it with --embodiment FILE, or save it as {}/meta/embodiment.toml",
            dir.display(),
            dir.display()
        )
    })?;
    if let Some(path) = write_to {
        write(path, &r.embodiment)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

fn codec(f: &reinbot_data::lerobot::Feature) -> Option<String> {
    f.info
        .as_ref()?
        .get("video.codec")?
        .as_str()
        .map(str::to_string)
}

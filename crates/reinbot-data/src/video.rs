//! Decoding video-backed datasets with the `ffmpeg` program (the hub's default storage).

use std::path::Path;
use std::process::Command;

use reinbot_core::Image;

use crate::DataError;

/// Decodes every frame of `path` to RGB at `width`×`height` with `ffmpeg` from the PATH.
pub fn decode(path: &Path, width: u32, height: u32) -> Result<Vec<Image>, DataError> {
    decode_with("ffmpeg", path, width, height)
}

/// [`decode`] with a given ffmpeg program.
pub fn decode_with(
    program: &str,
    path: &Path,
    width: u32,
    height: u32,
) -> Result<Vec<Image>, DataError> {
    if !path.exists() {
        return Err(DataError::Missing {
            file: path.display().to_string(),
            what: "the video file".into(),
        });
    }
    let out = Command::new(program)
        .args(["-v", "error", "-nostdin", "-i"])
        .arg(path)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-s", &format!("{width}x{height}"), "-"])
        .output()
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => DataError::Video {
                file: path.display().to_string(),
                message: "this dataset stores cameras as video; install ffmpeg (e.g. `apt-get install ffmpeg`) to read it".into(),
            },
            _ => DataError::Video { file: path.display().to_string(), message: e.to_string() },
        })?;
    if !out.status.success() {
        return Err(DataError::Video {
            file: path.display().to_string(),
            message: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    let frame = (width * height * 3) as usize;
    if frame == 0 || out.stdout.len() % frame != 0 {
        return Err(DataError::Video {
            file: path.display().to_string(),
            message: format!(
                "decoded {} bytes, not a whole number of {width}x{height} RGB frames",
                out.stdout.len()
            ),
        });
    }
    Ok(out
        .stdout
        .chunks_exact(frame)
        .map(|c| Image {
            width,
            height,
            data: c.to_vec(),
        })
        .collect())
}

//! Video-backed datasets (the hub's default storage): cameras encoded to and decoded from MP4
//! with the `ffmpeg` program.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

use reinbot_core::{Image, VideoCodec};

use crate::{DataError, io_error};

/// Whether an `ffmpeg` program on the PATH runs (what reading and writing video needs).
pub fn ffmpeg_available() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success())
}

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

/// How the cameras of a video-backed dataset are encoded. The defaults are LeRobot's
/// (`encode_video_frames`: SVT-AV1, yuv420p, a keyframe every 2 frames, CRF 30), so a dataset
/// written here compresses and seeks like one the hub's tools wrote.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VideoOptions {
    pub codec: VideoCodec,
    /// Constant rate factor: lower keeps more detail and makes larger files.
    pub crf: u32,
    /// Frames between keyframes; small, so decoding an episode in the middle of a file is cheap.
    pub gop: u32,
    /// The ffmpeg program (from the PATH by default).
    pub program: String,
}

impl Default for VideoOptions {
    fn default() -> Self {
        Self {
            codec: VideoCodec::Av1,
            crf: 30,
            gop: 2,
            program: "ffmpeg".into(),
        }
    }
}

/// The chroma layout every written video uses (what LeRobot writes and every decoder reads).
pub const PIXEL_FORMAT: &str = "yuv420p";

impl VideoOptions {
    /// LeRobot v3's `info` block of a video feature in `meta/info.json` (the keys lerobot 0.6.1
    /// writes, but for the decoding backend it used).
    pub fn feature_info(&self, width: u32, height: u32, fps: u32) -> serde_json::Value {
        let preset = self.codec.ffmpeg_preset();
        serde_json::json!({
            "video.height": height,
            "video.width": width,
            "video.codec": self.codec.name(),
            "video.pix_fmt": PIXEL_FORMAT,
            "video.fps": fps,
            "video.channels": 3,
            "has_audio": false,
            "video.g": self.gop,
            "video.crf": self.crf,
            "video.preset": preset.parse::<u32>().map_or(serde_json::json!(preset), |p| serde_json::json!(p)),
            "video.fast_decode": 0,
            "video.extra_options": {},
            "is_depth_map": false,
        })
    }
}

/// One MP4 file being written: RGB frames go to an `ffmpeg` child through a pipe, so no frame
/// is kept in memory and encoding runs beside the caller.
pub struct VideoEncoder {
    child: Child,
    stdin: Option<ChildStdin>,
    path: PathBuf,
    log: PathBuf,
    width: u32,
    height: u32,
    frames: usize,
}

impl VideoEncoder {
    /// Starts encoding `width`×`height` frames at `fps` into `path` (its directory is created).
    pub fn start(
        opts: &VideoOptions,
        path: &Path,
        width: u32,
        height: u32,
        fps: u32,
    ) -> Result<Self, DataError> {
        let video_error = |message: String| DataError::Video {
            file: path.display().to_string(),
            message,
        };
        if !width.is_multiple_of(2) || !height.is_multiple_of(2) || width == 0 || height == 0 {
            return Err(video_error(format!(
                "frames are {width}x{height}; {PIXEL_FORMAT} video needs an even, non-zero width and height"
            )));
        }
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io_error(dir))?;
        }
        // ffmpeg's messages go to a file beside the video: a pipe nobody reads while frames
        // are written could fill up and stall the encoder.
        let log = path.with_extension("ffmpeg.log");
        let log_file = std::fs::File::create(&log).map_err(io_error(&log))?;
        let mut child = Command::new(&opts.program)
            .args(["-y", "-v", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"])
            .args(["-s", &format!("{width}x{height}"), "-framerate", &fps.to_string()])
            .args(["-i", "pipe:0", "-c:v", opts.codec.ffmpeg_encoder()])
            .args(["-pix_fmt", PIXEL_FORMAT, "-g", &opts.gop.to_string()])
            .args(["-crf", &opts.crf.to_string(), "-preset", opts.codec.ffmpeg_preset()])
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(log_file)
            .spawn()
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::NotFound => video_error(format!(
                    "writing video needs ffmpeg (`{}` was not found; e.g. `apt-get install ffmpeg`)",
                    opts.program
                )),
                _ => video_error(e.to_string()),
            })?;
        let stdin = child.stdin.take();
        Ok(Self {
            child,
            stdin,
            path: path.to_path_buf(),
            log,
            width,
            height,
            frames: 0,
        })
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Bytes of the file so far (behind what is written by ffmpeg's buffers).
    pub fn bytes_on_disk(&self) -> u64 {
        std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0)
    }

    /// Appends one frame.
    pub fn push(&mut self, frame: &Image) -> Result<(), DataError> {
        if frame.width != self.width || frame.height != self.height {
            return Err(DataError::Video {
                file: self.path.display().to_string(),
                message: format!(
                    "frame {} is {}x{}, the video is {}x{}",
                    self.frames, frame.width, frame.height, self.width, self.height
                ),
            });
        }
        let stdin = self.stdin.as_mut().expect("open until finish");
        if stdin.write_all(&frame.data).is_err() {
            // The encoder stopped: its own message says why.
            let _ = self.child.wait();
            return Err(self.failure("ffmpeg stopped reading frames"));
        }
        self.frames += 1;
        Ok(())
    }

    /// Closes the stream and waits for the file to be complete.
    pub fn finish(mut self) -> Result<usize, DataError> {
        drop(self.stdin.take());
        let status = self.child.wait().map_err(io_error(&self.path))?;
        if !status.success() {
            return Err(self.failure(&format!("ffmpeg exited with {status}")));
        }
        let _ = std::fs::remove_file(&self.log);
        Ok(self.frames)
    }

    /// The encoder's failure, with its error lines (SVT-AV1 prints a banner of info lines
    /// around them).
    fn failure(&self, what: &str) -> DataError {
        let log = std::fs::read_to_string(&self.log).unwrap_or_default();
        let errors: Vec<&str> = log
            .lines()
            .filter(|l| l.to_ascii_lowercase().contains("error"))
            .collect();
        let detail = if errors.is_empty() {
            log.trim().to_string()
        } else {
            errors.join("; ")
        };
        DataError::Video {
            file: self.path.display().to_string(),
            message: format!("{what}: {detail}"),
        }
    }
}

impl Drop for VideoEncoder {
    fn drop(&mut self) {
        if self.stdin.is_some() {
            // Dropped unfinished (an error elsewhere): stop the encoder rather than leave it.
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

//! Video-backed datasets written by reinbot: the cameras as MP4 in LeRobot v3's layout, read
//! back within the codec's error of the PNG-backed dataset, with the metadata lerobot 0.6.1
//! writes for the same layout (its own fixture is the reference).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use parquet::file::reader::{FileReader, SerializedFileReader};
use reinbot_core::{Image, VideoCodec};
use reinbot_data::lerobot::{DatasetWriter, LeRobotDataset, WriterOptions};
use reinbot_data::video::VideoOptions;
use reinbot_data::{Column, Episode, EpisodeMeta, Source};
use serde_json::Value;

/// The simulator's camera sizes (SVT-AV1 1.4, Debian 12's, encodes nothing under 64×64).
const CAMERAS: [(&str, u32, u32); 2] = [
    ("observation.images.static", 96, 96),
    ("observation.images.gripper", 64, 64),
];

fn ffmpeg_available() -> bool {
    let ok = reinbot_data::video::ffmpeg_available();
    // CI installs ffmpeg (.ci/run); there these tests must run.
    assert!(
        ok || std::env::var_os("CI").is_none(),
        "ffmpeg is missing on CI"
    );
    if !ok {
        eprintln!("skipping: ffmpeg is not installed");
    }
    ok
}

/// A smooth scene moving a little every frame, as a camera sees one (noise would measure the
/// codec's worst case, not its error on camera images).
fn frame(w: u32, h: u32, t: usize, episode: usize) -> Image {
    let t = t as f32 + 7.0 * episode as f32;
    let data = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x as f32, y as f32)))
        .flat_map(|(x, y)| {
            [
                128.0 + 100.0 * ((x + t) * 0.2).sin(),
                y * 255.0 / h as f32,
                128.0 + 80.0 * ((x - y + 2.0 * t) * 0.15).cos(),
            ]
        })
        .map(|v| v.round().clamp(0.0, 255.0) as u8)
        .collect();
    Image {
        width: w,
        height: h,
        data,
    }
}

fn episode(i: usize, len: usize) -> Episode {
    let meta = EpisodeMeta {
        source: [Source::Expert, Source::Noisy][i % 2],
        sim_task: "open_drawer".into(),
        noise: 0.05 * i as f32,
        success: i.is_multiple_of(2),
        subgoals: vec![2, len as u32 - 1],
        scene: reinbot_core::SceneName::A,
    };
    let mut ep = Episode::new("open the drawer", meta);
    ep.columns.insert(
        "observation.state".into(),
        Column::F32 {
            dim: 3,
            values: (0..len * 3).map(|j| j as f32 * 0.5 + i as f32).collect(),
        },
    );
    ep.columns.insert(
        "action".into(),
        Column::F32 {
            dim: 2,
            values: (0..len * 2).map(|j| (j as f32).sin()).collect(),
        },
    );
    for (key, w, h) in CAMERAS {
        ep.images
            .insert(key.into(), (0..len).map(|t| frame(w, h, t, i)).collect());
    }
    ep
}

fn write(out: &Path, episodes: &[Episode], video: Option<VideoOptions>, video_file_mb: u64) {
    let mut w = DatasetWriter::create(
        out,
        WriterOptions {
            fps: 20,
            video,
            video_file_mb,
            ..Default::default()
        },
    )
    .unwrap();
    for e in episodes {
        w.add(e).unwrap();
    }
    w.finish().unwrap();
}

fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            if e.file_type().unwrap().is_dir() {
                dir_bytes(&e.path())
            } else {
                e.metadata().unwrap().len()
            }
        })
        .sum()
}

fn abs_error(a: &Image, b: &Image) -> (i32, f64) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let (mut max, mut sum) = (0i32, 0f64);
    for (p, q) in a.data.iter().zip(&b.data) {
        let d = (*p as i32 - *q as i32).abs();
        max = max.max(d);
        sum += d as f64;
    }
    (max, sum / a.data.len() as f64)
}

/// Max and mean absolute error over every pixel of every camera of every episode. The
/// numeric columns and metadata must be equal, and every decoded frame nearer its own source
/// frame than the source frames before and after it (so no frame is shifted in time).
fn compare(png: &LeRobotDataset, video: &LeRobotDataset) -> (i32, f64) {
    assert_eq!(png.num_episodes(), video.num_episodes());
    let (mut max, mut sum, mut n) = (0i32, 0f64, 0usize);
    for i in 0..png.num_episodes() {
        let (a, b) = (png.read_episode(i).unwrap(), video.read_episode(i).unwrap());
        assert_eq!(a.columns, b.columns, "episode {i}");
        assert_eq!(a.meta, b.meta, "episode {i}");
        assert_eq!(a.instruction, b.instruction, "episode {i}");
        for (key, ..) in CAMERAS {
            let (source, decoded) = (&a.images[key], &b.images[key]);
            assert_eq!(source.len(), decoded.len(), "episode {i}, {key}: frames");
            for (t, frame) in decoded.iter().enumerate() {
                let (m, mean) = abs_error(&source[t], frame);
                for other in [t.wrapping_sub(1), t + 1] {
                    if let Some(o) = source.get(other) {
                        let (_, off) = abs_error(o, frame);
                        assert!(
                            mean < off,
                            "episode {i}, {key}: frame {t} is nearer frame {other}"
                        );
                    }
                }
                max = max.max(m);
                sum += mean;
                n += 1;
            }
        }
    }
    (max, sum / n as f64)
}

#[test]
fn a_video_backed_dataset_reads_back_within_the_codec_error_of_the_png_one() {
    if !ffmpeg_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let episodes: Vec<Episode> = (0..4).map(|i| episode(i, 30 + 5 * i)).collect();
    let png_root = dir.path().join("png");
    write(&png_root, &episodes, None, 200);
    let png = LeRobotDataset::open(&png_root).unwrap();
    for codec in VideoCodec::ALL {
        let root = dir.path().join(codec.name());
        let opts = VideoOptions {
            codec: *codec,
            ..Default::default()
        };
        write(&root, &episodes, Some(opts), 200);
        let video = LeRobotDataset::open(&root).unwrap();
        let (max, mean) = compare(&png, &video);
        eprintln!(
            "{codec}: decode error max {max}, mean {mean:.2}; size {} / {} bytes",
            dir_bytes(&root),
            dir_bytes(&png_root)
        );
        // Lossy at LeRobot's CRF 30, with chroma at half resolution: a few levels on average
        // (lerobot's own 32×32 fixture decodes at max 74, mean 3.2; this pattern's colour
        // changes every few pixels: AV1 max 52, mean 4.2, H.264 max 73, mean 6.0), more at sharp
        // edges. The frame-by-frame check in `compare` is what catches a misplaced frame.
        assert!(
            mean < 8.0 && max <= 100,
            "{codec}: max {max}, mean {mean:.2}"
        );
        for (key, w, h) in CAMERAS {
            let file = root.join(format!("videos/{key}/chunk-000/file-000.mp4"));
            assert!(file.is_file(), "{}", file.display());
            let feature = &video.info().features[key];
            assert_eq!(feature["dtype"], "video");
            assert_eq!(feature["shape"], serde_json::json!([h, w, 3]));
            assert_eq!(feature["info"]["video.codec"], codec.name());
        }
        // No ffmpeg log or temporary file is left behind.
        let logs: Vec<PathBuf> = walk(&root)
            .into_iter()
            .filter(|p| {
                !p.extension()
                    .is_some_and(|e| e == "mp4" || e == "parquet" || e == "json")
            })
            .collect();
        assert!(logs.is_empty(), "{logs:?}");
    }
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn video_files_roll_over_at_their_size_limit_and_each_episode_keeps_its_span() {
    if !ffmpeg_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let episodes: Vec<Episode> = (0..3).map(|i| episode(i, 12)).collect();
    let png_root = dir.path().join("png");
    write(&png_root, &episodes, None, 200);
    // A limit of 0 MB closes a camera's file after every episode.
    let root = dir.path().join("rolled");
    write(&root, &episodes, Some(VideoOptions::default()), 0);
    let video = LeRobotDataset::open(&root).unwrap();
    for (i, e) in video.episodes().iter().enumerate() {
        let span = e.videos["observation.images.static"];
        assert_eq!((span.chunk, span.file), (0, i as i64));
        assert_eq!((span.from_timestamp, span.to_timestamp), (0.0, 12.0 / 20.0));
    }
    let (max, mean) = compare(&LeRobotDataset::open(&png_root).unwrap(), &video);
    assert!(mean < 6.0 && max <= 80, "max {max}, mean {mean:.2}");
    // One file of many episodes: the spans follow each other.
    let root = dir.path().join("one");
    write(&root, &episodes, Some(VideoOptions::default()), 200);
    let spans: Vec<(f64, f64)> = LeRobotDataset::open(&root)
        .unwrap()
        .episodes()
        .iter()
        .map(|e| {
            let s = e.videos["observation.images.gripper"];
            (s.from_timestamp, s.to_timestamp)
        })
        .collect();
    assert_eq!(spans, vec![(0.0, 0.6), (0.6, 1.2), (1.2, 1.8)]);
}

fn parquet_columns(path: &Path) -> BTreeSet<String> {
    let reader = SerializedFileReader::new(std::fs::File::open(path).unwrap()).unwrap();
    reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .root_schema()
        .get_fields()
        .iter()
        .map(|f| f.name().to_string())
        .collect()
}

#[test]
fn the_layout_has_every_column_and_video_field_lerobot_writes() {
    if !ffmpeg_available() {
        return;
    }
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/lerobot_v3_video");
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    write(&root, &[episode(0, 10)], Some(VideoOptions::default()), 200);
    let key = "observation.images.static";
    let episodes = "meta/episodes/chunk-000/file-000.parquet";
    let ours = parquet_columns(&root.join(episodes));
    let theirs = parquet_columns(&fixture.join(episodes));
    // Every table-wide and camera column of lerobot's episodes table (its other features'
    // statistics excepted: the fixture has a reward column, ours do not).
    for column in theirs
        .iter()
        .filter(|c| !c.starts_with("stats/") || c.contains(key))
    {
        assert!(ours.contains(column), "episodes table lacks `{column}`");
    }
    // The data parquet holds no camera column, as lerobot's does not.
    let data = parquet_columns(&root.join("data/chunk-000/file-000.parquet"));
    assert!(!data.contains(key), "{data:?}");
    let info = |root: &Path| -> Value {
        serde_json::from_str(&std::fs::read_to_string(root.join("meta/info.json")).unwrap())
            .unwrap()
    };
    let (ours, theirs) = (info(&root), info(&fixture));
    assert_eq!(ours["video_path"], theirs["video_path"]);
    let fields = |v: &Value| -> BTreeSet<String> {
        v["features"][key]["info"]
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect()
    };
    let missing: Vec<String> = fields(&theirs)
        .difference(&fields(&ours))
        .filter(|k| *k != "video.video_backend") // how lerobot decoded, not what the file is
        .cloned()
        .collect();
    assert!(missing.is_empty(), "video info lacks {missing:?}");
}

#[test]
fn a_missing_encoder_or_odd_frame_size_is_a_clear_error_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let opts = VideoOptions {
        program: "ffmpeg-that-is-not-installed".into(),
        ..Default::default()
    };
    let mut w = DatasetWriter::create(
        &out,
        WriterOptions {
            video: Some(opts),
            ..Default::default()
        },
    )
    .unwrap();
    let err = w.add(&episode(0, 4)).unwrap_err().to_string();
    assert!(
        err.contains("needs ffmpeg") && err.contains("ffmpeg-that-is-not-installed"),
        "{err}"
    );
    drop(w);
    assert!(!out.exists());
    let mut odd = episode(0, 4);
    odd.images.insert(
        "observation.images.static".into(),
        (0..4).map(|t| frame(95, 96, t, 0)).collect(),
    );
    let mut w = DatasetWriter::create(
        &out,
        WriterOptions {
            video: Some(VideoOptions::default()),
            ..Default::default()
        },
    )
    .unwrap();
    let err = w.add(&odd).unwrap_err().to_string();
    assert!(err.contains("95x96") && err.contains("even"), "{err}");
    assert!(err.contains("observation.images.static"), "{err}");
}

fn decoded(root: &Path) -> Vec<Vec<Image>> {
    let ds = LeRobotDataset::open(root).unwrap();
    (0..ds.num_episodes())
        .flat_map(|i| {
            let ep = ds.read_episode(i).unwrap();
            CAMERAS.map(|(key, ..)| ep.images[key].clone())
        })
        .collect()
}

#[test]
fn merging_video_datasets_links_their_files_without_encoding_again() {
    if !ffmpeg_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (a, b, merged) = (
        dir.path().join("a"),
        dir.path().join("b"),
        dir.path().join("m"),
    );
    let episodes: Vec<Episode> = (0..4).map(|i| episode(i, 10)).collect();
    write(&a, &episodes[..2], Some(VideoOptions::default()), 200);
    write(&b, &episodes[2..], Some(VideoOptions::default()), 200);
    reinbot_data::merge::merge(&[a.clone(), b.clone()], &merged, false, &|_, _| {}).unwrap();
    // Bit-exact frames: a second encoding would have moved them.
    let mut want = decoded(&a);
    want.extend(decoded(&b));
    assert_eq!(decoded(&merged), want);
    let file = |root: &Path, i: usize| {
        std::fs::read(root.join(format!(
            "videos/observation.images.static/chunk-000/file-{i:03}.mp4"
        )))
        .unwrap()
    };
    assert_eq!(file(&merged, 0), file(&a, 0));
    assert_eq!(file(&merged, 1), file(&b, 0));
    // One source file merged twice is brought in once.
    let twice = dir.path().join("twice");
    reinbot_data::merge::merge(&[a.clone(), a.clone()], &twice, false, &|_, _| {}).unwrap();
    let ds = LeRobotDataset::open(&twice).unwrap();
    let files: BTreeSet<i64> = ds
        .episodes()
        .iter()
        .map(|e| e.videos["observation.images.static"].file)
        .collect();
    assert_eq!(files, BTreeSet::from([0]));
    assert_eq!(decoded(&twice), [decoded(&a), decoded(&a)].concat());
}

//! LeRobot v3.0: the real lerobot 0.6.1 fixtures read back as `expected.json` says, our own
//! datasets round-trip exactly, and bad input is an error that names the file.

use std::path::{Path, PathBuf};

use reinbot_core::Image;
use reinbot_data::lerobot::{DatasetWriter, LeRobotDataset, WriterOptions};
use reinbot_data::{Column, DataError, Episode, EpisodeMeta, Source};
use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn expected(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(fixture(name).join("expected.json")).unwrap())
        .unwrap()
}

/// The fixture's source image formula (HWC uint8).
fn source_pixel(episode: usize, frame: usize, row: usize, col: usize) -> [u8; 3] {
    let square = (8..16).contains(&row) && (frame % 24..frame % 24 + 8).contains(&col);
    if square {
        return [255, 255, 255];
    }
    [
        (col * 8) as u8,
        (row * 8) as u8,
        ((episode * 60 + frame * 4) % 256) as u8,
    ]
}

fn f32s(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

fn check_scalars(ds: &LeRobotDataset, exp: &Value) {
    assert_eq!(
        ds.num_episodes() as u64,
        exp["total_episodes"].as_u64().unwrap()
    );
    assert_eq!(
        ds.num_frames() as u64,
        exp["total_frames"].as_u64().unwrap()
    );
    assert_eq!(ds.fps() as u64, exp["fps"].as_u64().unwrap());
    for (i, e) in exp["episodes"].as_array().unwrap().iter().enumerate() {
        let ep = ds.read_episode(i).unwrap();
        assert_eq!(
            ep.len() as u64,
            e["length"].as_u64().unwrap(),
            "episode {i} length"
        );
        assert_eq!(ep.instruction, e["task"].as_str().unwrap());
        assert_eq!(
            ds.episodes()[i].from as u64,
            e["dataset_from_index"].as_u64().unwrap()
        );
        for (which, t) in [("first_frame", 0), ("last_frame", ep.len() - 1)] {
            let f = &e[which];
            assert_eq!(
                ep.columns["observation.state"].row(t),
                f32s(&f["observation.state"]),
                "{i} {which} state"
            );
            assert_eq!(
                ep.columns["action"].row(t),
                f32s(&f["action"]),
                "{i} {which} action"
            );
            assert_eq!(
                ep.columns["next.reward"].row(t)[0],
                f["next.reward"].as_f64().unwrap() as f32
            );
            let flag = |k: &str| match &ep.columns[k] {
                Column::Bool(v) => v[t],
                other => panic!("{k} is {other:?}"),
            };
            assert_eq!(flag("next.done"), f["next.done"].as_bool().unwrap());
            assert_eq!(flag("next.success"), f["next.success"].as_bool().unwrap());
        }
        assert_eq!(ep.meta.source, Source::Imported);
    }
    let tasks: Vec<String> = (0..ds.tasks().len())
        .map(|i| exp["tasks"][i.to_string()].as_str().unwrap().to_string())
        .collect();
    assert_eq!(ds.tasks(), tasks.as_slice());
}

#[test]
fn the_lerobot_image_fixture_reads_back_exactly() {
    let exp = expected("lerobot_v3_images");
    let ds = LeRobotDataset::open(&fixture("lerobot_v3_images")).unwrap();
    check_scalars(&ds, &exp);
    for i in 0..ds.num_episodes() {
        let ep = ds.read_episode(i).unwrap();
        let frames = &ep.images["observation.images.static"];
        for (t, img) in frames.iter().enumerate() {
            for row in 0..32 {
                for col in 0..32 {
                    assert_eq!(
                        img.pixel(col, row),
                        source_pixel(i, t, row as usize, col as usize),
                        "ep {i} frame {t} ({row},{col})"
                    );
                }
            }
        }
    }
    // The four pixels expected.json pins, in episode 1 frame 3.
    let ep = ds.read_episode(1).unwrap();
    let img = &ep.images["observation.images.static"][3];
    for p in exp["pixels"]["values"]
        .as_array()
        .or(exp["pixels"].as_array())
        .into_iter()
        .flatten()
    {
        let (r, c) = (
            p["row"].as_u64().unwrap() as u32,
            p["col"].as_u64().unwrap() as u32,
        );
        let rgb: Vec<u8> = p["rgb"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as u8)
            .collect();
        assert_eq!(img.pixel(c, r).to_vec(), rgb);
    }
    let stats = ds
        .stats("observation.state")
        .expect("stats.json has the state");
    assert_eq!(stats.count, 39);
}

#[test]
fn the_lerobot_video_fixture_decodes_within_the_codec_error() {
    if !reinbot_data::video::ffmpeg_available() {
        // CI installs ffmpeg (.ci/run); there this test must run.
        assert!(std::env::var_os("CI").is_none(), "ffmpeg is missing on CI");
        eprintln!("skipping: ffmpeg is not installed");
        return;
    }
    let exp = expected("lerobot_v3_video");
    let ds = LeRobotDataset::open(&fixture("lerobot_v3_video")).unwrap();
    check_scalars(&ds, &exp);
    let (mut max_err, mut sum, mut n) = (0i32, 0f64, 0usize);
    for i in 0..ds.num_episodes() {
        let ep = ds.read_episode(i).unwrap();
        for (t, img) in ep.images["observation.images.static"].iter().enumerate() {
            assert_eq!((img.width, img.height), (32, 32));
            for row in 0..32 {
                for col in 0..32 {
                    let got = img.pixel(col, row);
                    let want = source_pixel(i, t, row as usize, col as usize);
                    for c in 0..3 {
                        let d = (got[c] as i32 - want[c] as i32).abs();
                        max_err = max_err.max(d);
                        sum += d as f64;
                        n += 1;
                    }
                }
            }
        }
    }
    let mean = sum / n as f64;
    // LeRobot's own decoder reports max 74, mean 3.23 for this lossy AV1 file.
    eprintln!("video decode error: max {max_err}, mean {mean:.2}");
    assert!(
        max_err <= 80 && mean < 4.0,
        "decoded frames off by max {max_err}, mean {mean:.2}"
    );
}

#[test]
fn a_missing_ffmpeg_is_a_clear_error() {
    let video = fixture("lerobot_v3_video/videos/observation.images.static/chunk-000/file-000.mp4");
    let err = reinbot_data::video::decode_with("ffmpeg-that-is-not-installed", &video, 32, 32)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("install ffmpeg") && err.contains("file-000.mp4"),
        "{err}"
    );
}

fn gradient(w: u32, h: u32, seed: u32) -> Image {
    let data = (0..w * h)
        .flat_map(|i| [(i * 7 + seed) as u8, (i / w * 5) as u8, (seed * 31) as u8])
        .collect();
    Image {
        width: w,
        height: h,
        data,
    }
}

fn generated_episode(i: usize, len: usize) -> Episode {
    let meta = EpisodeMeta {
        source: [Source::Expert, Source::Noisy, Source::Play][i % 3],
        sim_task: if i % 3 == 2 {
            String::new()
        } else {
            "open_drawer".into()
        },
        noise: 0.05 * i as f32,
        success: i.is_multiple_of(2),
        subgoals: vec![3, 7, len as u32 - 1],
        scene: [reinbot_core::SceneName::A, reinbot_core::SceneName::D][i % 2],
    };
    let mut ep = Episode::new(if i % 3 == 2 { "" } else { "open the drawer" }, meta);
    let f = |k: usize| {
        (0..len * k)
            .map(|j| (j as f32 * 0.37 + i as f32).sin() * 1e3)
            .collect::<Vec<f32>>()
    };
    ep.columns.insert(
        "observation.state".into(),
        Column::F32 {
            dim: 12,
            values: f(12),
        },
    );
    ep.columns.insert(
        "observation.environment_state".into(),
        Column::F32 {
            dim: 24,
            values: f(24),
        },
    );
    ep.columns.insert(
        "action".into(),
        Column::F32 {
            dim: 5,
            values: f(5),
        },
    );
    ep.columns.insert(
        "reward.total".into(),
        Column::F32 {
            dim: 1,
            values: f(1),
        },
    );
    ep.columns.insert(
        "next.success".into(),
        Column::Bool((0..len).map(|t| t == len - 1).collect()),
    );
    ep.columns.insert(
        "subgoal_index".into(),
        Column::I64((0..len as i64).map(|t| t / 4).collect()),
    );
    ep.images.insert(
        "observation.images.static".into(),
        (0..len)
            .map(|t| gradient(24, 20, t as u32 + i as u32))
            .collect(),
    );
    ep.images.insert(
        "observation.images.gripper".into(),
        (0..len).map(|t| gradient(16, 12, t as u32 * 3)).collect(),
    );
    ep
}

fn write(dir: &Path, episodes: &[Episode]) -> PathBuf {
    let out = dir.join("ds");
    let mut w = DatasetWriter::create(
        &out,
        WriterOptions {
            fps: 20,
            ..Default::default()
        },
    )
    .unwrap();
    for e in episodes {
        w.add(e).unwrap();
    }
    w.finish().unwrap();
    out
}

#[test]
fn write_then_read_gives_back_every_column_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let episodes: Vec<Episode> = (0..5).map(|i| generated_episode(i, 9 + i)).collect();
    let root = write(dir.path(), &episodes);
    let ds = LeRobotDataset::open(&root).unwrap();
    assert_eq!(ds.num_episodes(), 5);
    assert_eq!(ds.num_frames(), (0..5).map(|i| 9 + i).sum::<usize>());
    assert_eq!(ds.tasks(), &["open the drawer".to_string(), String::new()]);
    for (i, e) in episodes.iter().enumerate() {
        assert_eq!(&ds.read_episode(i).unwrap(), e, "episode {i}");
    }
    // What LeRobot needs to find: the layout of the fixtures.
    for f in [
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "data/chunk-000/file-000.parquet",
    ] {
        assert!(root.join(f).is_file(), "{f}");
    }
    let info: Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("meta/info.json")).unwrap())
            .unwrap();
    assert_eq!(info["codebase_version"], "v3.0");
    assert_eq!(
        info["features"]["observation.images.static"]["shape"],
        serde_json::json!([20, 24, 3])
    );
    assert_eq!(info["features"]["action"]["shape"], serde_json::json!([5]));
    let stats = ds.stats("action").unwrap();
    assert_eq!(stats.count, ds.num_frames());
    assert_eq!(stats.mean.len(), 5);
}

#[test]
fn an_unfinished_write_leaves_nothing_under_the_final_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    {
        let mut w = DatasetWriter::create(&out, WriterOptions::default()).unwrap();
        w.add(&generated_episode(0, 5)).unwrap();
        // Dropped without finish(): as if the process died.
    }
    assert!(!out.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "temporary files are cleaned up"
    );
    // And an existing dataset is not replaced without asking.
    let root = write(dir.path(), &[generated_episode(0, 5)]);
    let err = DatasetWriter::create(&root, WriterOptions::default())
        .err()
        .unwrap();
    assert!(matches!(err, DataError::Exists(_)));
    assert_eq!(LeRobotDataset::open(&root).unwrap().num_episodes(), 1);
}

#[test]
fn episodes_with_other_features_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = DatasetWriter::create(&dir.path().join("ds"), WriterOptions::default()).unwrap();
    w.add(&generated_episode(0, 5)).unwrap();
    let mut other = generated_episode(1, 5);
    other.columns.insert(
        "action".into(),
        Column::F32 {
            dim: 7,
            values: vec![0.0; 35],
        },
    );
    let err = w.add(&other).unwrap_err().to_string();
    assert!(err.contains("action"), "{err}");
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dest = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &dest);
        } else {
            std::fs::copy(&p, &dest).unwrap();
        }
    }
}

#[test]
fn a_truncated_parquet_file_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    copy_dir(&fixture("lerobot_v3_images"), &root);
    let data = root.join("data/chunk-000/file-000.parquet");
    let bytes = std::fs::read(&data).unwrap();
    std::fs::write(&data, &bytes[..bytes.len() / 2]).unwrap();
    let ds = LeRobotDataset::open(&root).unwrap();
    let err = ds.read_episode(0).unwrap_err().to_string();
    assert!(
        err.contains("file-000.parquet") && err.contains("parquet"),
        "{err}"
    );
}

#[test]
fn a_missing_info_json_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let err = LeRobotDataset::open(dir.path()).err().unwrap().to_string();
    assert!(
        err.contains("info.json") && err.contains("missing"),
        "{err}"
    );
}

#[test]
fn an_unsupported_codebase_version_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    copy_dir(&fixture("lerobot_v3_images"), &root);
    let info = root.join("meta/info.json");
    let text = std::fs::read_to_string(&info)
        .unwrap()
        .replace("\"v3.0\"", "\"v2.1\"");
    std::fs::write(&info, text).unwrap();
    let err = LeRobotDataset::open(&root).err().unwrap().to_string();
    assert!(
        err.contains("info.json") && err.contains("v2.1") && err.contains("v3.0"),
        "{err}"
    );
}

#[test]
fn a_feature_whose_shape_disagrees_with_its_declaration_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("ds");
    copy_dir(&fixture("lerobot_v3_images"), &root);
    let info = root.join("meta/info.json");
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&info).unwrap()).unwrap();
    v["features"]["observation.state"]["shape"] = serde_json::json!([9]);
    std::fs::write(&info, v.to_string()).unwrap();
    let err = LeRobotDataset::open(&root)
        .unwrap()
        .read_episode(0)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("observation.state")
            && err.contains('9')
            && err.contains('8')
            && err.contains("file-000.parquet"),
        "{err}"
    );

    v["features"]["observation.state"]["shape"] = serde_json::json!([8]);
    v["features"]["observation.images.static"]["shape"] = serde_json::json!([64, 64, 3]);
    std::fs::write(&info, v.to_string()).unwrap();
    let err = LeRobotDataset::open(&root)
        .unwrap()
        .read_episode(0)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("observation.images.static") && err.contains("64x64"),
        "{err}"
    );
}

#[test]
fn a_data_file_on_which_the_parquet_crate_panics_is_an_error_naming_it() {
    // Inputs the lerobot fuzz target found (fuzz/regressions/lerobot): the first byte picks the
    // replaced file (4: the data parquet), the rest is its content.
    let found = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/regressions/lerobot");
    let mut cases = 0;
    for e in std::fs::read_dir(&found).unwrap() {
        let path = e.unwrap().path();
        let input = std::fs::read(&path).unwrap();
        if input[0] % 5 != 4 {
            continue;
        }
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("ds");
        copy_dir(&fixture("lerobot_v3_images"), &root);
        std::fs::write(root.join("data/chunk-000/file-000.parquet"), &input[1..]).unwrap();
        let ds = LeRobotDataset::open(&root).unwrap();
        let errors: Vec<String> = (0..ds.num_episodes())
            .filter_map(|i| ds.read_episode(i).err().map(|e| e.to_string()))
            .collect();
        eprintln!("{}: {errors:?}", path.display());
        assert!(
            errors
                .iter()
                .any(|e| e.contains("data/chunk-000/file-000.parquet") && e.contains("malformed")),
            "{errors:?}"
        );
        cases += 1;
    }
    assert!(cases >= 2);
}

#[test]
fn merging_datasets_keeps_every_episode_in_order_and_refuses_another_frame_rate() {
    let dir = tempfile::tempdir().unwrap();
    let write_at = |name: &str, range: std::ops::Range<usize>, fps: u32| {
        let out = dir.path().join(name);
        let mut w = DatasetWriter::create(
            &out,
            WriterOptions {
                fps,
                ..Default::default()
            },
        )
        .unwrap();
        for i in range {
            w.add(&generated_episode(i, 5 + i)).unwrap();
        }
        w.finish().unwrap();
        out
    };
    let a = write_at("a", 0..3, 20);
    let b = write_at("b", 3..5, 20);
    let merged = dir.path().join("merged");
    let s =
        reinbot_data::merge::merge(&[a.clone(), b.clone()], &merged, false, &|_, _| {}).unwrap();
    assert_eq!(s.episodes, 5);
    let ds = LeRobotDataset::open(&merged).unwrap();
    for i in 0..5 {
        let expected = generated_episode(i, 5 + i);
        let got = ds.read_episode(i).unwrap();
        assert_eq!(got.meta, expected.meta, "episode {i}");
        assert_eq!(got.instruction, expected.instruction, "episode {i}");
        assert_eq!(got.columns, expected.columns, "episode {i}");
        assert_eq!(got.images, expected.images, "episode {i}");
    }
    // A refused merge leaves no output; its message.
    let refused = |inputs: &[PathBuf]| {
        let bad = dir.path().join("bad");
        let err = reinbot_data::merge::merge(inputs, &bad, false, &|_, _| {})
            .unwrap_err()
            .to_string();
        assert!(!bad.exists(), "{err}");
        err
    };
    // Another frame rate is refused, naming the file and the field.
    let c = write_at("c", 5..6, 30);
    let err = refused(&[a.clone(), c.clone()]);
    assert!(
        err.contains(&c.display().to_string()) && err.contains("`fps` is 30"),
        "{err}"
    );
    // A rewarded input beside one as collected is refused before anything is written, naming
    // the input, the column and what to do.
    let rewarded = dir.path().join("rewarded");
    let mut w = DatasetWriter::create(&rewarded, WriterOptions::default()).unwrap();
    let mut ep = generated_episode(6, 8);
    ep.columns.insert(
        "reward.sparse".into(),
        Column::F32 {
            dim: 1,
            values: vec![0.0; 8],
        },
    );
    w.add(&ep).unwrap();
    w.finish().unwrap();
    let err = refused(&[a, rewarded.clone()]);
    assert!(
        err.contains(&rewarded.display().to_string())
            && err.contains("adds `reward.sparse`")
            && err.contains("reinbot reward"),
        "{err}"
    );
    // An existing output is kept unless replacing it is asked for.
    let again = reinbot_data::merge::merge(&[b], &merged, false, &|_, _| {});
    assert!(again.is_err());
    assert_eq!(LeRobotDataset::open(&merged).unwrap().num_episodes(), 5);
}

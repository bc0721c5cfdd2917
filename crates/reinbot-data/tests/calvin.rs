//! CALVIN import on a small CALVIN-format directory built here with the documented keys,
//! its language annotations pickled the way `np.save(dict)` writes them.

use std::io::Write;
use std::path::Path;

use reinbot_data::Source;
use reinbot_data::calvin::{CalvinOptions, import, read_annotations};
use reinbot_data::lerobot::LeRobotDataset;
use reinbot_data::npy::to_bytes;

fn f8(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn write_frame(dir: &Path, i: usize) {
    let file = std::fs::File::create(dir.join(format!("episode_{i:07}.npz"))).unwrap();
    let mut zip = zip::ZipWriter::new(file);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let img = |w: usize, seed: usize| -> Vec<u8> {
        (0..w * w * 3)
            .map(|k| ((k + seed * 13) % 251) as u8)
            .collect()
    };
    let arrays: Vec<(&str, Vec<u8>)> = vec![
        ("rgb_static", to_bytes("|u1", &[20, 20, 3], &img(20, i))),
        ("rgb_gripper", to_bytes("|u1", &[8, 8, 3], &img(8, i + 1))),
        (
            "robot_obs",
            to_bytes(
                "<f8",
                &[15],
                &f8(&(0..15)
                    .map(|k| i as f64 + k as f64 * 0.1)
                    .collect::<Vec<_>>()),
            ),
        ),
        (
            "rel_actions",
            to_bytes(
                "<f8",
                &[7],
                &f8(&(0..7)
                    .map(|k| -(i as f64) * 0.01 + k as f64)
                    .collect::<Vec<_>>()),
            ),
        ),
        (
            "scene_obs",
            to_bytes(
                "<f8",
                &[24],
                &f8(&(0..24).map(|k| (i * k) as f64).collect::<Vec<_>>()),
            ),
        ),
        ("depth_static", to_bytes("<f4", &[2, 2], &[0u8; 16])),
    ];
    for (k, bytes) in arrays {
        zip.start_file(format!("{k}.npy"), opts).unwrap();
        zip.write_all(&bytes).unwrap();
    }
    zip.finish().unwrap();
}

/// Pickle opcodes for a unicode string.
fn s(out: &mut Vec<u8>, text: &str) {
    out.push(b'X');
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(text.as_bytes());
}

fn dtype(out: &mut Vec<u8>, name: &str) {
    out.extend_from_slice(b"cnumpy\ndtype\n");
    s(out, name);
    out.extend_from_slice(&[0x89, 0x88, 0x87, b'R', b'(', b'K', 3]);
    s(out, if name == "O8" { "|" } else { "<" });
    out.extend_from_slice(b"NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x3ftb");
}

/// `numpy.core.multiarray._reconstruct(ndarray, (0,), b'b')` followed by BUILD(state).
fn ndarray_head(out: &mut Vec<u8>) {
    out.extend_from_slice(
        b"cnumpy.core.multiarray\n_reconstruct\ncnumpy\nndarray\nK\x00\x85C\x01b\x87R",
    );
}

/// The bytes `np.save("auto_lang_ann.npy", ann)` writes for CALVIN's annotation dict.
fn lang_ann_npy(ann: &[(&str, &str, usize, usize)]) -> Vec<u8> {
    let mut p = vec![0x80, 3];
    ndarray_head(&mut p);
    p.extend_from_slice(b"(K\x01)");
    dtype(&mut p, "O8");
    p.extend_from_slice(&[0x89, b']']);
    // {'language': {'ann': [...], 'task': [...], 'emb': ndarray}, 'info': {'episodes': [], 'indx': [...]}}
    p.extend_from_slice(b"}(");
    s(&mut p, "language");
    p.extend_from_slice(b"}(");
    s(&mut p, "ann");
    p.extend_from_slice(b"](");
    ann.iter().for_each(|a| s(&mut p, a.0));
    p.push(b'e');
    s(&mut p, "task");
    p.extend_from_slice(b"](");
    ann.iter().for_each(|a| s(&mut p, a.1));
    p.push(b'e');
    s(&mut p, "emb");
    ndarray_head(&mut p);
    p.extend_from_slice(b"(K\x01");
    p.extend_from_slice(&[b'K', ann.len() as u8, b'K', 1, b'K', 2, 0x87]);
    dtype(&mut p, "f4");
    p.extend_from_slice(&[0x89, b'C', (ann.len() * 8) as u8]);
    p.extend(std::iter::repeat_n(0u8, ann.len() * 8));
    p.extend_from_slice(b"tbu");
    s(&mut p, "info");
    p.extend_from_slice(b"}(");
    s(&mut p, "episodes");
    p.push(b']');
    s(&mut p, "indx");
    p.extend_from_slice(b"](");
    for (k, a) in ann.iter().enumerate() {
        if k == 0 {
            // A numpy int64 scalar, as CALVIN's index pairs sometimes are.
            p.extend_from_slice(b"cnumpy.core.multiarray\nscalar\n");
            dtype(&mut p, "i8");
            p.push(b'C');
            p.push(8);
            p.extend_from_slice(&(a.2 as i64).to_le_bytes());
            p.extend_from_slice(&[0x86, b'R']);
        } else {
            p.extend_from_slice(&[b'K', a.2 as u8]);
        }
        p.extend_from_slice(&[b'K', a.3 as u8, 0x86]);
    }
    p.extend_from_slice(b"euu");
    p.extend_from_slice(b"atb.");
    to_bytes("|O", &[], &p)
}

fn build_calvin(dir: &Path) {
    for i in 0..12 {
        write_frame(dir, i);
    }
    std::fs::write(
        dir.join("ep_start_end_ids.npy"),
        to_bytes(
            "<i8",
            &[2, 2],
            &[0i64, 5, 6, 11]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect::<Vec<u8>>(),
        ),
    )
    .unwrap();
    std::fs::create_dir_all(dir.join("lang_annotations")).unwrap();
    let ann = [
        ("open the drawer", "open_drawer", 1, 4),
        ("push the switch upwards", "turn_on_lightbulb", 7, 11),
    ];
    std::fs::write(
        dir.join("lang_annotations/auto_lang_ann.npy"),
        lang_ann_npy(&ann),
    )
    .unwrap();
}

#[test]
fn a_calvin_directory_imports_with_annotations_and_play() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("training");
    std::fs::create_dir_all(&src).unwrap();
    build_calvin(&src);
    let ann = read_annotations(&src.join("lang_annotations/auto_lang_ann.npy")).unwrap();
    assert_eq!(ann.len(), 2);
    assert_eq!(
        (
            ann[0].start,
            ann[0].end,
            ann[0].instruction.as_str(),
            ann[0].task.as_str()
        ),
        (1, 4, "open the drawer", "open_drawer")
    );
    assert_eq!((ann[1].start, ann[1].end), (7, 11));

    let out = tmp.path().join("calvin_ds");
    let summary = import(&src, &out, &CalvinOptions::default(), &|_, _| {}).unwrap();
    assert_eq!((summary.annotated, summary.play), (2, 2));
    let ds = LeRobotDataset::open(&out).unwrap();
    assert_eq!(ds.num_episodes(), 4);
    assert_eq!(ds.num_frames(), 4 + 5 + 6 + 6);
    let e0 = ds.read_episode(0).unwrap();
    assert_eq!(e0.instruction, "open the drawer");
    assert_eq!(e0.meta.sim_task, "open_drawer");
    assert_eq!(e0.len(), 4);
    // Frame 1's robot_obs and rel_actions, exactly.
    assert_eq!(
        e0.columns["observation.state"].row(0),
        (0..15)
            .map(|k| (1.0 + k as f64 * 0.1) as f32)
            .collect::<Vec<_>>()
    );
    assert_eq!(
        e0.columns["action"].row(3),
        (0..7)
            .map(|k| (-4.0 * 0.01 + k as f64) as f32)
            .collect::<Vec<_>>()
    );
    assert_eq!(e0.columns["observation.environment_state"].dim(), 24);
    let img = &e0.images["observation.images.static"][0];
    assert_eq!((img.width, img.height), (20, 20));
    assert_eq!(img.data[0], 13, "frame 1's first pixel");
    assert_eq!(e0.images["observation.images.gripper"][0].width, 8);
    let play = ds.read_episode(2).unwrap();
    assert_eq!(
        (play.instruction.as_str(), play.meta.source, play.len()),
        ("", Source::Play, 6)
    );
}

#[test]
fn a_missing_frame_or_annotation_file_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("training");
    std::fs::create_dir_all(&src).unwrap();
    let err = import(
        &src,
        &tmp.path().join("o"),
        &CalvinOptions::default(),
        &|_, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("auto_lang_ann.npy"), "{err}");
    build_calvin(&src);
    std::fs::remove_file(src.join("episode_0000003.npz")).unwrap();
    let err = import(
        &src,
        &tmp.path().join("o"),
        &CalvinOptions::default(),
        &|_, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("episode_0000003.npz"), "{err}");
    assert!(
        !tmp.path().join("o").exists(),
        "a failed import leaves no dataset"
    );
}

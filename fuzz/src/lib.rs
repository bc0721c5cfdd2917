//! What the fuzz targets share: each target's body as a plain function, so that the crashing
//! inputs kept under `regressions/` replay through exactly the code the fuzzer ran
//! (`cargo test` in this crate, and `crates/reinbot/tests/fuzz_regressions.rs` in CI).

use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Runs one target body under libFuzzer, letting the library catch panics it means to catch.
///
/// libfuzzer-sys's panic hook aborts on every panic, even one that reinbot-data catches and
/// turns into an error (a panic inside the `parquet` crate on a malformed file). This hook only
/// keeps the message and a backtrace; a panic that escapes the body is printed with them and
/// aborts, so libFuzzer still records the input as a crash.
pub fn run(body: fn(&[u8]), data: &[u8]) {
    use std::cell::RefCell;
    thread_local! {
        static LAST_PANIC: RefCell<String> = const { RefCell::new(String::new()) };
    }
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        std::panic::set_hook(Box::new(|info| {
            let trace = std::backtrace::Backtrace::force_capture();
            LAST_PANIC.with(|p| *p.borrow_mut() = format!("{info}\n{trace}"));
        }))
    });
    if std::panic::catch_unwind(|| body(data)).is_err() {
        LAST_PANIC.with(|p| eprintln!("panic escaped the target: {}", p.borrow()));
        std::process::abort();
    }
}

/// `.npy` bytes: the array reader and, for object arrays, CALVIN's annotation reader on top.
pub fn npy(data: &[u8]) {
    let _ = reinbot_data::npy::parse(data, "fuzz.npy");
    let _ = reinbot_data::calvin::parse_annotations(data, Path::new("auto_lang_ann.npy"));
}

/// `.npz` bytes: a zip of `.npy` members, read as CALVIN's frame files are.
pub fn npz(data: &[u8]) {
    let _ =
        reinbot_data::npy::parse_npz(Cursor::new(data), "fuzz.npz", &["rgb_static", "robot_obs"]);
}

/// A pickle stream, as CALVIN's object arrays carry it.
pub fn pickle(data: &[u8]) {
    let _ = reinbot_data::pickle::load(data);
}

/// The LeRobot v3 files a dataset is read from; the first input byte picks which one the rest
/// of the input replaces in a real dataset written by lerobot itself.
pub const LEROBOT_FILES: [&str; 5] = [
    "meta/info.json",
    "meta/stats.json",
    "meta/tasks.parquet",
    "meta/episodes/chunk-000/file-000.parquet",
    "data/chunk-000/file-000.parquet",
];

/// The repository root: this file is compiled from `fuzz/` and from `crates/reinbot/tests/`.
fn repo_root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .find(|d| d.join("crates/reinbot-data").is_dir())
        .expect("inside the reinbot repository")
}

fn lerobot_fixture() -> PathBuf {
    repo_root().join("crates/reinbot-data/tests/data/lerobot_v3_images")
}

/// A folder of files made once per process, their original bytes kept in memory: each input
/// replaces one file, and the original is written back after it.
struct Scratch {
    dir: PathBuf,
    originals: Vec<(&'static str, Vec<u8>)>,
}

impl Scratch {
    fn new(dir: PathBuf, files: &[&'static str]) -> Self {
        let originals = files
            .iter()
            .map(|f| (*f, std::fs::read(dir.join(f)).expect("scratch file")))
            .collect();
        Self { dir, originals }
    }

    /// Runs `read` on the folder with `file` holding `content`.
    fn with_replaced(&self, file: &str, content: &[u8], read: impl FnOnce(&Path)) {
        let (_, original) = self
            .originals
            .iter()
            .find(|(f, _)| *f == file)
            .expect("a scratch file");
        std::fs::write(self.dir.join(file), content).expect("temp file");
        read(&self.dir);
        std::fs::write(self.dir.join(file), original).expect("temp file");
    }
}

/// A private copy of the fixture dataset, made once per process.
fn lerobot_copy() -> &'static Scratch {
    static DIR: OnceLock<Scratch> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("reinbot-fuzz-lerobot-{}", std::process::id()));
        for f in LEROBOT_FILES {
            let to = dir.join(f);
            std::fs::create_dir_all(to.parent().expect("file in a folder")).expect("temp folder");
            std::fs::copy(lerobot_fixture().join(f), &to).expect("fixture file");
        }
        Scratch::new(dir, &LEROBOT_FILES)
    })
}

/// Opens the dataset with one file replaced and reads everything a training run reads.
pub fn lerobot(data: &[u8]) {
    let Some((&pick, content)) = data.split_first() else {
        return;
    };
    let file = LEROBOT_FILES[pick as usize % LEROBOT_FILES.len()];
    lerobot_copy().with_replaced(file, content, |dir| {
        if let Ok(ds) = reinbot_data::lerobot::LeRobotDataset::open(dir) {
            let _ = ds.success_flags();
            for (key, _) in ds.features() {
                let _ = ds.stats(key);
            }
            for i in 0..ds.num_episodes() {
                let _ = ds.episode_meta(i);
                let _ = ds.read_episode(i);
            }
        }
    });
}

/// The model the request target serves: the tiny preset with two 16 × 16 cameras.
pub fn fuzz_model() -> &'static reinbot_model::ModelConfig {
    static CFG: OnceLock<reinbot_model::ModelConfig> = OnceLock::new();
    CFG.get_or_init(|| {
        let mut cfg = reinbot_model::ModelConfig::for_preset(reinbot_model::Preset::Tiny);
        for c in &mut cfg.cameras {
            c.size = [16, 16];
        }
        cfg
    })
}

/// A request as a robot sends it, decoded by the server's own function.
pub fn request(data: &[u8]) {
    let cfg = fuzz_model();
    let _ = reinbot_serve::request::decode_request(data, &reinbot_serve::default_keys(cfg), cfg);
}

/// Config text; the first byte picks the kind: a collection recipe, a training run (and the
/// model it resolves to) or a checkpoint's `config.json`.
pub fn config(data: &[u8]) {
    let Some((&pick, content)) = data.split_first() else {
        return;
    };
    let text = String::from_utf8_lossy(content);
    match pick % 3 {
        0 => {
            let _ = reinbot_data::collect::Recipe::from_toml_str(&text, "recipe.toml");
        }
        1 => {
            if let Ok(cfg) = reinbot_train::TrainConfig::from_toml_str(&text, "train.toml") {
                let _ = cfg.resolved_model();
            }
        }
        _ => {
            let _ = reinbot_model::checkpoint::parse_config(&text, Path::new("config.json"));
        }
    }
}

/// A checkpoint directory: the input is `model.safetensors` beside the tiny model's
/// `config.json` (first byte even), or `config.json` beside a matching checkpoint (odd).
pub fn checkpoint(data: &[u8]) {
    let Some((&pick, content)) = data.split_first() else {
        return;
    };
    let file = if pick % 2 == 0 {
        "model.safetensors"
    } else {
        "config.json"
    };
    checkpoint_copy().with_replaced(file, content, |dir| {
        let _ = reinbot_model::checkpoint::load(dir, &burn::prelude::Device::flex());
    });
}

/// The checkpoint target's model: a few thousand parameters (`fuzz/model_config.json`), so
/// that its `model.safetensors` is small enough to mutate.
pub const CHECKPOINT_MODEL: &str = include_str!("../model_config.json");

/// A checkpoint of [`CHECKPOINT_MODEL`] saved by reinbot itself, made once per process. With
/// `REINBOT_FUZZ_WRITE_SEED=DIR` its weights are also written to `DIR/weights` as a seed
/// (`fuzz/run.sh` does this).
fn checkpoint_copy() -> &'static Scratch {
    static DIR: OnceLock<Scratch> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("reinbot-fuzz-ckpt-{}", std::process::id()));
        let cfg = reinbot_model::checkpoint::parse_config(
            CHECKPOINT_MODEL,
            Path::new("model_config.json"),
        )
        .expect("fuzz/model_config.json is a valid model");
        let net = cfg
            .init(&burn::prelude::Device::flex())
            .expect("fuzz model");
        reinbot_model::checkpoint::save(&net, &serde_json::Value::Null, &[], &dir)
            .expect("save checkpoint");
        if let Some(seeds) = std::env::var_os("REINBOT_FUZZ_WRITE_SEED") {
            let mut seed = vec![0u8];
            seed.extend(std::fs::read(dir.join("model.safetensors")).expect("weights"));
            std::fs::write(Path::new(&seeds).join("weights"), seed).expect("seed");
        }
        Scratch::new(dir, &["model.safetensors", "config.json"])
    })
}

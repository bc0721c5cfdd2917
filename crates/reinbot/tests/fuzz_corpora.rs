//! Every fuzz target's seeds and every input a fuzzer once crashed on (`fuzz/regressions/`),
//! replayed through the targets' own bodies (`fuzz/src/lib.rs`, compiled here with the stable
//! toolchain): a reader that panics, or a target that stops compiling, fails the suite.

#[path = "../../../fuzz/src/lib.rs"]
#[allow(dead_code)] // `run` is libFuzzer's entry; this replay calls the bodies directly.
mod fuzz;

use std::path::Path;

type Target = fn(&[u8]);

const TARGETS: [(&str, Target); 7] = [
    ("npy", fuzz::npy),
    ("npz", fuzz::npz),
    ("pickle", fuzz::pickle),
    ("lerobot", fuzz::lerobot),
    ("request", fuzz::request),
    ("config", fuzz::config),
    ("checkpoint", fuzz::checkpoint),
];

fn inputs(kind: &str, target: &str) -> Vec<(String, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz")
        .join(kind)
        .join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut out: Vec<(String, Vec<u8>)> = entries
        .map(|e| {
            let path = e.unwrap().path();
            (path.display().to_string(), std::fs::read(&path).unwrap())
        })
        .collect();
    out.sort();
    out
}

#[test]
fn every_seed_and_every_former_crash_is_read_without_a_panic() {
    let mut seeds = 0;
    for (target, run) in TARGETS {
        let s = inputs("seeds", target);
        assert!(!s.is_empty(), "fuzz/seeds/{target} has no seeds");
        seeds += s.len();
        for (name, bytes) in s.iter().chain(&inputs("regressions", target)) {
            // A panic here names the input; the test harness reports it.
            eprintln!("{target}: {name}");
            run(bytes);
        }
    }
    assert!(seeds >= TARGETS.len());
}

#[test]
fn the_seeds_are_valid_inputs_so_the_fuzzer_starts_deep() {
    // A seed that the reader rejects would start the fuzzer at the first error check.
    for (name, bytes) in inputs("seeds", "npy") {
        reinbot_data::npy::parse(&bytes, &name).unwrap();
    }
    for (name, bytes) in inputs("seeds", "pickle") {
        reinbot_data::pickle::load(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    for (name, bytes) in inputs("seeds", "npz") {
        reinbot_data::npy::parse_npz(
            std::io::Cursor::new(bytes),
            &name,
            &["rgb_static", "robot_obs"],
        )
        .unwrap();
    }
    let cfg = fuzz::fuzz_model();
    let keys = reinbot_serve::default_keys(cfg);
    for (name, bytes) in inputs("seeds", "request") {
        reinbot_serve::request::decode_request(&bytes, &keys, cfg)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    for (name, bytes) in inputs("seeds", "config") {
        let text = std::str::from_utf8(&bytes[1..]).unwrap();
        let ok = match bytes[0] % 3 {
            0 => reinbot_data::collect::Recipe::from_toml_str(text, &name)
                .map(|_| ())
                .map_err(|e| e.to_string()),
            1 => reinbot_train::TrainConfig::from_toml_str(text, &name)
                .map_err(|e| e.to_string())
                .and_then(|c| c.resolved_model().map(|_| ()).map_err(|e| e.to_string())),
            _ => reinbot_model::checkpoint::parse_config(text, Path::new(&name))
                .map(|_| ())
                .map_err(|e| e.to_string()),
        };
        ok.unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

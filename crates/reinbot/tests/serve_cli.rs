//! `reinbot serve` with the real openpi client from PyPI (`openpi-client`, installed into
//! target/openpi-venv on first use), then a clean stop on SIGINT.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;

use burn::prelude::*;
use reinbot_model::{ModelConfig, checkpoint};

fn openpi_python() -> PathBuf {
    // openpi-client 0.1.2 imports typing_extensions without declaring it.
    common::python_venv(
        "openpi-venv",
        &["openpi-client==0.1.2", "typing_extensions"],
    )
}

fn tiny_checkpoint(dir: &Path) {
    let model = ModelConfig::for_preset(reinbot_model::Preset::Tiny);
    let device = Device::flex();
    let net = model.init(&device).unwrap();
    let processor = model.identity_processor();
    checkpoint::save(&net, &serde_json::to_value(&processor).unwrap(), &[], dir).unwrap();
}

#[test]
fn the_real_openpi_client_gets_actions_and_sigint_stops_the_server() {
    let tmp = tempfile::tempdir().unwrap();
    let model = tmp.path().join("model");
    tiny_checkpoint(&model);
    let (mut server, port, mut lines) = common::serve(&model);
    let script = common::repo().join("clients/openpi_check.py");
    let out = Command::new(openpi_python())
        .arg(script)
        .args(["--port", &port, "--requests", "3"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["shapes"], serde_json::json!([[3, 5], [3, 5], [3, 5]]));
    assert_eq!(v["metadata"]["policy"], "reinbot");
    // SIGINT: the server stops accepting and exits cleanly.
    let ok = Command::new("kill")
        .args(["-INT", &server.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let status = server.wait().unwrap();
    assert!(status.success(), "exit status {status}");
    assert!(lines.any(|l| l.is_ok_and(|l| l.contains("stopped"))));
}

#[test]
fn a_checkpoint_without_an_embodiment_is_refused_with_what_to_do() {
    let tmp = tempfile::tempdir().unwrap();
    let model = tmp.path().join("model");
    tiny_checkpoint(&model);
    let path = model.join(checkpoint::PROCESSOR);
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("embodiment").unwrap();
    std::fs::write(&path, v.to_string()).unwrap();
    let out = common::reinbot(&[
        "serve",
        "--checkpoint",
        model.to_str().unwrap(),
        "--port",
        "0",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("processor.json") && err.contains("no `embodiment`"),
        "{err}"
    );
}

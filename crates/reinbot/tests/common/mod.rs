//! Helpers the CLI tests share: the `reinbot` binary, Python environments from PyPI and a
//! `reinbot serve` child.
// Each test binary uses some of these helpers.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Lines};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, Command, Output, Stdio};

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `target/NAME/bin/python`, creating the virtual environment and running `pip install
/// PIP_ARGS` into it on first use. Tests of one binary run on several threads: one installs
/// while the others wait, and a marker written after pip succeeds tells a finished
/// environment from one that an interrupted run left half-made.
pub fn python_venv(name: &str, pip_args: &[&str]) -> PathBuf {
    venv_of(Command::new("python3"), name, pip_args)
}

/// [`python_venv`] on Python 3.12 (pyenv's 3.12.1), for packages that need it (lerobot 0.6).
pub fn python312_venv(name: &str, pip_args: &[&str]) -> PathBuf {
    let mut python = Command::new("python3.12");
    python.env("PYENV_VERSION", "3.12.1");
    venv_of(python, name, pip_args)
}

fn venv_of(mut interpreter: Command, name: &str, pip_args: &[&str]) -> PathBuf {
    static INSTALLING: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one_at_a_time = INSTALLING.lock().unwrap_or_else(|e| e.into_inner());
    let venv = repo().join("target").join(name);
    let python = venv.join("bin/python");
    let done = venv.join(".installed");
    if !done.exists() {
        let _ = std::fs::remove_dir_all(&venv);
        let ok = interpreter
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .expect("a Python interpreter")
            .success();
        assert!(ok, "python3 -m venv {} failed", venv.display());
        let ok = Command::new(venv.join("bin/pip"))
            .args(["install", "--quiet"])
            .args(pip_args)
            .current_dir(repo())
            .status()
            .expect("pip")
            .success();
        assert!(ok, "pip install {pip_args:?} failed");
        std::fs::write(&done, pip_args.join(" ")).expect("venv marker");
    }
    python
}

/// Starts `reinbot serve --checkpoint MODEL` on a free loopback port: the child, the port and
/// the rest of its stderr.
pub fn serve(model: &Path) -> (Child, String, Lines<BufReader<ChildStderr>>) {
    let mut server = Command::new(env!("CARGO_BIN_EXE_reinbot"))
        .args(["serve", "--checkpoint"])
        .arg(model)
        .args(["--host", "127.0.0.1", "--port", "0"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(server.stderr.take().unwrap()).lines();
    let banner = lines.next().unwrap().unwrap();
    let port = banner
        .split("ws://127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .expect(&banner)
        .to_string();
    (server, port, lines)
}

/// Runs the `reinbot` binary under test with `args`.
pub fn reinbot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_reinbot"))
        .args(args)
        .output()
        .unwrap()
}

/// Whether a system program the test needs is there; outside CI a test skips without it, on
/// CI (which installs it, `.ci/run`) its absence is a failure.
pub fn have_or_skip(what: &str, there: bool) -> bool {
    if !there {
        assert!(std::env::var_os("CI").is_none(), "{what} is missing on CI");
        eprintln!("skipping: {what} is not installed (.ci/run says how to install it)");
    }
    there
}

/// What a command printed: its stdout, then its stderr.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `o`, after asserting that `what` succeeded (its stdout and stderr shown if not).
pub fn ok(o: Output, what: &str) -> Output {
    assert!(
        o.status.success(),
        "{what} failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

//! The Python programs that benchmarks race against (`bench/torch_twin`, `bench/reward_reference`):
//! run one with its arguments and read the JSON report it prints.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, bail};
use serde::de::DeserializeOwned;

/// A Python peer: which flag asked for it, what it is called in errors, the flag that points at
/// its script, and the script that makes its interpreter.
pub struct Peer<'a> {
    pub flag: &'a str,
    pub name: &'a str,
    pub script_flag: &'a str,
    pub setup: &'a str,
}

impl Peer<'_> {
    /// Runs `python script args…` and parses its standard output as `T`.
    pub fn run<T: DeserializeOwned>(
        &self,
        python: &Path,
        script: &Path,
        args: &[String],
    ) -> Result<T> {
        if !script.exists() {
            bail!(
                "{}: no {} at {} (run from the repository root or pass {})",
                self.flag,
                self.name,
                script.display(),
                self.script_flag
            );
        }
        let out = Command::new(python)
            .arg(script)
            .args(args)
            .output()
            .with_context(|| {
                format!(
                    "{}: could not run {} (make it with {} or pass --python)",
                    self.flag,
                    python.display(),
                    self.setup
                )
            })?;
        if !out.status.success() {
            bail!(
                "the {} failed ({}): {}",
                self.name,
                out.status,
                String::from_utf8_lossy(&out.stderr)
            );
        }
        serde_json::from_slice(&out.stdout).with_context(|| {
            format!(
                "the {}'s output is not the JSON report it should print",
                self.name
            )
        })
    }
}

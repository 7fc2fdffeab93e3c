//! What the tests that run a Python host share: the venv's interpreter and running a script of
//! this folder. A missing venv fails the test with the command that makes it, never skips it.
#![allow(dead_code, clippy::unwrap_used)] // each test binary uses part of it

use std::path::PathBuf;

pub mod fuzz;

/// The venv's python (or `PIDA_PYTHON`).
pub fn python() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let py = std::env::var_os("PIDA_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join(".venv/bin/python"));
    assert!(
        py.is_file(),
        "{} not found: run `bash scripts/setup.sh` (it creates the venv with fmpy and libcosimpy)",
        py.display()
    );
    py
}

/// Runs `tests/<script>` with `args`; its stdout and stderr, after asserting it succeeded.
pub fn run_script(script: &str, args: &[&std::path::Path]) -> String {
    let out = std::process::Command::new(python())
        .arg(
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("tests")
                .join(script),
        )
        .args(args)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{script} failed:\n{text}");
    text
}

//! One build for both README commands: `scripts/paper.sh` (`cargo build` of the binary and the FMU)
//! and `scripts/test.sh` (`cargo test --workspace`) must resolve every dependency with the same
//! features, or the second command rebuilds zenoh and most of the workspace after the first (it did:
//! 10 min 53 s on a fresh clone, because the tests' dev-dependencies turned on features of zerocopy
//! and regex that the binary's build did not; `workspace-hack` pins them).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::collections::BTreeSet;
use std::process::Command;

/// Every (package, features) the dependency resolution of `args` builds for the target (host-only
/// build dependencies resolve on their own in both and are left out by `--target`-less trees
/// merging them; a line is a package and its features).
fn resolved(args: &[&str]) -> BTreeSet<String> {
    let out = Command::new(env!("CARGO"))
        .current_dir(support::root())
        .args([
            "tree",
            "--offline",
            "--locked",
            "--prefix",
            "none",
            "-f",
            "{p} [{f}]",
        ])
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cargo tree {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| l.trim().trim_end_matches(" (*)").to_owned())
        .filter(|l| !l.is_empty())
        .collect()
}

#[test]
fn the_main_job_builds_nothing_the_tests_did_not() {
    let script = std::fs::read_to_string(support::root().join("scripts/paper.sh")).unwrap();
    let build = script
        .lines()
        .find(|l| l.trim_start().starts_with("cargo build"))
        .expect("scripts/paper.sh has a `cargo build` line");
    // The packages the main job builds, as its script names them.
    let words: Vec<&str> = build.split_whitespace().collect();
    let mut packages = Vec::new();
    for pair in words.windows(2) {
        if pair[0] == "-p" {
            packages.push(pair[1]);
        }
    }
    assert!(!packages.is_empty(), "no -p in `{build}`");
    let mut args = vec!["-e", "normal,build"];
    for p in &packages {
        args.extend(["-p", p]);
    }
    let main_job = resolved(&args);
    let tests = resolved(&["--workspace", "-e", "normal,build,dev"]);
    let missing: Vec<&String> = main_job.difference(&tests).collect();
    assert!(
        missing.is_empty(),
        "`{build}` resolves these differently from `cargo test --workspace` (add the features to workspace-hack): {missing:#?}"
    );
}

//! ARCHITECTURE.md's dependency diagram is the workspace's: each line's crate depends, among the
//! workspace's crates, on exactly the ones it names (normal and build dependencies, as `cargo
//! metadata` reports them), and every crate has its line.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Every workspace crate and its direct workspace dependencies, from `cargo metadata`.
fn actual() -> BTreeMap<String, BTreeSet<String>> {
    let out = Command::new(env!("CARGO"))
        .current_dir(support::root())
        .args(["metadata", "--offline", "--format-version", "1", "--no-deps"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let packages = m["packages"].as_array().unwrap();
    let names: BTreeSet<String> = packages
        .iter()
        .map(|p| p["name"].as_str().unwrap().to_owned())
        .collect();
    packages
        .iter()
        .map(|p| {
            let deps = p["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                // `kind` is null for normal dependencies, "build" or "dev" otherwise.
                .filter(|d| d["kind"].is_null() || d["kind"] == "build")
                .filter_map(|d| d["name"].as_str())
                .filter(|n| names.contains(*n))
                .map(str::to_owned)
                .collect();
            (p["name"].as_str().unwrap().to_owned(), deps)
        })
        .collect()
}

/// The diagram: the code block under "## Dependency rule", one `crate ──> deps (notes)` per line.
fn documented(names: &BTreeSet<String>) -> BTreeMap<String, BTreeSet<String>> {
    let text = std::fs::read_to_string(support::root().join("ARCHITECTURE.md")).unwrap();
    let section = text
        .split("## Dependency rule")
        .nth(1)
        .expect("ARCHITECTURE.md has a `## Dependency rule` section");
    let block = section.split("```").nth(1).expect("the section has a code block");
    let mut graph = BTreeMap::new();
    for line in block.lines().filter(|l| !l.trim().is_empty()) {
        // What is in parentheses is prose (external crates, reasons).
        let mut bare = String::new();
        let mut depth = 0;
        for c in line.chars() {
            match c {
                '(' => depth += 1,
                ')' => depth -= 1,
                c if depth == 0 => bare.push(c),
                _ => {}
            }
        }
        let (lhs, rhs) = bare.split_once("──>").unwrap_or((&bare, ""));
        let krate = lhs.trim().to_owned();
        assert!(
            names.contains(&krate),
            "ARCHITECTURE.md names `{krate}`, not a crate of the workspace"
        );
        let deps: BTreeSet<String> = rhs
            .split(',')
            .map(|d| d.trim().to_owned())
            .filter(|d| !d.is_empty())
            .collect();
        for d in &deps {
            assert!(
                names.contains(d),
                "`{krate} ──> {d}`: `{d}` is not a crate of the workspace"
            );
        }
        assert!(
            graph.insert(krate.clone(), deps).is_none(),
            "`{krate}` has two lines"
        );
    }
    graph
}

#[test]
fn the_dependency_diagram_is_the_workspace_s() {
    let actual = actual();
    let names: BTreeSet<String> = actual.keys().cloned().collect();
    let documented = documented(&names);
    for (krate, deps) in &actual {
        let Some(said) = documented.get(krate) else {
            panic!("ARCHITECTURE.md's diagram has no line for `{krate}` (it depends on {deps:?})");
        };
        assert_eq!(
            said, deps,
            "`{krate}`: the diagram says {said:?}, Cargo.toml says {deps:?}"
        );
    }
}

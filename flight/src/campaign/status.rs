//! What a results folder holds of its plan: done, failed (and why), corrupt, missing.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::run::{Manifest, failure_path, read_result, result_path};
use crate::{Context, Result};

/// A results folder against its plan.
#[derive(Debug, Clone)]
pub struct Status {
    /// The plan.
    pub manifest: Manifest,
    /// Runs with a valid result.
    pub done: usize,
    /// Runs that could not be flown: (id, the reason written down).
    pub failed: Vec<(String, String)>,
    /// Result files refused: (file, why).
    pub corrupt: Vec<(PathBuf, String)>,
    /// Runs with neither a result nor a failure, in plan order.
    pub missing: Vec<String>,
    /// Files under `runs/` that are no run of the plan (another campaign's, or stray).
    pub foreign: Vec<PathBuf>,
}

impl Status {
    /// Every run has a valid result.
    pub fn complete(&self) -> bool {
        self.done == self.manifest.runs.len()
    }
}

/// Reads `dir` against its `campaign.json`.
pub fn status(dir: &Path) -> Result<Status> {
    let manifest = Manifest::read(dir)?;
    let (mut done, mut failed, mut corrupt, mut missing) = (0, Vec::new(), Vec::new(), Vec::new());
    for id in &manifest.runs {
        let p = result_path(dir, id);
        if p.exists() {
            match read_result(&p) {
                Ok(_) => done += 1,
                Err(e) => corrupt.push((p, format!("{e:#}"))),
            }
            continue;
        }
        let f = failure_path(dir, id);
        if f.exists() {
            let why = std::fs::read_to_string(&f)
                .map(|t| t.lines().next().unwrap_or_default().chars().take(500).collect())
                .unwrap_or_else(|e| format!("unreadable: {e}"));
            failed.push((id.clone(), why));
        } else {
            missing.push(id.clone());
        }
    }
    let known: BTreeSet<&str> = manifest.runs.iter().map(String::as_str).collect();
    let mut foreign = Vec::new();
    let runs = dir.join("runs");
    if runs.is_dir() {
        for entry in std::fs::read_dir(&runs).with_context(|| format!("reading {}", runs.display()))? {
            let path = entry?.path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            let id = name
                .strip_suffix(".json")
                .or_else(|| name.strip_suffix(".failed"))
                .unwrap_or(name);
            // A temporary file of a run in flight (or of a killed one) is not foreign.
            if !known.contains(id) && !name.contains(".tmp-") {
                foreign.push(path);
            }
        }
    }
    foreign.sort();
    Ok(Status {
        manifest,
        done,
        failed,
        corrupt,
        missing,
        foreign,
    })
}

//! Running a shard of a plan: each run flown in process, its result written to
//! `<out>/runs/<id>.json` through a temporary name, so a killed shard loses at most the runs it
//! had in flight, and `resume` skips the runs whose valid result is there.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::plan::{Plan, Run};
use crate::{Context, Result};

/// What one run's result file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunResult {
    /// Format version.
    pub v: u32,
    /// The campaign's name.
    pub campaign: String,
    /// The run's id.
    pub id: String,
    /// Scenario name.
    pub scenario: String,
    /// Controller name.
    pub controller: String,
    /// Estimator name.
    pub estimator: String,
    /// Seed.
    pub seed: u64,
    /// Relative perturbation of each perturbed parameter.
    pub perturbation: std::collections::BTreeMap<String, f64>,
    /// `completed`, or why the flight stopped.
    pub outcome: String,
    /// Position RMSE, m (trajectory references only).
    pub position_rmse: Option<f64>,
    /// Largest position error, m.
    pub position_max_error: Option<f64>,
    /// The estimator's NEES over the flight, when it states σ.
    pub estimator_nees: Option<f64>,
}

/// The result format's version.
pub const VERSION: u32 = 1;

/// Which runs of a plan a shard takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 0..count.
    pub index: usize,
    /// Shards in all.
    pub count: usize,
}

impl Shard {
    /// `I/N`.
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("--shard {s}: I/N, e.g. 0/4"))?;
        let (index, count) = (i.parse::<usize>(), n.parse::<usize>());
        match (index, count) {
            (Ok(index), Ok(count)) if count > 0 && index < count => Ok(Self { index, count }),
            _ => Err(format!("--shard {s}: I/N with 0 <= I < N")),
        }
    }
}

fn result_path(out: &Path, id: &str) -> PathBuf {
    out.join("runs").join(format!("{id}.json"))
}

/// Reads a result file: refused (naming it) unless it is a result of this format whose id is its
/// file's name.
pub fn read_result(path: &Path) -> Result<RunResult> {
    let len = std::fs::metadata(path)
        .with_context(|| format!("reading {}", path.display()))?
        .len();
    crate::ensure!(len <= 1 << 20, "{}: {len} bytes is no run result", path.display());
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let r: RunResult =
        serde_json::from_str(&text).with_context(|| format!("{}: not a run result", path.display()))?;
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
    crate::ensure!(
        r.v == VERSION && r.id == stem,
        "{}: a result of version {} for run {}, not of this file's run",
        path.display(),
        r.v,
        r.id
    );
    Ok(r)
}

/// Flies one run.
pub fn fly_run(campaign: &str, run: &Run) -> Result<RunResult> {
    let mut episode = sim::Episode::flying(&run.scenario, &run.gains, run.seed, run.estimator)?;
    let mut samples = Vec::with_capacity(run.scenario.steps() as usize + 1);
    let outcome = episode.run(|s| samples.push(*s));
    let m = sim::report::metrics(&run.scenario, run.gains.kind().name(), run.seed, &samples);
    Ok(RunResult {
        v: VERSION,
        campaign: campaign.to_owned(),
        id: run.id.clone(),
        scenario: run.scenario.name.clone(),
        controller: run.gains.kind().name().to_owned(),
        estimator: run.estimator.name().to_owned(),
        seed: run.seed,
        perturbation: run.perturbation.clone(),
        outcome: match outcome {
            sim::Outcome::Completed => "completed".to_owned(),
            other => format!("{other:?}"),
        },
        position_rmse: m.position_rmse,
        position_max_error: m.position_max_error,
        estimator_nees: m.estimator_nees,
    })
}

/// Runs the shard's runs (the first `limit` of the plan only, when given) across `threads`
/// threads; with `resume`, a run whose valid result is there is skipped. Returns (flown, skipped).
pub fn run_shard(
    plan: &Plan,
    shard: Shard,
    limit: Option<usize>,
    resume: bool,
    threads: usize,
    out: &Path,
) -> Result<(usize, usize)> {
    use rayon::prelude::*;
    let runs_dir = out.join("runs");
    std::fs::create_dir_all(&runs_dir).with_context(|| format!("creating {}", runs_dir.display()))?;
    let mine: Vec<&Run> = plan
        .runs
        .iter()
        .take(limit.unwrap_or(usize::MAX))
        .enumerate()
        .filter(|(i, _)| i % shard.count == shard.index)
        .map(|(_, r)| r)
        .collect();
    let todo: Vec<&Run> = mine
        .iter()
        .copied()
        .filter(|r| !(resume && read_result(&result_path(out, &r.id)).is_ok()))
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| crate::Error::msg(e.to_string()))?;
    pool.install(|| {
        todo.par_iter().try_for_each(|r| -> Result<()> {
            let result = fly_run(&plan.name, r)?;
            crate::write_atomic(&result_path(out, &r.id), serde_json::to_vec_pretty(&result)?)
        })
    })?;
    Ok((todo.len(), mine.len() - todo.len()))
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = r#"
name = "t"
duration = 0.5
scenarios = ["step"]
controllers = ["pida", "cascade"]
estimators = ["none"]
seeds = { first = 1, count = 3 }
[perturb]
mass = { uniform = [-0.05, 0.05] }
"#;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pida-campaign-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn shards_write_the_runs_of_one_run_and_resume_skips_the_done() {
        let plan = Plan::from_toml_str(FILE, "t.toml").unwrap();
        let (one, three) = (tmp("one"), tmp("three"));
        assert_eq!(
            run_shard(&plan, Shard::parse("0/1").unwrap(), None, false, 2, &one).unwrap(),
            (6, 0)
        );
        for i in 0..3 {
            let s = Shard::parse(&format!("{i}/3")).unwrap();
            assert_eq!(run_shard(&plan, s, None, false, 1, &three).unwrap(), (2, 0));
        }
        for r in &plan.runs {
            let a = std::fs::read(result_path(&one, &r.id)).unwrap();
            let b = std::fs::read(result_path(&three, &r.id)).unwrap();
            assert_eq!(a, b, "run {} differs between 1 and 3 shards", r.id);
        }
        // A run lost (a killed shard) is the only one flown again on resume.
        std::fs::remove_file(result_path(&one, &plan.runs[4].id)).unwrap();
        std::fs::write(result_path(&one, &plan.runs[5].id), b"{not json").unwrap();
        assert_eq!(
            run_shard(&plan, Shard::parse("0/1").unwrap(), None, true, 2, &one).unwrap(),
            (2, 4)
        );
        // A foreign file under a run's name is refused naming it.
        let foreign = one.join("runs").join("0000000000000000.json");
        std::fs::copy(result_path(&one, &plan.runs[0].id), &foreign).unwrap();
        let e = read_result(&foreign).unwrap_err().to_string();
        assert!(e.contains("0000000000000000.json"), "{e}");
        assert!(Shard::parse("3/3").is_err() && Shard::parse("1").is_err());
    }
}

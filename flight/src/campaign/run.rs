//! Running a shard of a plan: each run flown in process, its result written to
//! `<out>/runs/<id>.json` through a temporary name, so a killed shard loses at most the runs it
//! had in flight, and `resume` skips the runs whose valid result is there.
//!
//! A results folder holds `campaign.json` (the plan's run ids in plan order: what merge and status
//! compare the results against, written the same by every shard) and `runs/`: `<id>.json` for a run
//! flown (whatever its outcome: a vehicle lost is a result), `<id>.failed` for a run that could not
//! be flown (the reason, one line), retried by the next `--resume`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

use super::plan::{Plan, Run};
use crate::{Context, Result};

/// One channel's step-response figures (step scenarios) and tracking error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelResult {
    /// Overshoot, % (step references only).
    pub overshoot_pct: Option<f64>,
    /// 2 % settling time from the step, s (`None`: a step that never settled, or no step).
    pub settling_time: Option<f64>,
    /// RMS of reference − response, rad or m.
    pub rms_error: f64,
}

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
    pub perturbation: BTreeMap<String, f64>,
    /// `completed` or `stopped` (the plant refused a step: the vehicle was lost).
    pub outcome: String,
    /// The outcome in a line (`stopped at t = … s: …`).
    pub outcome_detail: String,
    /// Simulated time reached, s.
    pub duration: f64,
    /// Horizontal position RMSE against the trajectory, m (trajectory references only).
    pub position_rmse: Option<f64>,
    /// Largest horizontal position error, m (trajectory references only).
    pub position_max_error: Option<f64>,
    /// Time the mixer spent saturated, s.
    pub time_saturated: f64,
    /// Roll, pitch, yaw, altitude.
    pub channels: BTreeMap<String, ChannelResult>,
    /// The estimator's time-averaged NEES from t = 1 s (12 when its stated σ are honest), for an
    /// estimator that states σ.
    pub estimator_nees: Option<f64>,
    /// How long the estimator's health flag said `diverged`, s, for an estimator that watches its
    /// innovations.
    pub estimator_diverged_s: Option<f64>,
}

/// The result format's version.
pub const VERSION: u32 = 1;

/// Which runs of a plan a shard takes: plan positions `index`, `index + count`, … (interleaved, so
/// every shard gets its share of each axis and the shards take about as long).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 0..count.
    pub index: usize,
    /// Shards in all.
    pub count: usize,
}

impl Shard {
    /// All the runs.
    pub const ALL: Self = Self { index: 0, count: 1 };

    /// `I/N`, `auto` (the cluster's task index: `SLURM_ARRAY_TASK_ID` or Kubernetes'
    /// `JOB_COMPLETION_INDEX`, with `N` from `shards` or else `SLURM_ARRAY_TASK_COUNT`), or
    /// `auto/N`.
    pub fn parse(s: &str, shards: Option<usize>) -> std::result::Result<Self, String> {
        Self::parse_with(s, shards, |k| std::env::var(k).ok())
    }

    /// [`Shard::parse`] with the environment as a function (tests).
    pub fn parse_with(
        s: &str,
        shards: Option<usize>,
        env: impl Fn(&str) -> Option<String>,
    ) -> std::result::Result<Self, String> {
        let (i, n) = s.split_once('/').unwrap_or((s, ""));
        let num = |what: &str, v: &str| {
            v.trim()
                .parse::<usize>()
                .map_err(|_| format!("--shard {s}: {what} `{v}` is not a whole number"))
        };
        let count = match (n, shards) {
            ("", Some(c)) => c,
            ("", None) if i != "auto" => return Err(format!("--shard {s}: I/N, e.g. 0/4, or auto")),
            ("", None) => match env("SLURM_ARRAY_TASK_COUNT") {
                Some(c) => num("SLURM_ARRAY_TASK_COUNT", &c)?,
                None => {
                    return Err(
                        "--shard auto: the shard count is not known (give --shards N; only a \
                                Slurm array says it, in SLURM_ARRAY_TASK_COUNT)"
                            .to_owned(),
                    );
                }
            },
            (n, None) => num("N", n)?,
            (n, Some(c)) => {
                let n = num("N", n)?;
                if n != c {
                    return Err(format!("--shard {s} and --shards {c} disagree"));
                }
                n
            }
        };
        let index = if i == "auto" {
            match (env("SLURM_ARRAY_TASK_ID"), env("JOB_COMPLETION_INDEX")) {
                (Some(v), _) => num("SLURM_ARRAY_TASK_ID", &v)?,
                (None, Some(v)) => num("JOB_COMPLETION_INDEX", &v)?,
                (None, None) => {
                    return Err(format!(
                        "--shard {s}: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set \
                         (not a Slurm array task or a Kubernetes Indexed Job)"
                    ));
                }
            }
        } else {
            num("I", i)?
        };
        if count == 0 || index >= count {
            return Err(format!("--shard {s}: shard {index} of {count}: 0 <= I < N"));
        }
        Ok(Self { index, count })
    }
}

/// `campaign.json`: the plan's ids, in plan order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Format version.
    pub v: u32,
    /// The campaign's name.
    pub campaign: String,
    /// Every run's id, in plan order (all of them, also when a shard flies only the first few:
    /// a quick look with `--limit` and the whole campaign later share the folder).
    pub runs: Vec<String>,
}

impl Manifest {
    /// The manifest of `plan`.
    pub fn of(plan: &Plan) -> Self {
        Self {
            v: VERSION,
            campaign: plan.name.clone(),
            runs: plan.runs.iter().map(|r| r.id.clone()).collect(),
        }
    }

    /// Reads `<dir>/campaign.json`, refused naming it unless it is one.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join("campaign.json");
        let len = std::fs::metadata(&path)
            .with_context(|| {
                format!(
                    "{}: no campaign results here (run `pida campaign run` first)",
                    path.display()
                )
            })?
            .len();
        // 17 bytes a run at most plus the name: bounded by the plan's own limit.
        crate::ensure!(
            len <= 20 * super::plan::MAX_RUNS + 4096,
            "{}: {len} bytes is no campaign manifest",
            path.display()
        );
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let m: Self = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a campaign manifest", path.display()))?;
        crate::ensure!(
            m.v == VERSION,
            "{}: manifest version {}, this build reads {VERSION}",
            path.display(),
            m.v
        );
        Ok(m)
    }

    /// Writes `<dir>/campaign.json` atomically, refusing to replace another campaign's (a results
    /// folder holds one campaign: two would mix in merge).
    pub fn write(&self, dir: &Path) -> Result<()> {
        if dir.join("campaign.json").is_file() {
            let old = Self::read(dir)?;
            crate::ensure!(
                old == *self,
                "{}: holds results of another plan (campaign `{}`, {} runs; this is `{}`, {} runs): \
                 use another --out, or remove it",
                dir.display(),
                old.campaign,
                old.runs.len(),
                self.campaign,
                self.runs.len()
            );
            return Ok(());
        }
        crate::write_atomic(&dir.join("campaign.json"), serde_json::to_vec(self)?)
    }
}

/// Where run `id`'s result goes.
pub fn result_path(out: &Path, id: &str) -> PathBuf {
    out.join("runs").join(format!("{id}.json"))
}

/// Where run `id`'s trace goes (campaigns with `traces`).
pub fn trace_path(out: &Path, id: &str) -> PathBuf {
    out.join("runs").join(format!("{id}.csv.gz"))
}

/// Where run `id`'s failure goes.
pub fn failure_path(out: &Path, id: &str) -> PathBuf {
    out.join("runs").join(format!("{id}.failed"))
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
    fly_traced(campaign, run, None).map(|f| f.result)
}

/// A run flown: its result, and its trace when one was asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct Flown {
    /// The result file's contents.
    pub result: RunResult,
    /// The flight's CSV, every `every`-th step ([`crate::fly::csv_bytes`]).
    pub trace: Option<Vec<u8>>,
}

/// Flies one run, keeping every `trace_every`-th sample for its trace when asked (bounded by the
/// plan's [`super::plan::MAX_TRACE_ROWS`]).
pub fn fly_traced(campaign: &str, run: &Run, trace_every: Option<u64>) -> Result<Flown> {
    let mut episode = sim::Episode::flying(&run.scenario, &run.gains, run.seed, run.estimator)?;
    // The metrics accumulate as it flies: no sample is kept but the trace's (a vector of every one
    // per 10 s run, mapped, faulted in and unmapped each time, had cost two threads an eighth more
    // CPU than one).
    let mut running = sim::report::Running::new(&run.scenario);
    let mut kept = Vec::new();
    let outcome = episode.run(|s| {
        running.push(s);
        if trace_every.is_some_and(|e| s.k.is_multiple_of(e.max(1))) {
            kept.push(*s);
        }
    });
    let trace = trace_every.map(|_| crate::fly::csv_bytes(&kept)).transpose()?;
    let m = running.metrics(run.gains.kind().name(), run.seed);
    let channels = m
        .channels
        .iter()
        .map(|c| {
            (
                c.channel.to_owned(),
                ChannelResult {
                    overshoot_pct: c.overshoot_pct,
                    settling_time: c.settling_time,
                    rms_error: c.rms_error,
                },
            )
        })
        .collect();
    let result = RunResult {
        v: VERSION,
        campaign: campaign.to_owned(),
        id: run.id.clone(),
        scenario: run.scenario.name.clone(),
        controller: run.gains.kind().name().to_owned(),
        estimator: run.estimator.name().to_owned(),
        seed: run.seed,
        perturbation: run.perturbation.clone(),
        outcome: match outcome {
            sim::Outcome::Completed => "completed",
            sim::Outcome::Stopped { .. } => "stopped",
            sim::Outcome::Aborted(_) => "aborted",
        }
        .to_owned(),
        outcome_detail: outcome.status(),
        duration: m.duration,
        position_rmse: m.position_rmse,
        position_max_error: m.position_max_error,
        time_saturated: m.channels.first().map_or(0.0, |c| c.time_saturated),
        channels,
        estimator_nees: m.estimator_nees,
        estimator_diverged_s: m.estimator_diverged_s,
    };
    Ok(Flown { result, trace })
}

/// What a shard did.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ShardReport {
    /// Runs of this shard.
    pub runs: usize,
    /// Flown now.
    pub flown: usize,
    /// Skipped: their valid result was there (`--resume`).
    pub skipped: usize,
    /// Could not be flown: (id, why), also in `runs/<id>.failed`.
    pub failed: Vec<(String, String)>,
    /// With workers: those present when it started, the runs they flew (or failed) and the runs
    /// given back to the queue after a worker failed, fell silent or answered something else.
    pub workers: Option<(Vec<String>, u64, u64)>,
}

/// Where a shard's runs may also be flown: the zenoh workers (`pida worker`).
#[derive(Debug, Clone)]
pub struct Remote {
    /// The zenoh session's configuration.
    pub zenoh: bridge::ZenohOptions,
    /// How many workers to wait for.
    pub workers: bridge::workers::Workers,
    /// How long a worker may take over one run before it is given to someone else.
    pub timeout: std::time::Duration,
}

/// Options of [`run_shard`].
#[derive(Debug, Clone)]
pub struct ShardOptions {
    /// Which runs.
    pub shard: Shard,
    /// The plan's first `limit` runs only.
    pub limit: Option<usize>,
    /// Skip the runs whose valid result is there.
    pub resume: bool,
    /// Threads flying runs side by side.
    pub threads: usize,
    /// The workers that fly runs too (`None`: this machine's threads only).
    pub remote: Option<Remote>,
}

/// A run's outcome: its result, or why it could not be flown.
type Landed = std::result::Result<Flown, String>;

/// Runs the shard's runs into `out` (see the module's doc); `on_done` is called after each run
/// (for a progress bar). A run that cannot be flown is written down as failed and the others go
/// on; a result that cannot be written stops the shard (with workers: is reported when the runs in
/// flight have landed).
pub fn run_shard(
    plan: &Plan,
    o: &ShardOptions,
    out: &Path,
    on_done: &(dyn Fn() + Sync),
) -> Result<ShardReport> {
    use rayon::prelude::*;
    let runs_dir = out.join("runs");
    std::fs::create_dir_all(&runs_dir).with_context(|| format!("creating {}", runs_dir.display()))?;
    Manifest::of(plan).write(out)?;
    let mine: Vec<&Run> = plan
        .runs
        .iter()
        .take(o.limit.unwrap_or(usize::MAX))
        .enumerate()
        .filter(|(i, _)| i % o.shard.count == o.shard.index)
        .map(|(_, r)| r)
        .collect();
    let todo: Vec<&Run> = mine
        .iter()
        .copied()
        .filter(|r| {
            let done = read_result(&result_path(out, &r.id)).is_ok()
                && (plan.traces.is_none() || trace_path(out, &r.id).is_file());
            !(o.resume && done)
        })
        .collect();
    let flown_count = AtomicUsize::new(0);
    let failed = std::sync::Mutex::new(Vec::new());
    // Each run's file, written as it lands (whoever flew it).
    let land = |r: &Run, outcome: &Landed| -> Result<()> {
        match outcome {
            Ok(flown) => {
                // The trace first: a run whose result is there has its trace too.
                if let Some(csv) = &flown.trace {
                    crate::written_atomically(&trace_path(out, &r.id), |tmp| {
                        let f = std::fs::File::create(tmp)?;
                        let mut gz = flate2::write::GzEncoder::new(
                            std::io::BufWriter::new(f),
                            flate2::Compression::default(),
                        );
                        std::io::Write::write_all(&mut gz, csv)?;
                        gz.finish()?.into_inner().map_err(|e| e.into_error())?;
                        Ok(())
                    })?;
                }
                crate::write_atomic(
                    &result_path(out, &r.id),
                    serde_json::to_vec_pretty(&flown.result)?,
                )?;
                let _ = std::fs::remove_file(failure_path(out, &r.id));
                flown_count.fetch_add(1, Ordering::Relaxed);
            }
            Err(why) => {
                crate::write_atomic(&failure_path(out, &r.id), format!("{why}\n"))?;
                failed
                    .lock()
                    .map_err(|_| crate::Error::msg("a run panicked"))?
                    .push((r.id.clone(), why.clone()));
            }
        }
        on_done();
        Ok(())
    };
    let fly = |r: &Run| -> Landed {
        fly_traced(&plan.name, r, plan.traces).map_err(|e| format!("{e:#}").replace('\n', " "))
    };
    let mut workers = None;
    match &o.remote {
        None => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(o.threads.max(1))
                .build()
                .map_err(|e| crate::Error::msg(e.to_string()))?;
            pool.install(|| todo.par_iter().try_for_each(|r| land(r, &fly(r))))?;
        }
        Some(remote) => {
            let session = remote.zenoh.open()?;
            let pool = bridge::workers::Pool::new(
                session,
                serde_json::Value::Null,
                o.threads,
                remote.workers,
                remote.timeout,
            )?;
            let present = pool.present()?;
            let error = std::sync::Mutex::new(None);
            pool.run_jobs(
                todo.len(),
                &|i| fly(todo[i]),
                &|i| bridge::protocol::EvalRequest {
                    v: bridge::VERSION,
                    problem: super::remote::problem(&plan.name, plan.traces, todo[i]),
                    x: Vec::new(),
                    seed: todo[i].seed,
                },
                &|i, a| super::remote::read_answer(&plan.name, plan.traces, todo[i], a.result),
                &|i, outcome| {
                    if let Err(e) = land(todo[i], outcome)
                        && let Ok(mut g) = error.lock()
                    {
                        g.get_or_insert(e);
                    }
                },
            );
            if let Some(e) = error.into_inner().ok().flatten() {
                return Err(e);
            }
            let st = pool.stats.lock().map(|g| *g).unwrap_or_default();
            workers = Some((present, st.remote, st.redispatched));
        }
    }
    let mut failed = failed
        .into_inner()
        .map_err(|_| crate::Error::msg("a run panicked"))?;
    failed.sort();
    Ok(ShardReport {
        runs: mine.len(),
        flown: flown_count.into_inner(),
        skipped: mine.len() - todo.len(),
        failed,
        workers,
    })
}

#[cfg(test)]
#[path = "run_tests.rs"]
mod tests;

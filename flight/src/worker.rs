//! `pida worker`: serves tuning evaluations to `pida tune --workers` and campaign runs to `pida
//! campaign run --workers` over zenoh.

use crate::Result;
use tuner::Objective;

use crate::tune::ProblemSpec;

/// `pida worker`'s options.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct WorkerArgs {
    /// Worker id (default: worker-<host pid>).
    #[cfg_attr(feature = "cli", arg(long))]
    pub name: Option<String>,
    /// Evaluations at once (default: the number of cores).
    #[cfg_attr(feature = "cli", arg(long))]
    pub threads: Option<usize>,
    /// zenoh configuration.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub zenoh: crate::lockstep::ZenohArgs,
    /// Set to stop (the binary gives its Ctrl-C flag).
    #[cfg_attr(feature = "cli", arg(skip))]
    pub cancel: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

/// Serves tuning evaluations and campaign runs until Ctrl-C.
pub fn worker(a: &WorkerArgs) -> Result<()> {
    let stop = a.cancel.clone();
    let id = a
        .name
        .clone()
        .unwrap_or_else(|| format!("worker-{}", std::process::id()));
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let session = a.zenoh.options().open()?;
    eprintln!("worker `{id}`: {threads} threads, zenoh id {}", session.zid());
    let served = bridge::workers::serve_worker(&session, &id, threads, &stop, |problem, x, seed| {
        if let Some(answer) = crate::campaign::remote::serve(problem) {
            return answer.map(bridge::workers::Answer::Json);
        }
        let spec: ProblemSpec =
            serde_json::from_value(problem.clone()).map_err(|e| format!("problem: {e}"))?;
        let p = spec.problem()?;
        if x.len() != p.dim() {
            return Err(format!("a point of {} values for {} variables", x.len(), p.dim()));
        }
        Ok(bridge::workers::Answer::Value(p.eval(x, seed)))
    })?;
    println!("worker `{id}`: {served} evaluations");
    // The worker serves until Ctrl-C: that is how it ends, and it says so with exit code 130.
    Err(crate::Error::Interrupted(format!(
        "worker `{id}` stopped after {served} evaluations"
    )))
}

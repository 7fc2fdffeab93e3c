//! Campaign runs flown by the zenoh workers (`pida worker`, the same ones that serve tuning
//! evaluations), beside this machine's threads: `pida campaign run --workers`.
//!
//! A job carries the run's whole resolved definition and its id; the worker reads it back, checks
//! that it hashes to the id (so it flies exactly the planned run), flies it with the same code as a
//! local thread and answers the result file's contents. The coordinator writes each result as it
//! lands, after checking it is the result of that run of this campaign: a result cannot depend on
//! who flew it, and an answer that is not the one asked for is refused (the run goes back to the
//! queue). What travels is in docs/protocol.md (the workers' keys).

use serde::{Deserialize, Serialize};

use super::plan::Run;
use super::run::{RunResult, VERSION, fly_run};

/// The key of a campaign job in an evaluation request's `problem` (a tuning problem has none).
pub const JOB_KEY: &str = "campaign_run";

/// One run sent to a worker.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Job {
    /// The campaign's name.
    pub campaign: String,
    /// The run's id.
    pub id: String,
    /// Its resolved definition ([`Run::definition`]).
    pub definition: serde_json::Value,
}

/// What a worker answers: the run's result, or why it could not be flown (a run that fails is a
/// result of the campaign too: written down as failed, not retried elsewhere).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "lowercase")]
pub enum JobAnswer {
    /// The run's result file.
    Flown(Box<RunResult>),
    /// Why it could not be flown.
    Failed(String),
}

/// The request's `problem` of `run` in `campaign`.
pub fn problem(campaign: &str, run: &Run) -> serde_json::Value {
    let job = Job {
        campaign: campaign.to_owned(),
        id: run.id.clone(),
        definition: run.definition(),
    };
    serde_json::json!({ JOB_KEY: job })
}

/// A worker's side: flies the job in `problem` (`None`: not a campaign job). An error is a refused
/// request (malformed, or a definition that does not hash to its id); a run that cannot be flown
/// is an answer.
pub fn serve(problem: &serde_json::Value) -> Option<Result<serde_json::Value, String>> {
    let job = problem.get(JOB_KEY)?;
    Some((|| {
        let job = Job::deserialize(job).map_err(|e| format!("a campaign job: {e}"))?;
        let run = Run::from_definition(&job.definition, &job.id)?;
        let answer = match fly_run(&job.campaign, &run) {
            Ok(r) => JobAnswer::Flown(Box::new(r)),
            Err(e) => JobAnswer::Failed(format!("{e:#}").replace('\n', " ")),
        };
        serde_json::to_value(answer).map_err(|e| e.to_string())
    })())
}

/// The coordinator's side: reads a worker's answer to the job of `run`, refused unless it is a
/// result of this format for this run of `campaign`.
pub fn read_answer(
    campaign: &str,
    run: &Run,
    answer: Option<serde_json::Value>,
) -> Result<JobAnswer, String> {
    let answer = answer.ok_or("a worker's answer without a result")?;
    let a = JobAnswer::deserialize(answer).map_err(|e| format!("a worker's campaign answer: {e}"))?;
    if let JobAnswer::Flown(r) = &a
        && (r.v != VERSION || r.id != run.id || r.campaign != campaign || r.seed != run.seed)
    {
        return Err(format!(
            "a worker answered run {} of `{}` (version {}) for run {} of `{campaign}`",
            r.id, r.campaign, r.v, run.id
        ));
    }
    Ok(a)
}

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

use super::plan::{MAX_TRACE_ROWS, Run};
use super::run::{Flown, RunResult, VERSION, fly_traced};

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
    /// Every how many steps its trace keeps a row (absent: no trace).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trace_every: Option<u64>,
}

/// What a worker answers: the run's result, or why it could not be flown (a run that fails is a
/// result of the campaign too: written down as failed, not retried elsewhere).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "lowercase")]
pub enum JobAnswer {
    /// The run's result file, and its trace (the CSV) when one was asked for.
    Flown {
        /// The result.
        result: Box<RunResult>,
        /// The trace.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        trace: Option<String>,
    },
    /// Why it could not be flown.
    Failed(String),
}

/// The request's `problem` of `run` in `campaign`, with its trace every `trace_every` steps.
pub fn problem(campaign: &str, trace_every: Option<u64>, run: &Run) -> serde_json::Value {
    let job = Job {
        campaign: campaign.to_owned(),
        id: run.id.clone(),
        definition: run.definition(),
        trace_every,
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
        if let Some(every) = job.trace_every
            && (every == 0 || run.scenario.steps() / every + 1 > MAX_TRACE_ROWS)
        {
            return Err(format!(
                "run {}: a trace every {every} steps of {} (at most {MAX_TRACE_ROWS} rows)",
                run.id,
                run.scenario.steps()
            ));
        }
        let answer = match fly_traced(&job.campaign, &run, job.trace_every) {
            Ok(Flown { result, trace }) => JobAnswer::Flown {
                result: Box::new(result),
                trace: trace
                    .map(|t| String::from_utf8(t).map_err(|e| e.to_string()))
                    .transpose()?,
            },
            Err(e) => JobAnswer::Failed(format!("{e:#}").replace('\n', " ")),
        };
        serde_json::to_value(answer).map_err(|e| e.to_string())
    })())
}

/// The coordinator's side: reads a worker's answer to the job of `run`, refused unless it is a
/// result of this format for this run of `campaign`, with a trace exactly when one was asked for
/// (the CSV's header first, at most the rows asked for). `Err(why)` inside: the run could not be
/// flown.
pub fn read_answer(
    campaign: &str,
    trace_every: Option<u64>,
    run: &Run,
    answer: Option<serde_json::Value>,
) -> Result<Result<Flown, String>, String> {
    let answer = answer.ok_or("a worker's answer without a result")?;
    let a = JobAnswer::deserialize(answer).map_err(|e| format!("a worker's campaign answer: {e}"))?;
    let (result, trace) = match a {
        JobAnswer::Failed(why) => return Ok(Err(why)),
        JobAnswer::Flown { result, trace } => (*result, trace),
    };
    if result.v != VERSION || result.id != run.id || result.campaign != campaign || result.seed != run.seed {
        return Err(format!(
            "a worker answered run {} of `{}` (version {}) for run {} of `{campaign}`",
            result.id, result.campaign, result.v, run.id
        ));
    }
    let trace = match (trace_every, trace) {
        (None, None) => None,
        (Some(every), Some(t)) => {
            let rows = run.scenario.steps() / every.max(1) + 1;
            let header = crate::fly::csv_bytes(&[]).map_err(|e| e.to_string())?;
            if !t.as_bytes().starts_with(&header) || t.lines().count() as u64 > rows + 1 {
                return Err(format!("a worker's trace of run {} is not its CSV", run.id));
            }
            Some(t.into_bytes())
        }
        (Some(_), None) => return Err(format!("a worker answered run {} without its trace", run.id)),
        (None, Some(_)) => {
            return Err(format!(
                "a worker answered run {} with a trace not asked for",
                run.id
            ));
        }
    };
    Ok(Ok(Flown { result, trace }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::Plan;

    const FILE: &str = r#"
name = "r"
duration = 0.3
traces = { every = 100 }
scenarios = ["step"]
controllers = ["pida"]
estimators = ["none"]
seeds = { first = 1, count = 2 }
"#;

    /// A worker flies what it is sent only if the definition hashes to the id, and the coordinator
    /// takes only the answer of the run it asked for, with its trace.
    #[test]
    fn altered_definitions_and_foreign_answers_are_refused() {
        let plan = Plan::from_toml_str(FILE, "r.toml").unwrap();
        let (run, other) = (&plan.runs[0], &plan.runs[1]);
        let mut job = problem("r", plan.traces, run);
        let answer = serve(&job).unwrap().unwrap();
        let read = |a: &serde_json::Value, r: &Run| read_answer("r", plan.traces, r, Some(a.clone()));
        let flown = read(&answer, run).unwrap().unwrap();
        assert_eq!(flown.result.id, run.id);
        assert_eq!(
            String::from_utf8_lossy(flown.trace.as_ref().unwrap())
                .lines()
                .count(),
            5
        );
        // The same answer for another run, or without its trace, or for another campaign: refused.
        assert!(read(&answer, other).unwrap_err().contains("answered run"));
        let mut bare = answer.clone();
        bare["flown"].as_object_mut().unwrap().remove("trace");
        assert!(read(&bare, run).unwrap_err().contains("without its trace"));
        assert!(read_answer("s", plan.traces, run, Some(answer.clone())).is_err());
        // A definition altered on the way (another seed under the same id) is not flown.
        job[JOB_KEY]["definition"]["seed"] = serde_json::json!(99);
        assert!(serve(&job).unwrap().unwrap_err().contains("hashes to"));
        // Not a campaign job: not for this module.
        assert!(serve(&serde_json::json!({"scenarios": []})).is_none());
        // A run that cannot be flown is an answer, written down as failed.
        let failed = serde_json::to_value(JobAnswer::Failed("no".into())).unwrap();
        assert_eq!(read(&failed, run).unwrap().unwrap_err(), "no");
    }
}

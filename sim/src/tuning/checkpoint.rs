//! What `pida tune --resume` continues from: the search's whole state with the identity of the run
//! it belongs to, so that a resume of another run (other scenarios, files, gains, bounds, seed) is
//! refused with what differs, instead of continuing a search that is no longer the one asked for.

use controller::ControllerKind;
use scenario::Scenario;
use serde::{Deserialize, Serialize};
use tuner::Sdsa;
use tuner::objective::ObjectiveKind;

use super::{Bounds, Weights};

/// What `--resume` needs to continue exactly where a run stopped.
#[derive(Serialize, Deserialize)]
pub struct Checkpoint {
    /// Which run this is: a resume must be the same run.
    #[serde(flatten)]
    pub run: RunIdentity,
    /// The search, whole (simplex, stream, histories).
    pub sdsa: Sdsa,
}

/// Everything that makes two tuning runs the same search.
#[derive(Serialize, Deserialize)]
pub struct RunIdentity {
    /// The scenarios' names, comma-separated.
    pub scenario: String,
    /// The controller tuned.
    #[serde(default)]
    pub controller: ControllerKind,
    /// The step objective.
    pub objective: ObjectiveKind,
    /// The estimator in the loop, by name.
    pub estimator: String,
    /// The search's seed.
    pub seed: u64,
    /// The variables' bounds.
    pub bounds: Bounds,
    /// The start gains, as their TOML.
    pub base: String,
    /// The scenarios as flown (not only their names: a file edited between the runs is another run).
    /// Absent in checkpoints of earlier builds, which therefore cannot be resumed.
    #[serde(default)]
    pub definitions: Vec<Scenario>,
    /// How the scenarios are weighed.
    #[serde(default)]
    pub weights: Option<Weights>,
}

impl RunIdentity {
    /// What differs between this checkpoint and the run asked for, one phrase per field; empty when
    /// the run may resume from it.
    pub fn differences(&self, now: &RunIdentity) -> Vec<String> {
        let mut d = Vec::new();
        let mut differ = |what: &str, same: bool, was: String, is: String| {
            if !same {
                d.push(format!("{what} (checkpoint: {was}; now: {is})"));
            }
        };
        differ(
            "scenarios",
            self.scenario == now.scenario,
            self.scenario.clone(),
            now.scenario.clone(),
        );
        differ(
            "scenario definitions",
            self.definitions == now.definitions,
            format!("{} definitions", self.definitions.len()),
            "a scenario file changed, or the checkpoint predates this check".into(),
        );
        differ(
            "controller",
            self.controller == now.controller,
            self.controller.name().into(),
            now.controller.name().into(),
        );
        differ(
            "objective",
            self.objective == now.objective,
            format!("{:?}", self.objective),
            format!("{:?}", now.objective),
        );
        differ(
            "estimator",
            self.estimator == now.estimator,
            self.estimator.clone(),
            now.estimator.clone(),
        );
        differ(
            "seed",
            self.seed == now.seed,
            self.seed.to_string(),
            now.seed.to_string(),
        );
        differ(
            "bounds",
            self.bounds == now.bounds,
            "other bounds".into(),
            "--bounds".into(),
        );
        differ(
            "base gains",
            self.base == now.base,
            "other gains".into(),
            "--gains".into(),
        );
        differ(
            "weights",
            self.weights == now.weights,
            format!("{:?}", self.weights),
            format!("{:?}", now.weights),
        );
        d
    }
}

//! A campaign file and its plan: the runs it declares, each with a stable id.
//!
//! The id of a run is a hash of its resolved definition (the scenario as flown, the controller's
//! gains, the estimator, the seed, the perturbation values drawn), never of its position in the
//! plan, so a campaign's run list is the same on every machine, and a changed definition changes
//! exactly the ids of the runs it changes.

use std::collections::BTreeMap;

use controller::{ControllerGains, ControllerKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scenario::Scenario;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use sim::EstimatorKind;

use super::perturb;

/// Why a campaign file is refused: the file, the key and the reason.
#[derive(Debug, thiserror::Error)]
#[error("{file}: `{key}`: {why}")]
pub struct CampaignError {
    /// The file (or `<campaign>`).
    pub file: String,
    /// The key at fault.
    pub key: String,
    /// Why.
    pub why: String,
}

fn refuse(file: &str, key: &str, why: impl Into<String>) -> CampaignError {
    CampaignError {
        file: file.to_owned(),
        key: key.to_owned(),
        why: why.into(),
    }
}

/// A controller of a campaign: a name of the line-up with its shipped gains, or a gains file.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum ControllerEntry {
    Name(String),
    File {
        /// Gains file (`gains/*.toml`).
        gains: String,
    },
}

/// Seeds `first`, `first + 1`, …, `count` of them.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct Seeds {
    first: u64,
    count: u64,
}

/// A relative perturbation of one plant parameter the controller and estimators are not told of:
/// drawn per run uniformly from `uniform = [lo, hi]`, or one axis more with `list = [...]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
enum Perturbation {
    Uniform([f64; 2]),
    List(Vec<f64>),
}

/// The campaign file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    name: String,
    /// Cut every scenario to this many seconds (default: each scenario's own duration).
    #[serde(default)]
    duration: Option<f64>,
    scenarios: Vec<String>,
    controllers: Vec<ControllerEntry>,
    estimators: Vec<String>,
    seeds: Seeds,
    #[serde(default)]
    perturb: BTreeMap<String, Perturbation>,
    /// Keep a decimated trace of every run besides its metrics.
    #[serde(default)]
    traces: Option<Traces>,
}

/// `traces = { every = N }`: every run's flight CSV (the `pida fly` columns), every N-th step, as
/// `runs/<id>.csv.gz`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct Traces {
    every: u64,
}

/// The most rows a run's trace may have (about 25 MB of CSV): a trace travels in one message from a
/// worker, and a thread holds its samples until the run ends.
pub const MAX_TRACE_ROWS: u64 = 20_000;

/// One run, resolved: everything that decides its result.
#[derive(Debug, Clone, Serialize)]
pub struct Run {
    /// The stable id (16 hex digits of the definition's SHA-256).
    pub id: String,
    /// The scenario as flown (its duration cut, its plant perturbed).
    pub scenario: Scenario,
    /// The controller and its gains.
    pub gains: ControllerGains,
    /// The estimator.
    pub estimator: EstimatorKind,
    /// The seed of every draw of the flight.
    pub seed: u64,
    /// The relative perturbation of each perturbed parameter.
    pub perturbation: BTreeMap<String, f64>,
}

/// A campaign's plan: its runs in plan order.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The campaign's name.
    pub name: String,
    /// The runs.
    pub runs: Vec<Run>,
    /// Every how many steps a run's trace keeps a row (`None`: no traces, metrics only).
    pub traces: Option<u64>,
}

/// The most runs a campaign file may declare (a typo in a count must not plan a billion runs).
pub const MAX_RUNS: u64 = 10_000_000;

impl Plan {
    /// Reads and plans a campaign file's text; errors name the key. Scenario and gains files are
    /// found relative to the working directory.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, CampaignError> {
        Self::from_toml_in(text, file, std::path::Path::new("."))
    }

    /// [`Plan::from_toml_str`] with scenario and gains files found relative to `base` (the campaign
    /// file's folder), so that a campaign folder plans the same wherever it is run from.
    pub fn from_toml_in(text: &str, file: &str, base: &std::path::Path) -> Result<Self, CampaignError> {
        let near = |p: &str| -> String {
            let q = base.join(p);
            if std::path::Path::new(p).is_relative() && q.is_file() {
                q.display().to_string()
            } else {
                p.to_owned()
            }
        };
        let f: File = toml::from_str(text).map_err(|e| {
            let key = e.message().split('`').nth(1).unwrap_or("(file)").to_owned();
            refuse(file, &key, e.to_string())
        })?;
        for (key, empty) in [
            ("scenarios", f.scenarios.is_empty()),
            ("controllers", f.controllers.is_empty()),
            ("estimators", f.estimators.is_empty()),
            ("seeds.count", f.seeds.count == 0),
        ] {
            if empty {
                return Err(refuse(file, key, "an empty axis plans no run"));
            }
        }
        if let Some(d) = f.duration
            && !(d.is_finite() && d > 0.0)
        {
            return Err(refuse(file, "duration", format!("{d} s: a positive duration")));
        }
        let mut scenarios = Vec::new();
        for (i, name) in f.scenarios.iter().enumerate() {
            let mut sc = Scenario::load(&near(name))
                .map_err(|e| refuse(file, &format!("scenarios[{i}]"), e.to_string()))?;
            if let Some(d) = f.duration {
                sc.duration = d;
            }
            scenarios.push(sc);
        }
        let mut controllers = Vec::new();
        for (i, c) in f.controllers.iter().enumerate() {
            let key = format!("controllers[{i}]");
            let g = match c {
                ControllerEntry::Name(n) => {
                    let kind: ControllerKind = n.parse().map_err(|e: String| refuse(file, &key, e))?;
                    ControllerGains::shipped(kind)
                }
                ControllerEntry::File { gains } => {
                    let gains = &near(gains);
                    let text = std::fs::read_to_string(gains)
                        .map_err(|e| refuse(file, &key, format!("reading {gains}: {e}")))?;
                    ControllerGains::from_toml_str(&text, gains)
                        .map_err(|e| refuse(file, &key, e.to_string()))?
                }
            };
            controllers.push(g);
        }
        let mut estimators = Vec::new();
        for (i, e) in f.estimators.iter().enumerate() {
            let kind: EstimatorKind = e.parse().map_err(|e: sim::UnknownEstimator| {
                refuse(file, &format!("estimators[{i}]"), e.to_string())
            })?;
            estimators.push(kind);
        }
        // The list perturbations are axes of their own; the uniform ones are drawn per run.
        let mut lists: Vec<(String, Vec<f64>)> = Vec::new();
        let mut uniform: Vec<(String, [f64; 2])> = Vec::new();
        for (name, p) in &f.perturb {
            let key = format!("perturb.{name}");
            if !perturb::PERTURBABLE.contains(&name.as_str()) {
                return Err(refuse(
                    file,
                    &key,
                    format!("not perturbable; one of {}", perturb::PERTURBABLE.join(", ")),
                ));
            }
            let check =
                |v: f64| perturb::in_range(name, v).map_err(|why| refuse(file, &key, format!("{v}: {why}")));
            match p {
                Perturbation::Uniform([lo, hi]) => {
                    check(*lo)?;
                    check(*hi)?;
                    if lo > hi {
                        return Err(refuse(file, &key, "uniform = [lo, hi] with lo <= hi"));
                    }
                    uniform.push((name.clone(), [*lo, *hi]));
                }
                Perturbation::List(v) => {
                    if v.is_empty() {
                        return Err(refuse(file, &key, "list = [...] of at least one value"));
                    }
                    for x in v {
                        check(*x)?;
                    }
                    lists.push((name.clone(), v.clone()));
                }
            }
        }
        let combos: u64 = lists.iter().map(|(_, v)| v.len() as u64).product();
        let total = (scenarios.len() * controllers.len() * estimators.len()) as u64;
        let total = total
            .checked_mul(f.seeds.count)
            .and_then(|t| t.checked_mul(combos))
            .filter(|t| *t <= MAX_RUNS)
            .ok_or_else(|| refuse(file, "seeds.count", format!("more than {MAX_RUNS} runs")))?;
        let mut runs = Vec::with_capacity(total as usize);
        for sc in &scenarios {
            for g in &controllers {
                for &e in &estimators {
                    for seed in f.seeds.first..f.seeds.first + f.seeds.count {
                        for combo in 0..combos {
                            let mut values = BTreeMap::new();
                            let mut rest = combo;
                            for (name, v) in &lists {
                                values.insert(name.clone(), v[(rest % v.len() as u64) as usize]);
                                rest /= v.len() as u64;
                            }
                            runs.push(resolve(file, sc, g, e, seed, values, &uniform)?);
                        }
                    }
                }
            }
        }
        let traces = f.traces.map(|t| t.every);
        if let Some(every) = traces {
            let longest = runs.iter().max_by_key(|r| r.scenario.steps());
            match longest {
                _ if every == 0 => return Err(refuse(file, "traces.every", "at least 1 (every step)")),
                Some(r) if r.scenario.steps() / every + 1 > MAX_TRACE_ROWS => {
                    return Err(refuse(
                        file,
                        "traces.every",
                        format!(
                            "{every}: {} rows for {} ({} steps): at most {MAX_TRACE_ROWS} rows a run",
                            r.scenario.steps() / every + 1,
                            r.scenario.name,
                            r.scenario.steps()
                        ),
                    ));
                }
                _ => {}
            }
        }
        Ok(Self {
            name: f.name,
            runs,
            traces,
        })
    }

    /// Reads and plans a campaign file.
    pub fn from_path(path: &std::path::Path) -> Result<Self, CampaignError> {
        let file = path.display().to_string();
        // Bounded before it is read: a campaign file is a few kilobytes.
        let len = std::fs::metadata(path)
            .map_err(|e| refuse(&file, "(file)", e.to_string()))?
            .len();
        if len > 1 << 20 {
            return Err(refuse(
                &file,
                "(file)",
                format!("{len} bytes: a campaign file is under 1 MiB"),
            ));
        }
        let text = std::fs::read_to_string(path).map_err(|e| refuse(&file, "(file)", e.to_string()))?;
        let base = path.parent().unwrap_or(std::path::Path::new("."));
        Self::from_toml_in(&text, &file, base)
    }
}

/// The run of these axes: the uniform perturbations drawn from a stream seeded by the run's axes
/// (so its draws do not depend on where it sits in the plan), applied to the plant and not to the
/// model the controller and estimators are built with (`scenario::Model` keeps the nominal values).
fn resolve(
    file: &str,
    sc: &Scenario,
    g: &ControllerGains,
    estimator: EstimatorKind,
    seed: u64,
    mut values: BTreeMap<String, f64>,
    uniform: &[(String, [f64; 2])],
) -> Result<Run, CampaignError> {
    let axes = serde_json::json!({
        "scenario": sc,
        "gains": g,
        "estimator": estimator,
        "seed": seed,
        "lists": values,
    });
    let digest = Sha256::digest(axes.to_string().as_bytes());
    let mut rng = ChaCha8Rng::from_seed(digest.into());
    for (name, [lo, hi]) in uniform {
        let v = if lo == hi {
            *lo
        } else {
            rng.random_range(*lo..=*hi)
        };
        values.insert(name.clone(), v);
    }
    let scenario = super::perturb::apply(sc, &values);
    let key = || {
        format!(
            "perturb ({} with {} {} seed {seed})",
            sc.name,
            g.kind().name(),
            estimator.name()
        )
    };
    scenario.plant_params().validate().map_err(|e| {
        refuse(
            file,
            &key(),
            format!("{values:?} makes the plant invalid (it checks that it can hover): {e}"),
        )
    })?;
    scenario.validate(file).map_err(|e| {
        refuse(
            file,
            &key(),
            format!("{values:?} makes the scenario invalid: {e}"),
        )
    })?;
    let mut run = Run {
        id: String::new(),
        scenario,
        gains: g.clone(),
        estimator,
        seed,
        perturbation: values,
    };
    run.id = id_of(&run.definition());
    Ok(run)
}

/// The id of a run's definition: 16 hex digits of the SHA-256 of its JSON text.
fn id_of(definition: &serde_json::Value) -> String {
    Sha256::digest(definition.to_string().as_bytes())
        .iter()
        .take(8)
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A run's definition as it travels (to a worker): every field of [`Run`] but the id.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Definition {
    scenario: Scenario,
    gains: ControllerGains,
    estimator: EstimatorKind,
    seed: u64,
    perturbation: BTreeMap<String, f64>,
}

impl Run {
    /// The resolved definition: what the id hashes, and what a worker is sent to fly the run.
    pub fn definition(&self) -> serde_json::Value {
        serde_json::json!({
            "scenario": self.scenario,
            "gains": self.gains,
            "estimator": self.estimator,
            "seed": self.seed,
            "perturbation": self.perturbation,
        })
    }

    /// The run of `definition` (as [`Run::definition`] wrote it), refused unless every value is
    /// valid and it hashes to `id`: what a worker flies is then exactly the run the coordinator
    /// planned, read back to the bit (a definition altered on the way, or one this build reads
    /// differently, is refused rather than flown).
    pub fn from_definition(definition: &serde_json::Value, id: &str) -> Result<Self, String> {
        let d = Definition::deserialize(definition).map_err(|e| format!("run {id}: {e}"))?;
        d.scenario
            .validate("the run's scenario")
            .map_err(|e| format!("run {id}: {e}"))?;
        let run = Run {
            id: id.to_owned(),
            scenario: d.scenario,
            gains: d.gains,
            estimator: d.estimator,
            seed: d.seed,
            perturbation: d.perturbation,
        };
        let again = id_of(&run.definition());
        if again != id {
            return Err(format!(
                "run {id}: its definition hashes to {again} here (altered, or read differently by this build)"
            ));
        }
        Ok(run)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = r#"
name = "t"
duration = 2.0
scenarios = ["step", "spiral"]
controllers = ["pida", "cascade"]
estimators = ["none", "ekf"]
seeds = { first = 1, count = 3 }
[perturb]
mass = { uniform = [-0.1, 0.1] }
ixx = { list = [-0.05, 0.05] }
"#;

    fn ids(text: &str) -> Vec<String> {
        Plan::from_toml_str(text, "t.toml")
            .unwrap()
            .runs
            .into_iter()
            .map(|r| r.id)
            .collect()
    }

    #[test]
    fn the_plan_is_the_grid_with_distinct_stable_ids() {
        let a = ids(FILE);
        assert_eq!(a.len(), 2 * 2 * 2 * 3 * 2);
        let unique: std::collections::BTreeSet<_> = a.iter().collect();
        assert_eq!(unique.len(), a.len());
        assert_eq!(a, ids(FILE), "the same file plans the same ids");
        let p = Plan::from_toml_str(FILE, "t.toml").unwrap();
        for r in &p.runs {
            let m = r.perturbation["mass"];
            assert!((-0.1..=0.1).contains(&m));
            assert!((r.scenario.plant.mass / r.scenario.model_params().mass - (1.0 + m)).abs() < 1e-12);
            // The controller and estimators are told the nominal inertia, the plant flies the other.
            let i = r.perturbation["ixx"];
            assert!(
                (r.scenario.plant_params().ixx / r.scenario.model_params().ixx - (1.0 + i)).abs() < 1e-12
            );
            assert_eq!(r.scenario.model_params().ixx, plant::Params::default().ixx);
            assert_eq!(r.scenario.duration, 2.0);
        }
    }

    #[test]
    fn a_changed_definition_changes_exactly_the_affected_ids() {
        let a = ids(FILE);
        // A third seed more: the old runs keep their ids, the new ones are new.
        let more = ids(&FILE.replace("count = 3", "count = 4"));
        assert_eq!(more.len(), a.len() / 3 * 4);
        assert!(a.iter().all(|id| more.contains(id)));
        // The spiral dropped: exactly the step's runs remain, with their ids.
        let step_only = ids(&FILE.replace(r#"["step", "spiral"]"#, r#"["step"]"#));
        assert_eq!(step_only, a[..a.len() / 2]);
        // The controllers' order swapped: the same set of ids.
        let mut swapped = ids(&FILE.replace(r#"["pida", "cascade"]"#, r#"["cascade", "pida"]"#));
        let mut sorted = a.clone();
        swapped.sort();
        sorted.sort();
        assert_eq!(swapped, sorted);
        // Another duration changes every id.
        let longer = ids(&FILE.replace("duration = 2.0", "duration = 3.0"));
        assert!(longer.iter().all(|id| !a.contains(id)));
    }

    #[test]
    fn sensor_noise_is_hidden_from_the_estimators_and_dropout_is_absolute() {
        let text = FILE.replace(
            "ixx = { list = [-0.05, 0.05] }",
            "sensor_noise = { list = [0.0, 1.0] }\ndropout = { list = [0.0, 0.3] }",
        );
        let p = Plan::from_toml_str(&text, "t.toml").unwrap();
        let nominal = plant::Params::default();
        for r in &p.runs {
            let (plant, model) = (r.scenario.plant_params(), r.scenario.model_params());
            let k = 1.0 + r.perturbation["sensor_noise"];
            assert!((plant.noise_rates / nominal.noise_rates - k).abs() < 1e-12);
            assert!((plant.noise_position / nominal.noise_position - k).abs() < 1e-12);
            assert_eq!(
                model.noise_rates, nominal.noise_rates,
                "the estimators are told the nominal σ"
            );
            let d = r.perturbation["dropout"];
            assert_eq!((plant.dropout_attitude, plant.dropout_position), (d, d));
        }
        let err = |t: &str| Plan::from_toml_str(t, "t.toml").unwrap_err().to_string();
        let e = err(&text.replace("[0.0, 0.3]", "[0.0, 1.5]"));
        assert!(e.contains("`perturb.dropout`") && e.contains("[0, 0.95]"), "{e}");
        let e = err(&text.replace("[0.0, 1.0]", "[-1.0, 1.0]"));
        assert!(e.contains("`perturb.sensor_noise`"), "{e}");
    }

    #[test]
    fn initial_offsets_move_the_true_start_and_not_the_believed_one() {
        let text = FILE.replace(
            "ixx = { list = [-0.05, 0.05] }",
            "initial_x = { list = [-2.0, 3.0] }\ninitial_yaw = { uniform = [-20.0, 20.0] }",
        );
        let p = Plan::from_toml_str(&text, "t.toml").unwrap();
        for r in &p.runs {
            let nominal = Scenario::load(&r.scenario.name).unwrap();
            let (truth, believed) = (r.scenario.initial_state(), r.scenario.believed_initial_state());
            let (dx, dyaw) = (r.perturbation["initial_x"], r.perturbation["initial_yaw"]);
            assert!((-20.0..=20.0).contains(&dyaw));
            assert_eq!(truth.x[0], nominal.initial.position[0] + dx);
            assert_eq!(
                truth.x[plant::state::PSI],
                (nominal.initial.attitude_deg[2] + dyaw).to_radians()
            );
            assert_eq!(
                believed,
                nominal.initial_state(),
                "the estimators start from the scenario's start"
            );
        }
        // Without initial offsets, no believed start is written: the ids of such runs are those
        // of earlier releases.
        let plain = Plan::from_toml_str(FILE, "t.toml").unwrap();
        assert!(plain.runs.iter().all(|r| r.scenario.model.initial.is_none()));
        let err = |t: &str| Plan::from_toml_str(t, "t.toml").unwrap_err().to_string();
        let e = err(&text.replace("[-2.0, 3.0]", "[-2.0, 3000.0]"));
        assert!(e.contains("`perturb.initial_x`") && e.contains("1000"), "{e}");
        let e = err(&text.replace("[-20.0, 20.0]", "[-20.0, 90.0]"));
        assert!(e.contains("`perturb.initial_yaw`") && e.contains("85"), "{e}");
    }

    #[test]
    fn bad_files_are_refused_naming_the_key() {
        let err = |text: &str| Plan::from_toml_str(text, "t.toml").unwrap_err().to_string();
        assert!(err(&FILE.replace("seeds =", "sedes =")).contains("sedes"));
        assert!(err(&FILE.replace(r#"["none", "ekf"]"#, "[]")).contains("`estimators`"));
        assert!(err(&FILE.replace(r#""ekf""#, r#""gps""#)).contains("`estimators[1]`"));
        assert!(err(&FILE.replace("ixx =", "colour =")).contains("`perturb.colour`"));
        let heavy = err(&FILE.replace("[-0.1, 0.1]", "[2.0, 2.0]"));
        assert!(heavy.contains("must exceed the hover thrust"), "{heavy}");
    }
}

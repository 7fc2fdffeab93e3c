//! `pida.fly` and the flight it returns.

use std::path::PathBuf;

use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::{PyKeyError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::value_error;

/// A finished flight: the samples as columns named like the CSV's, the metrics, the CSV itself.
#[pyclass(frozen, module = "pida._core")]
pub struct Flight {
    samples: Vec<sim::Sample>,
    columns: Vec<String>,
    data: Vec<Vec<f64>>,
    metrics: String,
}

impl Flight {
    fn of(samples: Vec<sim::Sample>, metrics: &sim::report::RunMetrics) -> Result<Self, String> {
        let (columns, data) = flight::fly::columns(&samples);
        let metrics = serde_json::to_string(metrics).map_err(|e| e.to_string())?;
        Ok(Self {
            samples,
            columns,
            data,
            metrics,
        })
    }
}

#[pymethods]
impl Flight {
    /// The column names, in the CSV's order (`t [s]`, `true x [m]`, …).
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.columns.clone()
    }

    /// One column as a NumPy array (NaN where the CSV's field is empty).
    fn __getitem__<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let i = self.columns.iter().position(|c| c == name).ok_or_else(|| {
            PyKeyError::new_err(format!(
                "no column `{name}`; the columns are the CSV's: {}",
                self.columns.join(", ")
            ))
        })?;
        Ok(self.data[i].clone().into_pyarray(py))
    }

    /// Every column as a dict of NumPy arrays.
    #[getter]
    fn samples<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (name, col) in self.columns.iter().zip(&self.data) {
            d.set_item(name, col.clone().into_pyarray(py))?;
        }
        Ok(d)
    }

    /// The flight's metrics (what `<scenario>_metrics.json` holds) as a dict.
    #[getter]
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py.import("json")?.call_method1("loads", (self.metrics.as_str(),))
    }

    /// Writes the CSV `pida fly` writes (byte for byte), through a temporary file renamed into
    /// place when complete.
    fn to_csv(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let files = flight::output::Files {
            every: 1,
            gzip: false,
            mcap_per_flight: false,
        };
        py.detach(|| flight::fly::write_csv(&path, &self.samples, files))
            .map_err(value_error)
    }

    /// Steps flown plus the initial sample.
    fn __len__(&self) -> usize {
        self.samples.len()
    }
}

/// A scenario from a name, a TOML file's path or a dict (the TOML file's keys), validated as a file
/// is (errors name the key).
pub(crate) fn scenario_of(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<scenario::Scenario> {
    if let Ok(name) = v.extract::<PathBuf>() {
        let name = name.to_string_lossy().into_owned();
        return scenario::Scenario::load(&name).map_err(value_error);
    }
    let text = toml_of(py, v, "scenario")?;
    scenario::Scenario::from_toml_str(&text, "<scenario dict>").map_err(value_error)
}

/// A dict as the TOML text of a file with its keys (through JSON, which every value of a scenario
/// or gains file is).
fn toml_of(py: Python<'_>, v: &Bound<'_, PyAny>, what: &str) -> PyResult<String> {
    if v.cast::<PyDict>().is_err() {
        return Err(PyValueError::new_err(format!(
            "{what}: a name, a path or a dict, not {}",
            v.get_type().name()?
        )));
    }
    let json: String = py.import("json")?.call_method1("dumps", (v,))?.extract()?;
    let value: toml::Value = serde_json::from_str(&json).map_err(|e| value_error(format!("{what}: {e}")))?;
    toml::to_string(&value).map_err(|e| value_error(format!("{what}: {e}")))
}

/// The controller's gains: the shipped ones of `kind`, a gains file, or a dict of a file's keys.
pub(crate) fn gains_of(
    py: Python<'_>,
    kind: Option<controller::ControllerKind>,
    gains: Option<&Bound<'_, PyAny>>,
) -> PyResult<(controller::ControllerGains, String)> {
    match gains {
        None => flight::load_controller(kind, None).map_err(|e| value_error(format!("{e:#}"))),
        Some(g) if g.cast::<PyDict>().is_ok() => {
            let text = toml_of(py, g, "gains")?;
            let g = controller::ControllerGains::from_toml_str(&text, "<gains dict>").map_err(value_error)?;
            if let Some(k) = kind
                && k != g.kind()
            {
                return Err(PyValueError::new_err(format!(
                    "controller `{}` but the gains are of controller `{}`",
                    k.name(),
                    g.kind().name()
                )));
            }
            Ok((g, "gains".to_owned()))
        }
        Some(g) => {
            let p: PathBuf = g.extract()?;
            flight::load_controller(kind, Some(&p)).map_err(|e| value_error(format!("{e:#}")))
        }
    }
}

/// A component argument: one of ours by name, or a Python object.
enum Choice<'py> {
    Named(Option<String>),
    Object(Bound<'py, PyAny>),
}

fn choice<'py>(v: Option<&Bound<'py, PyAny>>) -> Choice<'py> {
    match v {
        None => Choice::Named(None),
        Some(v) if v.is_none() => Choice::Named(None),
        Some(v) => match v.extract::<String>() {
            Ok(s) => Choice::Named(Some(s)),
            Err(_) => Choice::Object(v.clone()),
        },
    }
}

/// Flies `scenario` (a built-in name, a TOML file or a dict) in this process, as `pida fly` does;
/// `controller` and `estimator` are names of the line-up or Python objects (docs/python.md).
#[pyfunction]
#[pyo3(signature = (scenario, controller=None, estimator=None, seed=None, transport="in-process", gains=None, airframe=None, fmu=None))]
#[allow(clippy::too_many_arguments)] // Python keyword arguments, each with its default
pub fn fly(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    controller: Option<&Bound<'_, PyAny>>,
    estimator: Option<&Bound<'_, PyAny>>,
    seed: Option<u64>,
    transport: &str,
    gains: Option<&Bound<'_, PyAny>>,
    airframe: Option<&str>,
    fmu: Option<PathBuf>,
) -> PyResult<Flight> {
    let (ctl, est) = (choice(controller), choice(estimator));
    let kind = match &ctl {
        Choice::Named(n) => n
            .as_deref()
            .map(str::parse::<controller::ControllerKind>)
            .transpose()
            .map_err(value_error)?,
        Choice::Object(_) => None,
    };
    let kind_of_estimator: sim::EstimatorKind = match &est {
        Choice::Named(n) => n.as_deref().unwrap_or("none").parse().map_err(value_error)?,
        Choice::Object(_) => sim::EstimatorKind::None,
    };
    let transport = match transport {
        "in-process" => flight::Transport::InProcess,
        "zenoh" => flight::Transport::Zenoh,
        other => {
            return Err(PyValueError::new_err(format!(
                "unknown transport `{other}`: in-process or zenoh"
            )));
        }
    };
    let mut sc = scenario_of(py, scenario)?;
    if let Some(a) = airframe {
        let af = scenario::Airframe::load(a).map_err(value_error)?;
        let name = format!("{}-{}", sc.name, af.name);
        sc = sc.with_airframe(&af, "airframe=").map_err(value_error)?;
        sc.name = name;
    }
    let (g, label) = gains_of(py, kind, gains)?;
    let seed = seed.unwrap_or(sc.seed);
    if matches!(ctl, Choice::Object(_)) || matches!(est, Choice::Object(_)) {
        if transport != flight::Transport::InProcess || fmu.is_some() {
            return Err(PyValueError::new_err(
                "a Python component flies in process here; over zenoh, serve the same object with \
                 pida.peer.serve (docs/python.md)",
            ));
        }
        return fly_with_objects(py, &sc, &g, seed, kind_of_estimator, ctl, est);
    }
    let estimator = kind_of_estimator;
    py.detach(move || -> Result<Flight, String> {
        // The label the metrics carry, as `pida fly` gives it (`cascade+ekf`).
        let (_, label) = flight::results::names(&sc, flight::results::Who::new(&g, &label), estimator);
        let lockstep = flight::LockstepArgs {
            transport,
            fmu,
            ..Default::default()
        };
        let spec = flight::FlightSpec {
            scenario: &sc,
            gains: &g,
            label: &label,
            seed,
            estimator,
            lockstep: &lockstep,
        };
        let f = flight::fly::fly(&spec, flight::Sinks::default()).map_err(|e| format!("{e:#}"))?;
        Flight::of(f.samples, &f.metrics)
    })
    .map_err(PyValueError::new_err)
}

/// The in-process loop with a Python controller, estimator or both (the GIL held: the loop calls
/// into Python every step).
fn fly_with_objects(
    py: Python<'_>,
    sc: &scenario::Scenario,
    g: &controller::ControllerGains,
    seed: u64,
    estimator: sim::EstimatorKind,
    ctl: Choice<'_>,
    est: Choice<'_>,
) -> PyResult<Flight> {
    use crate::components::{Controller, Estimator, Failure, PyController, PyEstimator, call_setup};
    let setup = bridge::Setup::new(sc, g, seed, estimator);
    let failure = Failure::default();
    let mut names = Vec::new();
    let e = match est {
        Choice::Object(o) => {
            names.push(o.get_type().name()?.to_string());
            let o = o.unbind();
            call_setup(py, &o, &setup)?;
            Estimator::Python(PyEstimator::new(py, o, failure.clone())?)
        }
        Choice::Named(_) => Estimator::Ours(Box::new(sim::EstimatorSlot::new(sc, seed, estimator))),
    };
    let c = match ctl {
        Choice::Object(o) => {
            names.insert(0, o.get_type().name()?.to_string());
            let o = o.unbind();
            call_setup(py, &o, &setup)?;
            Controller::Python(PyController::new(py, o, failure.clone())?)
        }
        Choice::Named(_) => Controller::Ours(Box::new(
            sim::ControllerSlot::new(sc, g, estimator).with_planned_swaps(sc),
        )),
    };
    let mut episode = sim::Episode::with_components(sc, seed, e, c).map_err(value_error)?;
    let mut samples = Vec::with_capacity(sc.steps() as usize + 1);
    let end = episode.run_unless(failure.flag(), |s| samples.push(*s));
    if let Some(err) = failure.take() {
        let k = samples.len().saturating_sub(1);
        let note = PyValueError::new_err(format!("a Python component failed at step {k} of {}", sc.name));
        err.set_cause(py, Some(note));
        return Err(err);
    }
    let _ = end;
    let metrics = sim::report::metrics(sc, &names.join("+"), seed, &samples);
    Flight::of(samples, &metrics).map_err(PyValueError::new_err)
}

/// The setup a component's `setup()` is handed (what the zenoh welcome carries): the scenario,
/// seed, gains, estimator, plant parameters, x₀, period and steps.
#[pyfunction]
#[pyo3(signature = (scenario, controller=None, seed=None, estimator="none", gains=None))]
pub fn setup_of<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    controller: Option<&str>,
    seed: Option<u64>,
    estimator: &str,
    gains: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let kind = controller
        .map(str::parse::<controller::ControllerKind>)
        .transpose()
        .map_err(value_error)?;
    let sc = scenario_of(py, scenario)?;
    let (g, _) = gains_of(py, kind, gains)?;
    let estimator: sim::EstimatorKind = estimator.parse().map_err(value_error)?;
    let setup = bridge::Setup::new(&sc, &g, seed.unwrap_or(sc.seed), estimator);
    crate::components::to_py(py, &setup)
}

/// The built-in scenarios' names.
#[pyfunction]
pub fn scenarios() -> Vec<&'static str> {
    scenario::BUILTIN
        .iter()
        .chain(scenario::BENCH.iter())
        .map(|(n, _)| *n)
        .collect()
}

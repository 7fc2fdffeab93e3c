//! Controllers and estimators written in Python, in the in-process loop.
//!
//! A Python object with the documented method (`control(setpoint, estimate)`,
//! `estimate(measurement, applied_thrust)`; docs/python.md) fills a slot of `sim::Episode` through
//! the same component traits the Rust line-up implements. What it is handed is what the zenoh
//! protocol's step message carries, in the same shape (`setpoint` and `measurement` as the JSON
//! objects of docs/protocol.md, made by the same serde definitions through `pythonize`, the
//! estimate as a list of 12 floats), and what it returns is read by the same serde definitions as
//! the coordinator reads a peer's answer; so the very object served by `pida.peer` over zenoh
//! flies the same flight, bit for bit.
//!
//! A component cannot return an error through the traits (a step always has an answer), so a
//! Python exception, or an answer the protocol would refuse, is kept here, the run is stopped
//! before its next step through the episode's stop flag, and the exception is raised once the
//! loop has returned.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use controller::Setpoint;
use plant::{Measurement, State};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use sim::{
    CommandRecord, ControllerComponent, ControllerSlot, Decision, EstimatorComponent, EstimatorSlot, Health,
    ParameterEstimate,
};

/// What a failing Python component leaves for the caller: the first error, and the flag that stops
/// the episode before its next step.
#[derive(Clone, Default)]
pub struct Failure {
    stop: Arc<AtomicBool>,
    first: Arc<Mutex<Option<PyErr>>>,
}

impl Failure {
    /// The flag `sim::Episode::run_unless` looks at.
    pub fn flag(&self) -> &AtomicBool {
        &self.stop
    }

    fn set(&self, e: PyErr) {
        if let Ok(mut first) = self.first.lock() {
            first.get_or_insert(e);
        }
        self.stop.store(true, Ordering::Relaxed);
    }

    /// The error a component raised, if one did.
    pub fn take(&self) -> Option<PyErr> {
        self.first.lock().ok().and_then(|mut f| f.take())
    }
}

/// `v` as the Python objects `json.loads` makes of its JSON (dicts, lists, floats, None): through
/// `serde_json::Value`, because `pythonize` makes a tuple of a fixed-size array, and the object a
/// peer is handed over zenoh has lists.
pub fn to_py<'py>(py: Python<'py>, v: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let v = serde_json::to_value(v).map_err(|e| PyValueError::new_err(e.to_string()))?;
    pythonize::pythonize(py, &v).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Calls `setup(setup)` on `obj` when it has the method: the run's setup as the zenoh welcome
/// carries it (`bridge::Setup`: scenario, seed, gains, estimator, plant parameters, x₀, period,
/// steps).
pub fn call_setup(py: Python<'_>, obj: &Py<PyAny>, setup: &bridge::Setup) -> PyResult<()> {
    let o = obj.bind(py);
    if o.hasattr("setup")? {
        o.call_method1("setup", (to_py(py, setup)?,))?;
    }
    Ok(())
}

/// A Python object with `control(setpoint, estimate)` as the controller.
pub struct PyController {
    obj: Py<PyAny>,
    failure: Failure,
}

impl PyController {
    /// `obj` must have a callable `control`.
    pub fn new(py: Python<'_>, obj: Py<PyAny>, failure: Failure) -> PyResult<Self> {
        require(py, &obj, "control", "control(setpoint, estimate)")?;
        Ok(Self { obj, failure })
    }

    fn decide(&self, py: Python<'_>, k: u64, sp: &Setpoint, x: &State) -> PyResult<Decision> {
        let setpoint = to_py(py, sp)?;
        let estimate: Vec<f64> = x.x.iter().copied().collect();
        let out = self.obj.bind(py).call_method1("control", (setpoint, estimate))?;
        let (thrust, record) = match out.extract::<(Bound<'_, PyAny>, Bound<'_, PyAny>)>() {
            Ok((t, r)) if !is_number(&t) => (t, Some(r)),
            _ => (out, None),
        };
        let thrust: Vec<f64> = thrust.extract().map_err(|_| {
            PyValueError::new_err(format!(
                "control() at step {k} must return 4 rotor thrusts (F1..F4, N) or (thrusts, record)"
            ))
        })?;
        let thrust = finite_array::<4>(&thrust, "thrust", k)?;
        let command = match record {
            None => None,
            Some(r) if r.is_none() => None,
            Some(r) => Some(pythonize::depythonize::<CommandRecord>(&r).map_err(|e| {
                PyValueError::new_err(format!(
                    "control() at step {k}: the record is {{wrench: 4 numbers, attitude_ref: 3, saturated: bool}}: {e}"
                ))
            })?),
        };
        Ok(Decision { thrust, command })
    }
}

impl ControllerComponent for PyController {
    /// Calls `adapt([mass, roll_bias])` when the object has it (as `pida.peer` does with the
    /// parameters an x̂ message carries).
    fn adapt(&mut self, p: &ParameterEstimate) {
        Python::attach(|py| {
            let o = self.obj.bind(py);
            let r = o.hasattr("adapt").and_then(|has| {
                if has {
                    o.call_method1("adapt", (vec![p.mass, p.roll_bias],)).map(|_| ())
                } else {
                    Ok(())
                }
            });
            if let Err(e) = r {
                self.failure.set(e);
            }
        });
    }

    fn control(&mut self, k: u64, _t: f64, setpoint: &Setpoint, estimate: &State) -> Decision {
        Python::attach(|py| match self.decide(py, k, setpoint, estimate) {
            Ok(d) => d,
            Err(e) => {
                self.failure.set(e);
                // Never applied: the stop flag ends the run before the plant's next step.
                Decision {
                    thrust: [f64::NAN; 4],
                    command: None,
                }
            }
        })
    }
}

/// A Python object with `estimate(measurement, applied_thrust)` as the estimator.
pub struct PyEstimator {
    obj: Py<PyAny>,
    failure: Failure,
    last: Option<Answer>,
}

/// What an estimator answered at one step, beside x̂.
#[derive(Clone, Copy)]
struct Answer {
    sigma: Option<[f64; 12]>,
    parameters: Option<ParameterEstimate>,
    health: Option<Health>,
}

impl PyEstimator {
    /// `obj` must have a callable `estimate`.
    pub fn new(py: Python<'_>, obj: Py<PyAny>, failure: Failure) -> PyResult<Self> {
        require(py, &obj, "estimate", "estimate(measurement, applied_thrust)")?;
        Ok(Self {
            obj,
            failure,
            last: None,
        })
    }

    fn answer(
        &self,
        py: Python<'_>,
        k: u64,
        m: &Measurement,
        applied: &[f64; 4],
    ) -> PyResult<(State, Answer)> {
        let y = to_py(py, m)?;
        let out = self
            .obj
            .bind(py)
            .call_method1("estimate", (y, applied.to_vec()))?;
        let field = |name: &str| -> PyResult<Option<Bound<'_, PyAny>>> {
            match out.cast::<PyDict>() {
                Ok(d) => Ok(d.get_item(name)?.filter(|v| !v.is_none())),
                Err(_) => Ok(None),
            }
        };
        let (x, sigma, parameters, health) = if out.cast::<PyDict>().is_ok() {
            (
                field("estimate")?.ok_or_else(|| {
                    PyValueError::new_err(format!(
                        "estimate() at step {k} returned a dict without `estimate`"
                    ))
                })?,
                field("sigma")?,
                field("parameters")?,
                field("health")?,
            )
        } else {
            (out.clone(), None, None, None)
        };
        let numbers = |v: &Bound<'_, PyAny>, what: &str, n: usize| -> PyResult<Vec<f64>> {
            v.extract::<Vec<f64>>().map_err(|_| {
                PyValueError::new_err(format!("estimate() at step {k}: `{what}` must be {n} numbers"))
            })
        };
        let x = finite_array::<12>(&numbers(&x, "estimate", 12)?, "estimate", k)?;
        let sigma = match sigma {
            None => None,
            Some(s) => {
                let s = finite_array::<12>(&numbers(&s, "sigma", 12)?, "sigma", k)?;
                bridge::protocol::check_sigma(&s, k).map_err(PyValueError::new_err)?;
                Some(s)
            }
        };
        let parameters = match parameters {
            None => None,
            Some(p) => {
                let [mass, roll_bias] = finite_array::<2>(&numbers(&p, "parameters", 2)?, "parameters", k)?;
                Some(ParameterEstimate { mass, roll_bias })
            }
        };
        let health = match health {
            None => None,
            Some(h) => Some(pythonize::depythonize::<Health>(&h).map_err(|_| {
                PyValueError::new_err(format!(
                    "estimate() at step {k}: `health` is \"consistent\" or \"diverged\""
                ))
            })?),
        };
        let mut state = State::hover(0.0, 0.0, 0.0, 0.0);
        state.x.copy_from_slice(&x);
        Ok((
            state,
            Answer {
                sigma,
                parameters,
                health,
            },
        ))
    }
}

impl EstimatorComponent for PyEstimator {
    fn estimate(&mut self, k: u64, m: &Measurement, applied: &[f64; 4]) -> State {
        Python::attach(|py| match self.answer(py, k, m, applied) {
            Ok((x, a)) => {
                self.last = Some(a);
                x
            }
            Err(e) => {
                self.failure.set(e);
                self.last = None;
                let mut x = State::hover(0.0, 0.0, 0.0, 0.0);
                x.x.fill(f64::NAN);
                x
            }
        })
    }
    fn parameters(&self) -> Option<ParameterEstimate> {
        self.last.and_then(|a| a.parameters)
    }
    fn sigma(&self) -> Option<[f64; 12]> {
        self.last.and_then(|a| a.sigma)
    }
    fn health(&self) -> Option<Health> {
        self.last.and_then(|a| a.health)
    }
}

/// The estimator slot: one of ours or a Python object.
pub enum Estimator {
    /// One of the workspace's estimators.
    Ours(Box<EstimatorSlot>),
    /// A Python object.
    Python(PyEstimator),
}

impl EstimatorComponent for Estimator {
    fn estimate(&mut self, k: u64, m: &Measurement, u: &[f64; 4]) -> State {
        match self {
            Self::Ours(s) => s.estimate(k, m, u),
            Self::Python(p) => p.estimate(k, m, u),
        }
    }
    fn parameters(&self) -> Option<ParameterEstimate> {
        match self {
            Self::Ours(s) => s.parameters(),
            Self::Python(p) => p.parameters(),
        }
    }
    fn sigma(&self) -> Option<[f64; 12]> {
        match self {
            Self::Ours(s) => s.sigma(),
            Self::Python(p) => p.sigma(),
        }
    }
    fn health(&self) -> Option<Health> {
        match self {
            Self::Ours(s) => s.health(),
            Self::Python(p) => p.health(),
        }
    }
}

/// The controller slot: one of ours or a Python object.
pub enum Controller {
    /// One of the line-up.
    Ours(Box<ControllerSlot>),
    /// A Python object.
    Python(PyController),
}

impl ControllerComponent for Controller {
    fn control(&mut self, k: u64, t: f64, sp: &Setpoint, x: &State) -> Decision {
        match self {
            Self::Ours(s) => s.control(k, t, sp, x),
            Self::Python(p) => p.control(k, t, sp, x),
        }
    }
    fn adapt(&mut self, p: &ParameterEstimate) {
        match self {
            Self::Ours(s) => s.adapt(p),
            Self::Python(c) => c.adapt(p),
        }
    }
}

fn require(py: Python<'_>, obj: &Py<PyAny>, method: &str, signature: &str) -> PyResult<()> {
    let o = obj.bind(py);
    if o.hasattr(method)? && o.getattr(method)?.is_callable() {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "a component object needs a method {signature} (docs/python.md); {} has none",
            o.get_type().name()?
        )))
    }
}

fn is_number(v: &Bound<'_, PyAny>) -> bool {
    v.extract::<f64>().is_ok()
}

/// `v` as N finite numbers: JSON, and so the protocol, carries no NaN or infinity, and a peer
/// answering one is refused; the same answer in process is refused the same way.
fn finite_array<const N: usize>(v: &[f64], what: &str, k: u64) -> PyResult<[f64; N]> {
    let a = <[f64; N]>::try_from(v).map_err(|_| {
        PyValueError::new_err(format!("step {k}: `{what}` must be {N} numbers, got {}", v.len()))
    })?;
    if let Some(i) = a.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "step {k}: `{what}`[{i}] = {} is not finite",
            a[i]
        )));
    }
    Ok(a)
}

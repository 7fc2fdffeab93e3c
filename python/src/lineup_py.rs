//! The line-up one step at a time: `pida.Controller` and `pida.Estimator` are this workspace's
//! controllers and estimators with the very methods a component written in Python has
//! (`control(setpoint, estimate)`, `estimate(measurement, applied_thrust)`), so they slot into
//! `pida.fly` and `pida.peer.serve` like any Python object, and a user can call them from a loop
//! of their own. They take and return what the protocol's messages carry, read and written by the
//! same serde definitions (`pythonize`), and keep their own step counter k (t = k·h).

use controller::Setpoint;
use plant::{Measurement, State};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use sim::{ControllerComponent, ControllerSlot, EstimatorComponent, EstimatorKind, EstimatorSlot};

use crate::components::to_py;
use crate::flight_py::{gains_of, scenario_of};
use crate::value_error;

fn state_of(x: Vec<f64>, what: &str) -> PyResult<State> {
    if x.len() != 12 {
        return Err(PyValueError::new_err(format!(
            "{what}: 12 states (x, y, z, u, v, w, phi, theta, psi, p, q, r), got {}",
            x.len()
        )));
    }
    let mut s = State::hover(0.0, 0.0, 0.0, 0.0);
    s.x.copy_from_slice(&x);
    Ok(s)
}

/// A controller of the line-up, one step at a time.
#[pyclass(module = "pida._core")]
pub struct Controller {
    slot: std::sync::Mutex<ControllerSlot>,
    k: u64,
    period: f64,
}

#[pymethods]
impl Controller {
    /// `name` (`pida`, `cascade`, `se3`) with its shipped gains or `gains` (a file or a dict), for
    /// `scenario`'s airframe and period, told that `estimator` feeds it (it takes the estimate's
    /// velocity from a filter that estimates it, its own observer otherwise).
    #[new]
    #[pyo3(signature = (name="pida", scenario=None, gains=None, estimator="none"))]
    fn new(
        py: Python<'_>,
        name: &str,
        scenario: Option<&Bound<'_, PyAny>>,
        gains: Option<&Bound<'_, PyAny>>,
        estimator: &str,
    ) -> PyResult<Self> {
        let kind: controller::ControllerKind = name.parse().map_err(value_error)?;
        let sc = scenario_or_hover(py, scenario)?;
        let (g, _) = gains_of(py, Some(kind), gains)?;
        let e: EstimatorKind = estimator.parse().map_err(value_error)?;
        Ok(Self {
            slot: std::sync::Mutex::new(ControllerSlot::new(&sc, &g, e).with_planned_swaps(&sc)),
            k: 0,
            period: sc.period,
        })
    }

    /// u_k for r_k = `setpoint` (the dict of the protocol's `r` message) and x̂_k = `estimate`:
    /// (the four rotor thrusts, N, the law's record).
    fn control<'py>(
        &mut self,
        py: Python<'py>,
        setpoint: &Bound<'py, PyAny>,
        estimate: Vec<f64>,
    ) -> PyResult<(Vec<f64>, Bound<'py, PyAny>)> {
        let sp: Setpoint =
            pythonize::depythonize(setpoint).map_err(|e| PyValueError::new_err(format!("setpoint: {e}")))?;
        let x = state_of(estimate, "estimate")?;
        let (k, t) = (self.k, self.k as f64 * self.period);
        let d = slot(&mut self.slot).control(k, t, &sp, &x);
        self.k += 1;
        let record = match d.command {
            Some(c) => to_py(py, &c)?,
            None => py.None().into_bound(py),
        };
        Ok((d.thrust.to_vec(), record))
    }

    /// Takes the estimator's parameters ([mass kg, roll bias rad/s²]) before the next `control`.
    fn adapt(&mut self, parameters: [f64; 2]) {
        let [mass, roll_bias] = parameters;
        slot(&mut self.slot).adapt(&sim::ParameterEstimate { mass, roll_bias });
    }

    /// The controller's whole memory (and its step counter) as bytes.
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let s = self
            .slot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        counted(py, self.k, s.snapshot())
    }

    /// Restores a [`Controller.snapshot`] of a controller built alike.
    fn restore(&mut self, bytes: &[u8]) -> PyResult<()> {
        self.k = restore_counted(bytes, |rest| slot(&mut self.slot).restore(rest))?;
        Ok(())
    }
}

/// An estimator of the line-up, one step at a time.
#[pyclass(module = "pida._core")]
pub struct Estimator {
    slot: std::sync::Mutex<EstimatorSlot>,
    k: u64,
}

#[pymethods]
impl Estimator {
    /// `name` (`none`, `kf`, `ekf`, `ekf-params`, `ekf-classic`, `pf`, `gf`, `gf-params`) for
    /// `scenario` (its model, x₀, sensors, period), its own draws from `seed` (default the
    /// scenario's), as in a flight.
    #[new]
    #[pyo3(signature = (name="ekf", scenario=None, seed=None))]
    fn new(
        py: Python<'_>,
        name: &str,
        scenario: Option<&Bound<'_, PyAny>>,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        let kind: EstimatorKind = name.parse().map_err(value_error)?;
        let sc = scenario_or_hover(py, scenario)?;
        let seed = seed.unwrap_or(sc.seed);
        Ok(Self {
            slot: std::sync::Mutex::new(EstimatorSlot::new(&sc, seed, kind)),
            k: 0,
        })
    }

    /// x̂_k from y_k = `measurement` (the dict of the protocol's `y` message) and the thrust the
    /// plant applied over the last period: a dict with `estimate` and, when this estimator states
    /// them, `sigma`, `parameters` and `health`.
    fn estimate<'py>(
        &mut self,
        py: Python<'py>,
        measurement: &Bound<'py, PyAny>,
        applied_thrust: [f64; 4],
    ) -> PyResult<Bound<'py, PyDict>> {
        let m: Measurement = pythonize::depythonize(measurement)
            .map_err(|e| PyValueError::new_err(format!("measurement: {e}")))?;
        let s = slot(&mut self.slot);
        let x = s.estimate(self.k, &m, &applied_thrust);
        self.k += 1;
        let d = PyDict::new(py);
        d.set_item("estimate", x.x.iter().copied().collect::<Vec<f64>>())?;
        if let Some(sigma) = s.sigma() {
            d.set_item("sigma", sigma.to_vec())?;
        }
        if let Some(p) = s.parameters() {
            d.set_item("parameters", vec![p.mass, p.roll_bias])?;
        }
        if let Some(h) = s.health() {
            d.set_item("health", h.name())?;
        }
        Ok(d)
    }

    /// The estimator's whole memory (and its step counter) as bytes.
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let s = self
            .slot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        counted(py, self.k, s.snapshot())
    }

    /// Restores an [`Estimator.snapshot`] of an estimator built alike.
    fn restore(&mut self, bytes: &[u8]) -> PyResult<()> {
        self.k = restore_counted(bytes, |rest| slot(&mut self.slot).restore(rest))?;
        Ok(())
    }
}

fn scenario_or_hover(py: Python<'_>, v: Option<&Bound<'_, PyAny>>) -> PyResult<scenario::Scenario> {
    match v {
        Some(v) => scenario_of(py, v),
        None => scenario::Scenario::load("hover").map_err(value_error),
    }
}

/// The slot without locking (a `&mut` proves no one else holds it). The mutex is only there
/// because a Python class must be shareable between threads and the estimators' boxed models are
/// `Send`, not `Sync`.
fn slot<T>(m: &mut std::sync::Mutex<T>) -> &mut T {
    m.get_mut().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A component's snapshot behind its step counter (8 bytes, little-endian).
fn counted<'py>(py: Python<'py>, k: u64, snapshot: Option<Vec<u8>>) -> PyResult<Bound<'py, PyBytes>> {
    let mut bytes = k.to_le_bytes().to_vec();
    bytes.extend(snapshot.ok_or_else(|| PyValueError::new_err("this component takes no snapshots"))?);
    Ok(PyBytes::new(py, &bytes))
}

/// Restores [`counted`]'s bytes through `restore`; returns the step counter they hold.
fn restore_counted<E: std::fmt::Display>(
    bytes: &[u8],
    restore: impl FnOnce(&[u8]) -> Result<(), E>,
) -> PyResult<u64> {
    let (k, rest) = bytes
        .split_first_chunk::<8>()
        .ok_or_else(|| PyValueError::new_err("not a snapshot of this component"))?;
    restore(rest).map_err(value_error)?;
    Ok(u64::from_le_bytes(*k))
}

/// The linear analysis `pida stability` writes (`stability.json`), as a dict: `controller` and its
/// shipped gains or `gains` (a file or a dict), at `at` (`hover`, a TOML file with an `[initial]`
/// table, or 12 states).
#[pyfunction]
#[pyo3(signature = (controller=None, gains=None, at=None))]
pub fn stability<'py>(
    py: Python<'py>,
    controller: Option<&str>,
    gains: Option<&Bound<'py, PyAny>>,
    at: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let kind = controller
        .map(str::parse::<controller::ControllerKind>)
        .transpose()
        .map_err(value_error)?;
    let (g, _) = gains_of(py, kind, gains)?;
    let (name, state) = match at {
        None => ("hover".to_owned(), None),
        Some(v) => match v.extract::<String>() {
            Ok(s) => (s, None),
            Err(_) => ("state".to_owned(), Some(state_of(v.extract()?, "at")?)),
        },
    };
    let v = py
        .detach(|| flight::stability::analysis(&g, &name, state))
        .map_err(|e| value_error(format!("{e:#}")))?;
    pythonize::pythonize(py, &v).map_err(|e| PyValueError::new_err(e.to_string()))
}

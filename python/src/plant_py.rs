//! `pida.Plant`: the plant alone, one step at a time.

use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::value_error;

/// The quadcopter plant alone, one step at a time (docs/plant.md): parameters, state, time, the
/// seeded disturbance and sensors.
#[pyclass(module = "pida._core")]
pub struct Plant {
    inner: plant::Plant,
}

/// `overrides` (a dict of plant parameters) over `base`, checked; errors name the key.
fn params_over(
    py: Python<'_>,
    base: &plant::Params,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<plant::Params> {
    let mut v = serde_json::to_value(base).map_err(value_error)?;
    if let Some(d) = overrides {
        let text: String = py.import("json")?.call_method1("dumps", (d,))?.extract()?;
        let extra: serde_json::Value = serde_json::from_str(&text).map_err(value_error)?;
        if let (Some(obj), Some(add)) = (v.as_object_mut(), extra.as_object()) {
            for (k, x) in add {
                obj.insert(k.clone(), x.clone());
            }
        }
    }
    let p: plant::Params =
        serde_json::from_value(v).map_err(|e| value_error(format!("plant parameters: {e}")))?;
    p.validate().map_err(value_error)?;
    Ok(p)
}

fn four(thrust: Vec<f64>) -> PyResult<[f64; 4]> {
    <[f64; 4]>::try_from(thrust.as_slice()).map_err(|_| {
        PyValueError::new_err(format!(
            "thrust must be 4 values (F1..F4, N), got {}",
            thrust.len()
        ))
    })
}

#[pymethods]
impl Plant {
    /// A plant with the paper's parameters (or an `airframe`'s) and `params` over them, at `state`
    /// (12 values: x, y, z, u, v, w, φ, θ, ψ, p, q, r; default: level at rest at 50 m), every
    /// random draw from `seed`.
    #[new]
    #[pyo3(signature = (params=None, state=None, seed=1, airframe=None))]
    fn new(
        py: Python<'_>,
        params: Option<&Bound<'_, PyDict>>,
        state: Option<Vec<f64>>,
        seed: u64,
        airframe: Option<&str>,
    ) -> PyResult<Self> {
        let base = match airframe {
            None => plant::Params::default(),
            Some(a) => scenario::Airframe::load(a)
                .and_then(|af| af.apply(&plant::Params::default(), a))
                .map_err(value_error)?,
        };
        let p = params_over(py, &base, params)?;
        let s = match state {
            None => plant::State::hover(0.0, 0.0, 50.0, 0.0),
            Some(v) => state_of(&v)?,
        };
        Ok(Self {
            inner: plant::Plant::new(p, s, seed).map_err(value_error)?,
        })
    }

    /// Advances by `h` seconds with the rotor thrusts `thrust` (F1..F4, N) held. A refused step
    /// (NaN thrust, a step too long, the Euler singularity) raises and changes nothing.
    #[pyo3(signature = (thrust, h=0.001))]
    fn step(&mut self, thrust: Vec<f64>, h: f64) -> PyResult<()> {
        self.inner.step(four(thrust)?, h).map_err(value_error)
    }

    /// One sample of every sensor (docs/plant.md): a dict, `None` where a group dropped out.
    fn measure<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = self.inner.measure();
        let d = PyDict::new(py);
        d.set_item("attitude", m.attitude.map(|a| a.to_vec()))?;
        d.set_item("rates", m.rates.map(|a| a.to_vec()))?;
        d.set_item("altitude", m.altitude)?;
        d.set_item("position", m.position.map(|a| a.to_vec()))?;
        d.set_item("taken", m.taken)?;
        Ok(d)
    }

    /// The true state (12 values, NumPy).
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner
            .state()
            .x
            .iter()
            .copied()
            .collect::<Vec<f64>>()
            .into_pyarray(py)
    }

    #[setter(state)]
    fn set_state(&mut self, v: Vec<f64>) -> PyResult<()> {
        self.inner.set_state(state_of(&v)?).map_err(value_error)
    }

    /// Simulation time, s.
    #[getter]
    fn time(&self) -> f64 {
        self.inner.time()
    }

    /// The thrusts applied over the last step (after saturation; the mean with motor lag), N.
    #[getter]
    fn applied_thrust(&self) -> [f64; 4] {
        self.inner.applied_thrust()
    }

    /// Rotor speeds, rad/s.
    #[getter]
    fn rotor_speeds(&self) -> [f64; 4] {
        self.inner.rotor_speeds()
    }

    /// The battery's state of charge (1 without a battery).
    #[getter]
    fn state_of_charge(&self) -> f64 {
        self.inner.state_of_charge()
    }

    /// The rotor thrust that holds hover, N.
    #[getter]
    fn hover_thrust(&self) -> f64 {
        self.inner.params().hover_thrust_per_rotor()
    }

    /// The parameters in use, as a dict.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let text = serde_json::to_string(self.inner.params()).map_err(value_error)?;
        py.import("json")?.call_method1("loads", (text,))
    }

    /// Everything that affects the future, as bytes: [`Plant.restore`] continues it bit for bit.
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let bytes = serde_json::to_vec(&self.inner).map_err(value_error)?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// A plant from [`Plant.snapshot`]'s bytes.
    #[staticmethod]
    fn restore(snapshot: &[u8]) -> PyResult<Self> {
        if snapshot.len() > 64 << 20 {
            return Err(PyValueError::new_err(
                "a plant snapshot is far smaller than 64 MiB",
            ));
        }
        let inner: plant::Plant = serde_json::from_slice(snapshot)
            .map_err(|e| value_error(format!("not a plant snapshot: {e}")))?;
        inner.params().validate().map_err(value_error)?;
        Ok(Self { inner })
    }
}

fn state_of(v: &[f64]) -> PyResult<plant::State> {
    if v.len() != 12 {
        return Err(PyValueError::new_err(format!(
            "a state is 12 values (x, y, z, u, v, w, phi, theta, psi, p, q, r), got {}",
            v.len()
        )));
    }
    let mut s = plant::State::hover(0.0, 0.0, 0.0, 0.0);
    for (i, x) in v.iter().enumerate() {
        s.x[i] = *x;
    }
    Ok(s)
}

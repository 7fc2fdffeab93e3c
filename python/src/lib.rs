//! `pida._core`: the flight stack from Python. The one place of the package that touches the
//! Python C API (through PyO3); everything it does is the `flight` library's or the plant's, so a
//! flight from Python is the flight of `pida fly`, byte for byte.
//!
//! Errors cross as `ValueError` with the library's message (it names the key or value); the GIL is
//! released while Rust flies alone, so other Python threads run.

mod components;
mod env;
mod env_workers;
mod flight_py;
mod lineup_py;
mod plant_py;

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// Any library error as Python's `ValueError`, with its whole chain of causes.
fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(flight_py::fly, m)?)?;
    m.add_function(wrap_pyfunction!(flight_py::scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(flight_py::setup_of, m)?)?;
    m.add_class::<flight_py::Flight>()?;
    m.add_class::<plant_py::Plant>()?;
    m.add_function(wrap_pyfunction!(lineup_py::stability, m)?)?;
    m.add_class::<lineup_py::Controller>()?;
    m.add_class::<lineup_py::Estimator>()?;
    m.add_class::<env::VecEnv>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

//! # fmu-component: the loop's controllers and estimators as FMI 2.0 Co-Simulation FMUs
//!
//! Job: export any controller of the line-up and any estimator, as the loop runs them
//! (`component::ControllerSlot`, `component::EstimatorSlot`), as an FMU another master (FMPy,
//! libcosim, an SSP) or our own coordinator can host. What the FMU is (its role, the scenario it is
//! built for, the gains, the estimator) is `resources/component.json` ([`config`]); one variable
//! table per role ([`vars`]) gives modelDescription.xml and the GUID ([`xml`]); [`model`] is the
//! instance in safe Rust (the state machine, a step, the FMU state as the component's snapshot).
//! The C ABI over it is the crate `component-fmu` (a cdylib only: this crate is linked by the
//! `pida` binary, which also links the plant's fmi2* symbols, so these must not be in it).
//!
//! Why a library of its own and not the plant's: an FMU has one modelIdentifier per binary, the
//! plant's library links no controller or estimator code, and this one none of the plant's FMI
//! layer (whose exported symbols would clash with these).
//!
//! May depend on: `component` and the algorithm crates below it, serde, sha2. No unsafe, no FFI.
#![forbid(unsafe_code)]

pub mod config;
pub mod model;
pub mod vars;
pub mod xml;

pub use config::{ComponentConfig, ConfigError, Role};

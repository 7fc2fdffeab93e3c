//! # fmu: the quadcopter as an FMI 2.0 Co-Simulation and Model Exchange FMU
//!
//! Job: export the complete FMI 2.0 CS and ME APIs for [`plant`] as a cdylib ([`export`]), with the
//! standard's instance state machines ([`model`]; Model Exchange's states, events and exact
//! directional derivatives in [`me`]), and the FMI 3.0 Co-Simulation twin ([`fmi3`]), one variable table ([`vars`]) from which
//! `modelDescription.xml`, the documentation page and the GUID are generated ([`xml`]), and FMU
//! state get/set/serialise. The FMI 2.0 C types ([`sys`]) serve both sides of the boundary.
//!
//! The host side (loading any FMU, packaging this one) is the crate `fmu-host`, so that the shared
//! library FMI hosts load links none of it (no libloading, zip, roxmltree or logger shim).
//!
//! May depend on: `plant`, serde, sha2. With `fmu-host` and `component-fmu` (the component FMUs'
//! library), the only crates of the workspace with
//! `extern "C"` and `unsafe`; no panic crosses the C boundary.

pub mod airframe;
pub mod export;
pub mod fmi3;
pub mod me;
pub mod model;
pub mod snapshot;
/// The FMI 2.0 C types, shared with the components' library (crate `fmi-abi`).
pub use fmi_abi::sys;
pub mod vars;
pub mod xml;

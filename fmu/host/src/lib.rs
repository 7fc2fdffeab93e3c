//! # fmu-host: the host side of the FMI boundary
//!
//! Job: load any FMI 2.0 or 3.0 Co-Simulation FMU (an archive or an unpacked folder) and call it
//! with the same methods for both versions
//! (`Fmu`, `Instance`: the bridge's coordinator and the tests), and its Model Exchange interface
//! when it has one ([`me`]: states, derivatives, events, directional derivatives), and package this workspace's own
//! FMU as `quadcopter.fmu` ([`package`]), also in the fmi-cross-check layout ([`cross_check`]).
//!
//! Why apart from `fmu`: the FMU's shared library is what FMI hosts load; it must not carry a host
//! (libloading, zip, roxmltree, the C logger shim). The two crates are the two sides of one C
//! boundary and, with `component-fmu`, the only crates of the workspace with `unsafe`; this one depends on `fmu` only for
//! the FMI C types and, to package, the generated model description.
//!
//! May depend on: `fmu`, libloading, zip, roxmltree.

pub mod cross_check;
pub mod fmi3;
mod fns;
mod host;
pub mod me;
pub mod package;
pub mod python;

pub use fns::Fns;
pub use host::*;

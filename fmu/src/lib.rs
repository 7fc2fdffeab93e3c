//! # fmu: the quadcopter as an FMI 2.0 Co-Simulation FMU, and a host for any FMI 2.0 CS FMU
//!
//! Job: export the complete FMI 2.0 CS API for [`plant`] as a cdylib ([`export`]), with the
//! standard's instance state machine ([`model`]), one variable table ([`vars`]) from which
//! `modelDescription.xml`, the documentation page and the GUID are generated ([`xml`]), FMU state
//! get/set/serialise, and the `.fmu` packaging ([`package`]). The host side ([`host`]) loads any
//! FMI 2.0 CS FMU for the bridge and the tests.
//!
//! May depend on: `plant`, serde, libloading, zip, roxmltree. This is the only crate of the workspace
//! with `extern "C"` and `unsafe`; no panic crosses the C boundary.

pub mod export;
pub mod host;
pub mod model;
pub mod package;
pub mod sys;
pub mod vars;
pub mod xml;

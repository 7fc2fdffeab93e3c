//! # fmu: the quadcopter as an FMI 2.0 Co-Simulation FMU
//!
//! Job: export the complete FMI 2.0 CS API for [`plant`] as a cdylib, with the standard's instance
//! state machine, one variable table from which `modelDescription.xml` is generated, FMU state
//! get/set/serialise, and the `.fmu` packaging the CLI calls.
//!
//! May depend on: `plant` and the FMI 2 type bindings. This is the only crate of the workspace allowed
//! `extern "C"` and `unsafe`; every exported body will run under `catch_unwind` so no panic crosses the
//! C boundary.
//!
//! Status: the crate exists so the workspace shows the architecture; the export lands with the FMU
//! issue (issue 3).

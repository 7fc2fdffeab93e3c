//! # bridge: zenoh lockstep co-simulation
//!
//! Job: the wire protocol (documented in `docs/protocol.md`), the coordinator that hosts any FMI 2.0
//! CS FMU and drives step k in lockstep (y_k → estimator → controller → fmi2DoStep), and the generic
//! peer runtime that serves any component implementing the in-process component trait.
//!
//! May depend on: zenoh, an FMI host layer (fmi / libloading) and serde. It knows messages and FMI,
//! not quadcopter maths: components come from the algorithm crates through the CLI.
//!
//! Status: the crate exists so the workspace shows the architecture; the lockstep lands with the
//! zenoh issue (issue 7).
#![forbid(unsafe_code)]

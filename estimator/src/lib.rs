//! # estimator: the Genetic Filter and its baselines
//!
//! Job: an `Estimator` trait (predict with the applied input, update with an optional measurement,
//! estimate, reset, snapshot), the paper's Genetic Filter (Algorithm 2) with a negative log-posterior
//! cost, and the baselines a user compares it with: linear Kalman filter, EKF, bootstrap particle
//! filter.
//!
//! May depend on: `plant`'s types and process model, pure maths crates, and an injected seeded RNG.
//! Never on zenoh, FFI or I/O.
//!
//! Status: the crate exists so the workspace shows the architecture; the filters land with the
//! estimator issue (issue 5).
#![forbid(unsafe_code)]

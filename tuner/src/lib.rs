//! # tuner: SDSA, step-response metrics and the tuning objective
//!
//! Job: the Stochastic Dual Simplex Algorithm (paper eqs. 30–35, Algorithm 1, Table 1) generic over
//! an objective on bounded f64 vectors, the step-response metrics ([`metrics`]: overshoot, 2 %
//! settling time, steady-state error, effort, jitter, the time-optimal settling bound) and the
//! paper's objective f = Σ (M_s − 5 %)² + (t_s − 2 s)² with divergence penalties.
//!
//! May depend on: pure maths crates, rayon for parallel candidate evaluation, and at most `plant`'s
//! types. Never on zenoh, FFI or I/O: the CLI and the bridge feed it episodes (the quadcopter
//! objective lives in `sim::tuning`, which owns the closed loop).
//!
#![forbid(unsafe_code)]

pub mod baselines;
pub mod benchmarks;
pub mod metrics;
pub mod objective;
pub mod sdsa;

pub use sdsa::{Objective, Sdsa, SdsaConfig};

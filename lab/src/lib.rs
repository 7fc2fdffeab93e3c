//! # lab: the experiments of pida-cosim
//!
//! Job: the paper end to end ([`paper`]: every figure of the paper under its number beside ours,
//! [`sweep`]: the missing-measurement sweep, [`claims`]: the claims table, committed as
//! docs/paper.md) and the benchmarks ([`bench`] and the `bench_*` modules), each a function from its
//! options to a results folder, built on the flight library.
//!
//! May depend on: flight and every crate below it.

pub mod bench;
pub mod bench_air;
pub mod bench_components;
pub mod bench_estimators;
pub mod bench_handover;
pub mod bench_live;
pub mod bench_lockstep;
pub mod bench_soak;
pub mod claims;
pub mod paper;
pub mod sweep;

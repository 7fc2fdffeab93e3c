//! # bridge: zenoh lockstep co-simulation
//!
//! Job: the wire protocol (documented in `docs/protocol.md`), the coordinator that hosts any FMI 2.0
//! CS FMU and drives step k in lockstep (y_k → estimator → controller → fmi2DoStep), and the generic
//! peer runtime that serves any component implementing the component traits of crate `component`
//! (the ones the in-process loop calls).
//!
//! May depend on: zenoh, the FMI host layer of `fmu` (the one crate with `unsafe`), serde, and
//! `component` for the component traits and the record type (not `sim`: none of its stability,
//! tuning or reports, nor their dependencies). It knows messages and FMI, not quadcopter maths:
//! the components come from the algorithm crates; the reference r_k comes from the scenario.
#![forbid(unsafe_code)]

pub mod binary;
mod codec;
pub mod coordinator;
pub mod handover;
pub mod mapping;
pub mod net;
pub mod observer;
pub mod peer;
pub mod protocol;
pub mod record;
pub mod record_mcap;
mod replies;
pub mod trace;
pub mod tuning;
pub mod workers;

pub use coordinator::{
    CoordinatorOptions, Outcome, Report, StartValues, coordinate, coordinate_recorded, start_values,
};
pub use mapping::{Mapping, RunConfig};
pub use net::ZenohOptions;
pub use peer::{
    BuildError, ControllerFactory, PeerOptions, PeerReport, join, serve_controller, serve_estimator,
    serve_tunable_controller,
};
pub use protocol::{Rejected, Role, Setup, VERSION};

/// Why a lockstep run or a peer failed.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// zenoh refused an operation.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A run config, mapping or option is wrong.
    #[error("configuration: {0}")]
    Config(String),
    /// The hosted FMU failed: what the coordinator was doing, and the host's error (kept as the
    /// source, so a caller can tell an FMI status from a missing library).
    #[error("FMU: {what}{}", if what.is_empty() { "" } else { ": " })]
    Fmu {
        /// What was being done (empty when the source says it all).
        what: String,
        /// The host's error.
        #[source]
        source: fmu_host::HostError,
    },
    /// A peer could not build its component for the run's setup (the factory's error kept as the
    /// source).
    #[error("building the {role} for the run's setup")]
    Build {
        /// The role being built.
        role: Role,
        /// The factory's error.
        #[source]
        source: peer::BuildError,
    },
    /// The run could not start: a peer is missing or never reachable.
    #[error("start-up: {0}")]
    Startup(String),
    /// The coordinator refused this peer (version, duplicate role, run id).
    #[error("refused by the coordinator: {0}")]
    Refused(String),
    /// A peer failed or its coordinator went away.
    #[error("peer: {0}")]
    Peer(String),
    /// A message could not be encoded (a non-finite number: JSON has none).
    #[error("encoding: {0}")]
    Encode(String),
    /// The run stopped because a peer died or fell silent.
    #[error("run aborted at step {k} (t = {t} s): {role} `{name}`: {why}")]
    Aborted {
        /// The peer's role.
        role: Role,
        /// Its name.
        name: String,
        /// The step awaited.
        k: u64,
        /// Its time, s.
        t: f64,
        /// What happened.
        why: String,
    },
    /// The owner asked the run to stop (Ctrl-C); what ran before step `k` was handed over.
    #[error("interrupted at step {k} (t = {t} s)")]
    Interrupted {
        /// The step that was not completed.
        k: u64,
        /// Its time, s.
        t: f64,
    },
}

impl BridgeError {
    /// The error with every source, one line (`a: b: c`): what travels to another process, which
    /// sees no source chain.
    pub fn chain(&self) -> String {
        let mut text = self.to_string();
        let mut next = std::error::Error::source(self);
        while let Some(e) = next {
            text.push_str(": ");
            text.push_str(&e.to_string());
            next = e.source();
        }
        text
    }

    /// [`BridgeError::Fmu`] for `what`.
    pub(crate) fn fmu(what: &str, source: fmu_host::HostError) -> Self {
        Self::Fmu {
            what: what.to_owned(),
            source,
        }
    }
}

/// Maps a zenoh error into [`BridgeError::Zenoh`] with what was being done.
pub(crate) fn zerr(what: &'static str) -> impl Fn(zenoh::Error) -> BridgeError {
    move |e| BridgeError::Zenoh(format!("{what}: {e}"))
}

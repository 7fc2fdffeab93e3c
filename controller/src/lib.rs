//! # controller: the flight-control line-up
//!
//! Job: every control law a flight can use, behind one type ([`lineup`]: [`ControllerGains`] tagged
//! by `controller = "pida" | "cascade" | "se3"`, [`FlightController`] with snapshot/restore and the
//! tunable gains as a named vector). The laws: the paper's PIDA ([`channel`]: u = kp·e + ki·∫e +
//! kd·sL(s)·e + ka·(sL(s))²·e with L(s) = 1/(1 + Tf·s), paper eqs. 21, 25, and its discretisation;
//! [`law`]: the MIMO attitude + altitude law with hover/tilt feed-forward and an outer position loop
//! for trajectories, ours, the paper has none; [`gains`]: its gains files), the PX4-structured
//! cascade ([`cascade`]) and Lee et al.'s geometric SE(3) law ([`se3`]), with what those two share
//! ([`outer`], [`common`]); and the mixer every law uses, which inverts the plant's eq. (7) with
//! attitude-first saturation ([`mixer`]).
//!
//! May depend on: `plant`'s types (parameters, state), serde and toml for gains text. Never on zenoh,
//! FFI or I/O: the same code runs in the in-process loop, in the tuner's thousands of episodes and
//! behind a zenoh peer.
#![forbid(unsafe_code)]

pub mod cascade;
pub mod channel;
pub mod common;
pub mod gains;
pub mod law;
pub mod lineup;
pub mod mixer;
pub mod outer;
pub mod se3;

pub use cascade::{Cascade, CascadeGains};
pub use channel::{AntiWindup, ChannelGains, ChannelOutput, ChannelState, DerivativeOn, Pida};
pub use common::VelocitySource;
pub use gains::{GainsError, Limits, PidaGains, PositionGains};
pub use law::{Command, PidaLaw, PidaLawState, Setpoint, wrap_angle};
pub use lineup::{ControllerGains, ControllerKind, FlightController, FlightState, RestoreError};
pub use mixer::{Mixed, Mixer};
pub use se3::{Se3, Se3Gains};

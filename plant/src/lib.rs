//! # plant: the quadcopter of the PIDA paper
//!
//! The one model every other part of pida-cosim uses: the FMU exports it, the in-process runner and
//! the tuner integrate it, the stability analysis linearises it. It implements the paper's eqs.
//! (1)–(14) as a 12-state rigid body (NED position, body velocity, ZYX Euler angles, body rates) with
//! four rotor thrusts as inputs, plus what a usable plant needs and the paper leaves out: actuator
//! saturation, rotor speeds for the gyroscopic term, a seeded roll disturbance, noisy sensors with
//! dropout, hover trim and linearisation. Every reading of the paper is documented where it is made
//! (see [`Params`] for the parameters and their sources).
//!
//! ## Dependency rule
//! Depends on nalgebra, rand (ChaCha8, rand_distr), serde and thiserror only. No I/O, no zenoh, no FFI,
//! no unsafe code: the FMU crate wraps this crate for C hosts.
//!
//! ## Determinism
//! Every random draw comes from ChaCha8 streams seeded by [`Plant::new`] and stored in the [`Plant`];
//! a cloned or (de)serialised plant replays bit-identically.
#![forbid(unsafe_code)]

pub mod dynamics;
pub mod linearise;
pub mod params;
mod plant;
pub mod rotors;
pub mod state;
pub mod wind;

pub use dynamics::{Wrench, derivatives, hover_trim, mix, rk4_step, rotor_speeds, saturate};
pub use linearise::{InputJacobian, StateJacobian, exact_jacobians, jacobians, saturated_jacobians};
pub use params::Params;
pub use plant::{Measurement, Plant, Powertrain};
pub use state::{N_INPUTS, N_STATES, STATE_NAMES, State, StateVector};

/// The most RK4 sub-steps one [`Plant::step`] may take (the step length over
/// `Params::max_internal_step`): about a second of work, as many as a whole scenario may have.
pub const MAX_SUBSTEPS: u64 = 10_000_000;

/// Everything the plant refuses, with enough context to fix the cause.

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// A parameter is out of its physical range.
    #[error("invalid plant parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter's field name.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// Why it is refused.
        reason: String,
    },
    /// A rotor thrust command is NaN or infinite.
    #[error("thrust command of rotor {rotor} is not finite ({value}); the step was not taken")]
    NonFiniteInput {
        /// Rotor number, 1..=4.
        rotor: usize,
        /// The offending value.
        value: f64,
    },
    /// The step length is not a finite positive number.
    #[error("step length must be finite and > 0 s, got {h}")]
    InvalidStepSize {
        /// The offending step length, s.
        h: f64,
    },
    /// The step would take more internal RK4 sub-steps than [`MAX_SUBSTEPS`]: seconds of work for
    /// one call, and without a bound a huge step length is a hang.
    #[error(
        "step length {h} s needs more than {MAX_SUBSTEPS} internal steps (or disturbance holds); at most {limit} s per step"
    )]
    StepTooLong {
        /// The offending step length, s.
        h: f64,
        /// The longest step allowed with these parameters, s.
        limit: f64,
    },
    /// The disturbance's hold is below the time resolution at this time (t + hold == t): the
    /// integration cannot advance.
    #[error("at t = {time} s the disturbance hold is below the time resolution: the step cannot advance")]
    NoProgress {
        /// Where the integration stood, s.
        time: f64,
    },
    /// Integration produced a non-finite state.
    #[error("the state became non-finite at t = {time} s; the step was rejected and nothing changed")]
    NonFiniteState {
        /// Time of the failing sub-step, s.
        time: f64,
    },
    /// The pitch angle reached ±90°, where Euler-angle kinematics are singular.
    #[error(
        "pitch reached ±90° at t = {time} s, where Euler angles are singular; the step was rejected and nothing changed"
    )]
    EulerSingularity {
        /// Time of the failing sub-step, s.
        time: f64,
    },
    /// A state given by the user cannot be simulated.
    #[error("invalid state: {reason}")]
    InvalidState {
        /// Why it is refused.
        reason: String,
    },
    /// The requested linearisation point is outside the differentiable region.
    #[error("cannot linearise here: {reason}")]
    LinearisationPoint {
        /// Why it is refused.
        reason: String,
    },
}

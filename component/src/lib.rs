//! # component: what runs between the sensors and the rotors, whatever carries it
//!
//! Job: the two component traits ([`EstimatorComponent`], [`ControllerComponent`]) that the
//! in-process loop (`sim`) and the zenoh peer runtime (`bridge`) both call, the slots that fill
//! them with this workspace's estimators and controllers, and the types a step produces and a run
//! ends with ([`Sample`], [`CommandRecord`], [`Outcome`]).
//!
//! Why a crate of its own: the zenoh bridge needs these and nothing else of `sim` (stability,
//! tuning, reports and, through `tuner`, argmin, cmaes and rayon), so it depends on this small crate
//! only; `sim` re-exports everything here.
//!
//! May depend on: the algorithm crates and `scenario`. No I/O, no zenoh, no FFI.
#![forbid(unsafe_code)]

mod horizon;
mod slots;

use controller::{Command, Setpoint};
pub use estimator::Health;
use plant::{Measurement, State};
pub use slots::{
    ControllerComponent, ControllerSlot, Decision, EstimatorComponent, EstimatorSlot, GF_ACCEL_NOISE,
    LOOP_PARTICLES, ParameterEstimate, RestoreError,
};

/// Which estimator fills the slot between the sensors and the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EstimatorKind {
    /// Raw measurements (last value held on dropout).
    #[default]
    None,
    /// Linear Kalman filter on altitude and vertical speed; raw measurements elsewhere.
    Kf,
    /// The delayed-horizon extended Kalman filter on the full 12-state model with the mass and a
    /// roll bias as slowly varying states of its model: each sample fused at its stamp, the
    /// estimate brought forward to now through the buffered thrusts.
    Ekf,
    /// As [`Self::Ekf`], and the mass and roll bias are handed to the controller
    /// ([`ControllerComponent::adapt`]) and recorded.
    EkfParams,
    /// The generic EKF of earlier releases (central-difference Jacobians, process noise on every
    /// state, each sample fused on arrival as if taken now).
    EkfClassic,
    /// Bootstrap particle filter on the full model.
    Pf,
    /// The paper's Genetic Filter on the full model.
    Gf,
    /// The Genetic Filter estimating the mass and a roll bias with the states (the paper's
    /// "states and parameters"); the controller takes both ([`ControllerComponent::adapt`]).
    GfParams,
}

impl EstimatorKind {
    /// All of them, in table order.
    pub const ALL: [EstimatorKind; 8] = [
        Self::None,
        Self::Kf,
        Self::Ekf,
        Self::EkfParams,
        Self::EkfClassic,
        Self::Pf,
        Self::Gf,
        Self::GfParams,
    ];

    /// Whether it estimates the velocities (the full-state filters); `none` and `kf` leave the
    /// horizontal ones at zero.
    pub fn estimates_velocity(self) -> bool {
        !matches!(self, Self::None | Self::Kf)
    }

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Kf => "kf",
            Self::Ekf => "ekf",
            Self::EkfParams => "ekf-params",
            Self::EkfClassic => "ekf-classic",
            Self::Pf => "pf",
            Self::Gf => "gf",
            Self::GfParams => "gf-params",
        }
    }
}

/// A name that is none of [`EstimatorKind::ALL`] (a run's setup, a command line, a scenario).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown estimator `{0}`: one of none, kf, ekf, ekf-params, ekf-classic, pf, gf, gf-params")]
pub struct UnknownEstimator(pub String);

/// For the validation functions that report a sentence.
impl From<UnknownEstimator> for String {
    fn from(e: UnknownEstimator) -> Self {
        e.to_string()
    }
}

/// As its command-line name (what a run's setup carries on the wire: `"ekf"`), so that a setup
/// holds a kind, not a string parsed at every use.
impl serde::Serialize for EstimatorKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// From its command-line name; any other string is refused with [`UnknownEstimator`]'s sentence.
impl<'de> serde::Deserialize<'de> for EstimatorKind {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = <std::borrow::Cow<'de, str> as serde::Deserialize>::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

impl std::str::FromStr for EstimatorKind {
    type Err = UnknownEstimator;
    fn from_str(s: &str) -> Result<Self, UnknownEstimator> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownEstimator(s.to_owned()))
    }
}

/// Everything about one step, at t_k before the plant advances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Step index k.
    pub k: u64,
    /// t_k, s.
    pub t: f64,
    /// r_k.
    pub setpoint: Setpoint,
    /// The true state at t_k.
    pub truth: State,
    /// y_k.
    pub measurement: Measurement,
    /// x̂_k.
    pub estimate: State,
    /// The parameters estimated with x̂_k, when the estimator estimates them.
    pub parameters: Option<ParameterEstimate>,
    /// Standard deviation of each state of x̂_k, when the estimator states it.
    pub sigma: Option<[f64; 12]>,
    /// The estimator's health at k, when it watches its innovations.
    pub health: Option<Health>,
    /// What the controller reported of its law, when a controller flies.
    pub command: Option<CommandRecord>,
    /// The rotor thrusts commanded (before the plant's own saturation), N.
    pub thrust: [f64; 4],
    /// The roll disturbance acting over the previous period, rad/s².
    pub disturbance: f64,
}

/// The part of a controller's [`Command`] that is recorded (CSV, metrics, figures) and that travels
/// in the lockstep protocol: the channel demands, the attitude references and whether the mixer cut.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CommandRecord {
    /// Channel demands (u_φ N·m, u_θ N·m, u_ψ N·m, u_T N) before the mixer.
    pub wrench: [f64; 4],
    /// The attitude references the channels tracked (after the position loop), rad.
    pub attitude_ref: [f64; 3],
    /// True if the mixer cut anything.
    pub saturated: bool,
}

impl From<&Command> for CommandRecord {
    fn from(c: &Command) -> Self {
        Self {
            wrench: c.wrench,
            attitude_ref: c.attitude_ref,
            saturated: c.mixed.saturated,
        }
    }
}

/// How a run ended, whatever ran it: this loop, the zenoh coordinator, or the command line around
/// either (the one type for all three).
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Every step ran.
    Completed,
    /// The plant (native, or the FMU's fmi2Discard) refused a step, e.g. the Euler singularity of a
    /// tumbling vehicle; what ran before is kept.
    Stopped {
        /// Time of the refused step, s.
        t: f64,
        /// The plant's reason (the FMU's log line over zenoh).
        reason: String,
    },
    /// The run could not go on (a peer died or fell silent, Ctrl-C); the record is incomplete.
    Aborted(String),
}

impl Outcome {
    /// One line for a summary or a recording's end: `completed`, `stopped at t = … s: …`,
    /// `aborted: …`.
    pub fn status(&self) -> String {
        match self {
            Self::Completed => "completed".to_owned(),
            Self::Stopped { t, reason } => format!("stopped at t = {t} s: {reason}"),
            Self::Aborted(why) => format!("aborted: {why}"),
        }
    }
}

/// The order in which the components answer within a period.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Schedule {
    /// y_k → x̂_k → u_k in one period, u_k applied over [t_k, t_k + h]: our lockstep.
    #[default]
    Sequential,
    /// What a Jacobi co-simulation master (libcosim, FMPy's SSP runner) does with the loop's
    /// FMUs: every component steps at once on the others' outputs at t_k, so x̂ reaches the
    /// controller one period late and u the plant another: the plant flies u_{k-1} (the hover trim
    /// at k = 0), computed from x̂_{k-1} (the initial belief at k = 0). The plant steps on a clock
    /// counted in whole nanoseconds, as libcosim's is: step k spans t_{k+1} − t_k of the doubles of
    /// those times (t_k = k·h_ns / 10⁹), which differs from h in the last bits (0.001 is
    /// 0.0009999999999999992 at k = 8), so that a run of `pida ssp`'s system in libcosim is this
    /// run's arithmetic.
    Jacobi,
}

impl std::str::FromStr for Schedule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "sequential" => Ok(Self::Sequential),
            "jacobi" => Ok(Self::Jacobi),
            other => Err(format!("unknown schedule `{other}`: sequential or jacobi")),
        }
    }
}

impl Schedule {
    /// Whether this is the default, sequential schedule (what a setup without the field means).
    pub fn is_sequential(&self) -> bool {
        *self == Self::Sequential
    }

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sequential => "sequential",
            Self::Jacobi => "jacobi",
        }
    }
}

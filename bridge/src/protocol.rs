//! The wire protocol, version [`VERSION`]: keys, messages and their validation. `docs/protocol.md` is
//! the reference for other languages; this module is the implementation, and the two must agree.
//!
//! Why JSON: it is self-describing (a Python peer needs nothing but `json`), serde_json with
//! `float_roundtrip` and Python's `json` both round-trip f64 exactly, and the lockstep benchmark shows
//! encoding is a few percent of a step next to the zenoh hops. Why one key per signal: a key per step
//! would make zenoh declare a new resource every step; the step index travels in the message.

use component::CommandRecord;
use controller::Setpoint;
use plant::Measurement;
use serde::{Deserialize, Serialize};

mod setup;
pub use setup::Setup;

/// The protocol version this build speaks. Bumped on any change a peer could misread.
/// Version 2 added the session nonce (`nonce`) that every data message and request must carry.
pub const VERSION: u32 = 2;

/// The roles of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The coordinator: hosts the FMU, owns time.
    Bridge,
    /// x̂_k from y_k.
    Estimator,
    /// u_k from r_k and x̂_k.
    Controller,
    /// Asks the coordinator for episodes and the controller for parameters; scores the telemetry.
    Tuner,
}

impl Role {
    /// The name used in keys and messages.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bridge => "bridge",
            Self::Estimator => "estimator",
            Self::Controller => "controller",
            Self::Tuner => "tuner",
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The key expressions of one run. Every key of a run lies under `pida/<run-id>/`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    /// `pida/<run>/join`: the coordinator's queryable for the handshake.
    pub join: String,
    /// `pida/<run>/r`: r_k, coordinator → controller.
    pub reference: String,
    /// `pida/<run>/y`: y_k and the applied thrust, coordinator → estimator.
    pub measurement: String,
    /// `pida/<run>/xhat`: x̂_k, estimator → controller and coordinator.
    pub estimate: String,
    /// `pida/<run>/u`: u_k, controller → coordinator.
    pub control: String,
    /// `pida/<run>/telemetry`: one record per step, coordinator → observers.
    pub telemetry: String,
    /// `pida/<run>/alive/*`: liveliness tokens, one per role.
    pub alive_all: String,
    /// `pida/<run>/params`: the controller's queryable for its tunable parameters (optional).
    pub params: String,
    /// `pida/<run>/episode`: the coordinator's queryable for episodes (episode mode only).
    pub episode: String,
    /// `pida/<run>/checkpoint`: a peer's memory every K steps, peer → coordinator.
    pub checkpoint: String,
}

impl Keys {
    /// The keys of run `run`, which must be a valid key chunk (see [`check_run_id`]).
    pub fn new(run: &str) -> Self {
        let p = format!("pida/{run}");
        Self {
            join: format!("{p}/join"),
            reference: format!("{p}/r"),
            measurement: format!("{p}/y"),
            estimate: format!("{p}/xhat"),
            control: format!("{p}/u"),
            telemetry: format!("{p}/telemetry"),
            alive_all: format!("{p}/alive/*"),
            params: format!("{p}/params"),
            episode: format!("{p}/episode"),
            checkpoint: format!("{p}/checkpoint"),
        }
    }

    /// The liveliness token of `role`.
    pub fn alive(&self, role: Role) -> String {
        self.alive_all.replace('*', role.name())
    }
}

/// The four step channels of a run, by their key suffix (`r`, `y`, `xhat`, `u`): what the recorder
/// and the replay name instead of bare strings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Channel {
    /// `r`: r_k, coordinator → controller.
    #[serde(rename = "r")]
    Reference,
    /// `y`: y_k, coordinator → estimator.
    #[serde(rename = "y")]
    Measurement,
    /// `xhat`: x̂_k, estimator → controller and coordinator.
    #[serde(rename = "xhat")]
    Estimate,
    /// `u`: u_k, controller → coordinator.
    #[serde(rename = "u")]
    Control,
}

impl Channel {
    /// The key suffix.
    pub fn suffix(self) -> &'static str {
        match self {
            Self::Reference => "r",
            Self::Measurement => "y",
            Self::Estimate => "xhat",
            Self::Control => "u",
        }
    }

    /// The channel's key in run `keys`.
    pub fn key(self, keys: &Keys) -> &String {
        match self {
            Self::Reference => &keys.reference,
            Self::Measurement => &keys.measurement,
            Self::Estimate => &keys.estimate,
            Self::Control => &keys.control,
        }
    }
}

/// A run id must be one non-empty key chunk: letters, digits, `-`, `_`, `.`.
pub fn check_run_id(run: &str) -> Result<(), String> {
    if run.is_empty() || run.len() > 64 {
        return Err(format!("run id `{run}` must have 1 to 64 characters"));
    }
    if let Some(c) = run
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || "-_.".contains(*c)))
    {
        return Err(format!(
            "run id `{run}` contains `{c}`: use letters, digits, `-`, `_` and `.` only"
        ));
    }
    Ok(())
}

/// What a data message is: a step, a route probe before step 0, or the end of the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// Step k of the run; the payload fields are required.
    Step,
    /// A probe before step 0 (k is the probe number): each peer forwards it down the chain, so the
    /// coordinator knows every route is established. Touches no component state.
    Probe,
    /// The run is over (k is the last step); peers leave.
    End,
    /// Episode mode only, on `r` and `y` before each episode (k = 0): the plant was restored to its
    /// initial state; components start afresh from the run's setup (and the controller from the
    /// parameters last set), and the next step is k = 0 again.
    Reset,
}

/// How the step messages (`r`, `y`, `xhat`, `u` of kind `step`) travel. Every peer speaks JSON;
/// a peer may offer the binary form at the join ([`crate::binary`], `docs/protocol.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// JSON, as every other message.
    #[default]
    Json,
    /// The fixed little-endian layout of [`crate::binary`].
    Binary,
}

impl Encoding {
    /// The name on the wire and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Json => "json",
            Self::Binary => "binary",
        }
    }
}

impl std::str::FromStr for Encoding {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "json" => Ok(Self::Json),
            "binary" => Ok(Self::Binary),
            other => Err(format!("unknown encoding `{other}`: json or binary")),
        }
    }
}

/// `pida/<run>/join` query payload: a peer asks to take a role.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Join {
    /// Protocol version the peer speaks.
    pub v: u32,
    /// Run id.
    pub run: String,
    /// Role asked for.
    pub role: Role,
    /// Free-form peer name, used in error messages.
    pub name: String,
    /// Encodings of the step messages the peer speaks besides JSON (absent: JSON only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub encodings: Vec<Encoding>,
    /// The peer sends checkpoints and restores a handover's (absent: neither).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub snapshots: bool,
    /// A standby for a planned swap: the coordinator answers this join only at the swap.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub standby: bool,
    /// A standby asking for its own swap at this time, s (`pida swap`; past: the next step).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub swap_at: Option<f64>,
    /// What the peer runs (`pida`, `cascade`, `se3`; absent: the setup's): swaps keep equal ones' state.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub implementation: Option<String>,
    /// The peer runs the Jacobi schedule when the setup asks for it (absent: it does not, and a
    /// Jacobi run refuses it rather than fly it sequentially).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub jacobi: bool,
    /// The peer's zenoh session uses the low-latency transport (absent: the default one). A run
    /// refuses a peer in the other mode: zenoh would connect the two over a plain transport.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub low_latency: bool,
}

/// The reply to an accepted [`Join`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Welcome {
    /// Protocol version of the coordinator.
    pub v: u32,
    /// Run id.
    pub run: String,
    /// Role granted.
    pub role: Role,
    /// The session nonce of this run (see [`new_nonce`]): every message of the run carries it.
    pub nonce: String,
    /// The encoding of the run's step messages (absent: JSON): the peer sends its steps in it, and
    /// reads both.
    #[serde(default)]
    pub encoding: Encoding,
    /// What the run is.
    pub setup: Setup,
    /// For a replacement of a peer that died mid-run: where to start and how to get there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub handover: Option<crate::handover::Handover>,
}

/// Declares a message of the run's step keys (`r`, `y`, `xhat`, `u`, `telemetry`): the header every
/// one of them carries, written here once, then the message's own fields (each an `Option`, absent
/// in a probe or at the end), and `bare`, the message without them.
///
/// Why a macro and not a generic `Msg<Body>` holding the body under `#[serde(flatten)]`: flatten
/// makes serde buffer every field of the message into an intermediate map before the body reads
/// them, and the step messages are decoded four times a step. Measured on a 317-byte `y` message
/// of a step (serde_json 1, release, three rounds of 10⁶ decodes in one run): flat 1.87–1.98 µs a
/// decode, flattened 2.95–3.43 µs (1.58–1.75×); the two encode to the same bytes. The struct this
/// macro writes is the flat one.
macro_rules! step_message {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $($(#[$fmeta:meta])* pub $field:ident: $ty:ty,)*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct $name {
            /// Protocol version.
            pub v: u32,
            /// Run id.
            pub run: String,
            /// The session nonce from the [`Welcome`] (absent: refused as a stranger's; an observer
            /// may ignore it, the tuner refuses telemetry without it).
            #[serde(default)]
            pub nonce: String,
            /// Message kind (`probe`, `step`, or `end`).
            pub kind: Kind,
            /// Step index (or probe number).
            pub k: u64,
            /// t_k = k·h, s (0 for a probe).
            pub t: f64,
            $($(#[$fmeta])* pub $field: $ty,)*
        }

        impl $name {
            /// A message without payload: a probe, or the end of the run (t = 0 for a probe).
            pub fn bare(run: &str, nonce: &str, kind: Kind, k: u64, t: f64) -> Self {
                Self {
                    v: VERSION,
                    run: run.to_owned(),
                    nonce: nonce.to_owned(),
                    kind,
                    k,
                    t,
                    $($field: None,)*
                }
            }
        }
    };
}

step_message! {
    /// `pida/<run>/r`.
    pub struct ReferenceMsg {
        /// r_k (steps only).
        #[serde(default)]
        pub setpoint: Option<Setpoint>,
    }
}

step_message! {
    /// `pida/<run>/y`.
    pub struct MeasurementMsg {
        /// y_k (steps only); a sensor group that dropped out is `null`.
        #[serde(default)]
        pub measurement: Option<Measurement>,
        /// Rotor thrusts the plant applied over the previous period, N (steps only).
        #[serde(default)]
        pub applied_thrust: Option<[f64; 4]>,
    }
}

step_message! {
    /// `pida/<run>/xhat`.
    pub struct EstimateMsg {
        /// x̂_k = (x, y, z, u, v, w, φ, θ, ψ, p, q, r) (steps only).
        #[serde(default)]
        pub estimate: Option<[f64; 12]>,
        /// The parameters estimated with x̂_k, (mass kg, roll bias rad/s²), from an estimator that
        /// estimates them (`gf-params`); absent otherwise. The controller adapts to them before u_k.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub parameters: Option<[f64; 2]>,
        /// Optional: the standard deviation of each state of x̂_k (same order and units), from an
        /// estimator that states its uncertainty; each finite and ≥ 0.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub sigma: Option<[f64; 12]>,
        /// Optional: the estimator's health at k (`consistent`, or `diverged` once its normalised
        /// innovations have left their band for longer than the set time), from an estimator that
        /// watches them.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub health: Option<component::Health>,
        /// A step the peer cannot answer (e.g. its estimate is not finite: JSON has no NaN), with why;
        /// then `estimate` is absent and the coordinator aborts the run naming the peer.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub error: Option<String>,
    }
}

step_message! {
    /// `pida/<run>/u`.
    pub struct ControlMsg {
        /// Rotor thrust commands F1..F4, N (steps only).
        #[serde(default)]
        pub thrust: Option<[f64; 4]>,
        /// Optional: what the law reports for the record (channel demands, attitude references,
        /// mixer saturation).
        #[serde(default)]
        pub command: Option<CommandRecord>,
        /// A step the peer cannot answer (e.g. a thrust that is not finite), with why; then `thrust`
        /// is absent and the coordinator aborts the run naming the peer.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub error: Option<String>,
    }
}

step_message! {
    /// `pida/<run>/telemetry`: what happened at step k, for observers.
    pub struct TelemetryMsg {
        /// True state at t_k.
        #[serde(default)]
        pub truth: Option<[f64; 12]>,
        /// r_k.
        #[serde(default)]
        pub setpoint: Option<Setpoint>,
        /// x̂_k.
        #[serde(default)]
        pub estimate: Option<[f64; 12]>,
        /// u_k.
        #[serde(default)]
        pub thrust: Option<[f64; 4]>,
        /// Roll disturbance over the previous period, rad/s².
        #[serde(default)]
        pub disturbance: Option<f64>,
        /// For `end`: `completed`, or why the run stopped.
        #[serde(default)]
        pub status: Option<String>,
        /// Whether the controller reported mixer saturation at step k (absent when it reports nothing).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub saturated: Option<bool>,
        /// Episode mode: the episode this record belongs to.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub episode: Option<u64>,
        /// y_k, so that an observer sees what the flight stack saw (absent before this field existed).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub measurement: Option<Measurement>,
        /// What the controller reported of its law: channel demands, attitude references, saturation.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub command: Option<CommandRecord>,
        /// σ of x̂_k, when the estimator states it.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub sigma: Option<[f64; 12]>,
        /// The estimator's health at k, when it watches its innovations.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub health: Option<component::Health>,
    }
}

/// One tunable parameter of a controller: its name, the value in force and its bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamSpec {
    /// Name, unique within the controller (e.g. `roll.kp`).
    pub name: String,
    /// Value in force.
    pub value: f64,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

/// What a [`ParamsRequest`] asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ParamsOp {
    /// List the parameters.
    Describe,
    /// Set some of them; they take effect at the next `reset`.
    Set,
}

/// `pida/<run>/params` query payload, tuner → controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamsRequest {
    /// Protocol version.
    pub v: u32,
    /// Run id.
    pub run: String,
    /// The session nonce from the [`Welcome`] (absent: refused as a stranger's).
    #[serde(default)]
    pub nonce: String,
    /// Describe or set.
    pub op: ParamsOp,
    /// For `set`: name → value (names the controller does not have are refused).
    #[serde(default)]
    pub values: std::collections::BTreeMap<String, f64>,
}

/// The controller's reply to a [`ParamsRequest`] (a refusal is a zenoh error reply with the reason).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamsReply {
    /// Protocol version.
    pub v: u32,
    /// Run id.
    pub run: String,
    /// Every parameter with the value that will be in force from the next reset.
    pub params: Vec<ParamSpec>,
}

/// What an [`EpisodeRequest`] asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EpisodeOp {
    /// Restore the FMU to its initial state, reset the peers, run steps 0..=N.
    Run,
    /// No more episodes: end the run (peers leave).
    Finish,
}

/// `pida/<run>/episode` query payload, tuner → coordinator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRequest {
    /// Protocol version.
    pub v: u32,
    /// Run id.
    pub run: String,
    /// The session nonce from the [`Welcome`] (absent: refused as a stranger's).
    #[serde(default)]
    pub nonce: String,
    /// Run or finish.
    pub op: EpisodeOp,
    /// Episode number, chosen by the tuner; it tags the episode's telemetry.
    pub episode: u64,
}

/// The coordinator's reply once an episode has run (after its last telemetry record).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeReply {
    /// Protocol version.
    pub v: u32,
    /// Run id.
    pub run: String,
    /// The episode.
    pub episode: u64,
    /// Samples of the episode (N + 1 when completed).
    pub samples: u64,
    /// `completed`, or why the FMU stopped the episode.
    pub status: String,
}

/// `pida/workers/<id>/eval` query payload: one evaluation job (`crate::workers`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalRequest {
    /// Protocol version.
    pub v: u32,
    /// What to evaluate (opaque to the bridge: the CLI's tuning problem).
    pub problem: serde_json::Value,
    /// The point.
    pub x: Vec<f64>,
    /// The evaluation's seed.
    pub seed: u64,
}

/// A worker's reply to an [`EvalRequest`] (a refusal is an error reply saying why).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalAnswer {
    /// Protocol version.
    pub v: u32,
    /// The value; `None` when it was not finite (or the answer is a [`EvalAnswer::result`]).
    pub value: Option<f64>,
    /// A whole result instead of a value (a campaign run's result file); absent from a tuning
    /// evaluation's answer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub result: Option<serde_json::Value>,
}

/// Liveliness tokens of the tuning workers, one per worker id.
pub const WORKERS_ALIVE: &str = "pida/workers/alive/*";

/// The liveliness token of worker `id`.
pub fn worker_alive_key(id: &str) -> String {
    format!("pida/workers/alive/{id}")
}

/// The evaluation queryable of worker `id`.
pub fn worker_eval_key(id: &str) -> String {
    format!("pida/workers/{id}/eval")
}

/// σ of x̂ as a receiver takes it: every element finite and ≥ 0.
pub fn check_sigma(sigma: &[f64; 12], k: u64) -> Result<(), String> {
    match sigma.iter().position(|s| !(s.is_finite() && *s >= 0.0)) {
        Some(i) => Err(format!(
            "σ of x̂_{k} element {i} = {} is not a finite, non-negative standard deviation",
            sigma[i]
        )),
        None => Ok(()),
    }
}

/// A sample's stamp as the estimator takes it: finite and not after the step's time t (a small
/// tolerance for the rounding of t = k·h).
pub fn check_taken(m: &Measurement, t: f64) -> Result<(), String> {
    match m.taken {
        Some(s) if !s.is_finite() => Err(format!("y at t = {t} s: its stamp {s} is not finite")),
        Some(s) if s > t + 1e-9 * t.abs().max(1.0) => {
            Err(format!("y at t = {t} s: taken at t = {s} s, in the future"))
        }
        _ => Ok(()),
    }
}

/// The first non-finite value of `values` with its index, for a sender's refusal.
pub fn first_non_finite(values: &[f64]) -> Option<(usize, f64)> {
    values.iter().copied().enumerate().find(|(_, v)| !v.is_finite())
}

pub use crate::codec::{
    HasEnvelope, HasNonce, Reject, Rejected, decode, decode_in, decode_versioned, encode, encode_step,
    new_nonce,
};

#[cfg(test)]
mod tests;

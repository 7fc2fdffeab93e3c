//! The controller line-up: which law flies (`pida`, `cascade`, `se3`), its gains file, its tunable
//! parameter vector (names, values, bounds) and the law itself behind one type, so that the
//! in-process loop, the zenoh peer and the tuner handle every controller the same way.

use plant::{Params, State};
use serde::{Deserialize, Serialize};

use crate::cascade::{Cascade, CascadeGains, CascadeState};
use crate::common::VelocitySource;
use crate::gains::{GainsError, PidaGains};
use crate::law::{Command, PidaLaw, PidaLawState, Setpoint};
use crate::se3::{Se3, Se3Gains, Se3State};

/// Which controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// The paper's PIDA law.
    #[default]
    Pida,
    /// The PX4 multicopter cascade.
    Cascade,
    /// Lee, Leok & McClamroch's geometric controller on SE(3).
    Se3,
}

impl ControllerKind {
    /// All of them, in table order.
    pub const ALL: [ControllerKind; 3] = [Self::Pida, Self::Cascade, Self::Se3];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Pida => "pida",
            Self::Cascade => "cascade",
            Self::Se3 => "se3",
        }
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown controller `{s}`: one of pida, cascade, se3"))
    }
}

/// `gains/cascade.toml`, compiled in.
pub const CASCADE_GAINS: &str = include_str!("../../gains/cascade.toml");
/// `gains/se3.toml`, compiled in.
pub const SE3_GAINS: &str = include_str!("../../gains/se3.toml");
/// `gains/pida-tuned.toml`, compiled in.
pub const PIDA_TUNED_GAINS: &str = include_str!("../../gains/pida-tuned.toml");
/// `gains/cascade-tuned.toml` (SDSA from `gains/cascade.toml`), compiled in.
pub const CASCADE_TUNED_GAINS: &str = include_str!("../../gains/cascade-tuned.toml");
/// `gains/se3-tuned.toml` (SDSA from `gains/se3.toml`), compiled in.
pub const SE3_TUNED_GAINS: &str = include_str!("../../gains/se3-tuned.toml");

/// A gains set of any controller. In a file the key `controller` (default `pida`, so the paper's
/// files read as before) says which; over the wire the same key tags the JSON object, and an object
/// without it is read as PIDA gains (setups and recordings written before the line-up).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "controller", rename_all = "lowercase")]
#[serde(try_from = "WireGains")]
pub enum ControllerGains {
    /// PIDA gains.
    Pida(PidaGains),
    /// Cascade gains.
    Cascade(CascadeGains),
    /// SE(3) gains.
    Se3(Se3Gains),
}

/// The serialised forms [`ControllerGains`] accepts.
#[derive(Deserialize)]
#[serde(untagged)]
enum WireGains {
    /// Tagged by `controller`.
    Tagged(TaggedGains),
    /// Untagged: PIDA gains as before the line-up.
    Legacy(PidaGains),
}

/// The tagged form (the one written).
#[derive(Deserialize)]
#[serde(tag = "controller", rename_all = "lowercase")]
enum TaggedGains {
    Pida(PidaGains),
    Cascade(CascadeGains),
    Se3(Se3Gains),
}

impl TryFrom<WireGains> for ControllerGains {
    type Error = String;
    fn try_from(w: WireGains) -> Result<Self, String> {
        let g = match w {
            WireGains::Tagged(TaggedGains::Pida(g)) | WireGains::Legacy(g) => Self::Pida(g),
            WireGains::Tagged(TaggedGains::Cascade(g)) => Self::Cascade(g),
            WireGains::Tagged(TaggedGains::Se3(g)) => Self::Se3(g),
        };
        g.validate("gains").map_err(|e| e.to_string())?;
        Ok(g)
    }
}

impl From<PidaGains> for ControllerGains {
    fn from(g: PidaGains) -> Self {
        Self::Pida(g)
    }
}

/// Bounds of the cascade's tunable numbers (ours: each about a decade around a working value,
/// filter time constants from two control periods up).
const CASCADE_BOUNDS: [(&str, f64, f64); 22] = [
    ("position_kp", 0.2, 5.0),
    ("altitude_kp", 0.2, 5.0),
    ("velocity.kp", 0.5, 10.0),
    ("velocity.ki", 0.0, 5.0),
    ("velocity.kd", 0.0, 2.0),
    ("velocity.tf", 0.005, 0.5),
    ("climb.kp", 0.5, 10.0),
    ("climb.ki", 0.0, 5.0),
    ("climb.kd", 0.0, 2.0),
    ("climb.tf", 0.005, 0.5),
    ("attitude_kp", 1.0, 40.0),
    ("yaw_kp", 0.05, 5.0),
    ("rate.kp", 2.0, 200.0),
    ("rate.ki", 0.0, 100.0),
    ("rate.kd", 0.0, 2.0),
    ("rate.tf", 0.002, 0.1),
    ("rate.lowpass", 0.0, 0.05),
    ("yaw_rate.kp", 0.1, 20.0),
    ("yaw_rate.ki", 0.0, 5.0),
    ("yaw_rate.kd", 0.0, 2.0),
    ("yaw_rate.tf", 0.002, 0.5),
    ("yaw_rate.lowpass", 0.0, 0.5),
];

/// Bounds of the SE(3) controller's tunable numbers (ours, as for the cascade).
const SE3_BOUNDS: [(&str, f64, f64); 12] = [
    ("kx", 0.1, 20.0),
    ("kv", 0.2, 10.0),
    ("ki", 0.0, 5.0),
    ("kx_z", 0.1, 20.0),
    ("kv_z", 0.2, 10.0),
    ("ki_z", 0.0, 5.0),
    ("kr", 1.0, 3000.0),
    ("kw", 1.0, 150.0),
    ("kr_yaw", 0.01, 20.0),
    ("kw_yaw", 0.05, 10.0),
    ("lowpass", 0.0, 0.05),
    ("lowpass_yaw", 0.0, 0.5),
];

fn cascade_slots(g: &mut CascadeGains) -> [&mut f64; 22] {
    let CascadeGains {
        position_kp,
        altitude_kp,
        velocity,
        climb,
        attitude_kp,
        yaw_kp,
        rate,
        yaw_rate,
        ..
    } = g;
    [
        position_kp,
        altitude_kp,
        &mut velocity.kp,
        &mut velocity.ki,
        &mut velocity.kd,
        &mut velocity.tf,
        &mut climb.kp,
        &mut climb.ki,
        &mut climb.kd,
        &mut climb.tf,
        attitude_kp,
        yaw_kp,
        &mut rate.kp,
        &mut rate.ki,
        &mut rate.kd,
        &mut rate.tf,
        &mut rate.lowpass,
        &mut yaw_rate.kp,
        &mut yaw_rate.ki,
        &mut yaw_rate.kd,
        &mut yaw_rate.tf,
        &mut yaw_rate.lowpass,
    ]
}

/// PIDA's gains as [`ControllerGains::named_values`] names them: the four channels, then the
/// position loop's five numbers.
const PIDA_NAMES: [&str; 25] = [
    "roll.kp",
    "roll.ki",
    "roll.kd",
    "roll.ka",
    "roll.tf",
    "pitch.kp",
    "pitch.ki",
    "pitch.kd",
    "pitch.ka",
    "pitch.tf",
    "yaw.kp",
    "yaw.ki",
    "yaw.kd",
    "yaw.ka",
    "yaw.tf",
    "altitude.kp",
    "altitude.ki",
    "altitude.kd",
    "altitude.ka",
    "altitude.tf",
    "position.kp",
    "position.ki",
    "position.kd",
    "position.ka",
    "position.tf",
];

fn pida_slots(g: &mut PidaGains) -> [&mut f64; 25] {
    let PidaGains {
        roll,
        pitch,
        yaw,
        altitude,
        position,
        ..
    } = g;
    [
        &mut roll.kp,
        &mut roll.ki,
        &mut roll.kd,
        &mut roll.ka,
        &mut roll.tf,
        &mut pitch.kp,
        &mut pitch.ki,
        &mut pitch.kd,
        &mut pitch.ka,
        &mut pitch.tf,
        &mut yaw.kp,
        &mut yaw.ki,
        &mut yaw.kd,
        &mut yaw.ka,
        &mut yaw.tf,
        &mut altitude.kp,
        &mut altitude.ki,
        &mut altitude.kd,
        &mut altitude.ka,
        &mut altitude.tf,
        &mut position.kp,
        &mut position.ki,
        &mut position.kd,
        &mut position.ka,
        &mut position.tf,
    ]
}

fn se3_slots(g: &mut Se3Gains) -> [&mut f64; 12] {
    let Se3Gains {
        kx,
        kv,
        ki,
        kx_z,
        kv_z,
        ki_z,
        kr,
        kw,
        kr_yaw,
        kw_yaw,
        lowpass,
        lowpass_yaw,
        ..
    } = g;
    [
        kx,
        kv,
        ki,
        kx_z,
        kv_z,
        ki_z,
        kr,
        kw,
        kr_yaw,
        kw_yaw,
        lowpass,
        lowpass_yaw,
    ]
}

impl ControllerGains {
    /// Parses and validates a gains file of any controller; `origin` names it in errors. The
    /// `controller` key picks the law (default `pida`).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, GainsError> {
        let parse = |message: String| GainsError::Parse {
            file: origin.to_owned(),
            message,
        };
        let mut table: toml::Table = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        // Where the gains came from (written by `pida tune`): read by whoever checks it, not the law.
        table.remove("provenance");
        let kind = match table.remove("controller") {
            None => ControllerKind::Pida,
            Some(toml::Value::String(s)) => s.parse().map_err(parse)?,
            Some(v) => return Err(parse(format!("`controller` must be a string, not {v}"))),
        };
        let rest = toml::to_string(&table).map_err(|e| parse(e.to_string()))?;
        let g = match kind {
            ControllerKind::Pida => return Ok(Self::Pida(PidaGains::from_toml_str(&rest, origin)?)),
            ControllerKind::Cascade => {
                Self::Cascade(toml::from_str(&rest).map_err(|e| parse(e.to_string()))?)
            }
            ControllerKind::Se3 => Self::Se3(toml::from_str(&rest).map_err(|e| parse(e.to_string()))?),
        };
        g.validate(origin)?;
        Ok(g)
    }

    /// The shipped gains of `kind`, what a user flies without `--gains`: the paper's table for PIDA
    /// (the law this product reproduces, so `pida fly step` is the paper's experiment), the tuned
    /// `gains/<kind>-tuned.toml` for the cascade and SE(3) (the best gains we ship for those laws;
    /// their hand-designed starts stay in `gains/<kind>.toml`, flown by file).
    pub fn shipped(kind: ControllerKind) -> Self {
        // The shipped files are checked by a test; failing here is a build defect, not user input.
        match kind {
            ControllerKind::Pida => Self::Pida(PidaGains::paper()),
            ControllerKind::Cascade => Self::from_toml_str(CASCADE_TUNED_GAINS, "gains/cascade-tuned.toml")
                .expect("gains/cascade-tuned.toml is valid"),
            ControllerKind::Se3 => Self::from_toml_str(SE3_TUNED_GAINS, "gains/se3-tuned.toml")
                .expect("gains/se3-tuned.toml is valid"),
        }
    }

    /// Which controller these gains are for.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Self::Pida(_) => ControllerKind::Pida,
            Self::Cascade(_) => ControllerKind::Cascade,
            Self::Se3(_) => ControllerKind::Se3,
        }
    }

    /// The PIDA gains, if these are.
    pub fn pida(&self) -> Option<&PidaGains> {
        match self {
            Self::Pida(g) => Some(g),
            _ => None,
        }
    }

    /// Checks every value; the error names the first offending key.
    pub fn validate(&self, origin: &str) -> Result<(), GainsError> {
        let bad = |(key, value, reason): (String, f64, &'static str)| GainsError::Invalid {
            file: origin.to_owned(),
            key,
            value,
            reason,
        };
        match self {
            Self::Pida(g) => g.validate(origin),
            Self::Cascade(g) => {
                g.limits.validate().map_err(bad)?;
                let mut c = g.clone();
                for ((name, _, _), v) in CASCADE_BOUNDS.iter().zip(cascade_slots(&mut c)) {
                    check_gain(name, *v).map_err(bad)?;
                }
                for (name, tf) in [
                    ("velocity.tf", g.velocity.tf),
                    ("climb.tf", g.climb.tf),
                    ("rate.tf", g.rate.tf),
                    ("yaw_rate.tf", g.yaw_rate.tf),
                ] {
                    if tf <= 0.0 {
                        return Err(bad((
                            name.into(),
                            tf,
                            "the derivative filter time constant must be > 0",
                        )));
                    }
                }
                Ok(())
            }
            Self::Se3(g) => {
                g.limits.validate().map_err(bad)?;
                let mut c = g.clone();
                for ((name, _, _), v) in SE3_BOUNDS.iter().zip(se3_slots(&mut c)) {
                    check_gain(name, *v).map_err(bad)?;
                }
                Ok(())
            }
        }
    }

    /// The gains as TOML text that [`ControllerGains::from_toml_str`] reads back.
    pub fn to_toml_string(&self) -> String {
        // Serialising plain structs of f64/bool/enums cannot fail.
        let body = match self {
            Self::Pida(g) => return g.to_toml_string(),
            Self::Cascade(g) => toml::to_string(g),
            Self::Se3(g) => toml::to_string(g),
        }
        .unwrap_or_default();
        format!("controller = \"{}\"\n{body}", self.kind().name())
    }

    /// Every gain a component FMU offers as a parameter, named as in the gains files (`roll.kp`,
    /// `position.tf`, `velocity.kd`, `kx`), with its value: PIDA's four channels and its position
    /// loop, the other laws' tunable numbers ([`ControllerGains::builtin_bounds`]). The order is
    /// the one [`ControllerGains::with_named_values`] takes.
    pub fn named_values(&self) -> Vec<(String, f64)> {
        let mut g = self.clone();
        match &mut g {
            Self::Pida(p) => pida_slots(p)
                .into_iter()
                .zip(PIDA_NAMES.iter())
                .map(|(v, n)| ((*n).to_owned(), *v))
                .collect(),
            other => {
                let kind = other.kind();
                Self::builtin_bounds(kind)
                    .iter()
                    .zip(other.builtin_values())
                    .map(|((n, _, _), v)| ((*n).to_owned(), v))
                    .collect()
            }
        }
    }

    /// A copy with the values of [`ControllerGains::named_values`] replaced by `x`, in that order
    /// (extra or missing entries are ignored/kept). The result is not validated: the caller does
    /// ([`ControllerGains::validate`]).
    pub fn with_named_values(&self, x: &[f64]) -> Self {
        match self {
            Self::Pida(p) => {
                let mut p = p.clone();
                for (s, v) in pida_slots(&mut p).into_iter().zip(x) {
                    *s = *v;
                }
                Self::Pida(p)
            }
            other => other.with_builtin_values(x),
        }
    }

    /// The names of the tunable numbers of a non-PIDA controller with their bounds; PIDA's come
    /// from its bounds file (`gains/bounds.toml`).
    pub fn builtin_bounds(kind: ControllerKind) -> &'static [(&'static str, f64, f64)] {
        match kind {
            ControllerKind::Pida => &[],
            ControllerKind::Cascade => &CASCADE_BOUNDS,
            ControllerKind::Se3 => &SE3_BOUNDS,
        }
    }

    /// The tunable numbers of a non-PIDA controller, in the order of [`ControllerGains::builtin_bounds`].
    pub fn builtin_values(&self) -> Vec<f64> {
        match self.clone() {
            Self::Pida(_) => Vec::new(),
            Self::Cascade(mut g) => cascade_slots(&mut g).map(|v| *v).to_vec(),
            Self::Se3(mut g) => se3_slots(&mut g).map(|v| *v).to_vec(),
        }
    }

    /// A copy with the tunable numbers of a non-PIDA controller replaced by `x` (in bounds order;
    /// extra or missing entries are ignored/kept).
    pub fn with_builtin_values(&self, x: &[f64]) -> Self {
        let mut out = self.clone();
        match &mut out {
            Self::Pida(_) => {}
            Self::Cascade(g) => {
                for (s, v) in cascade_slots(g).into_iter().zip(x) {
                    *s = *v;
                }
            }
            Self::Se3(g) => {
                for (s, v) in se3_slots(g).into_iter().zip(x) {
                    *s = *v;
                }
            }
        }
        out
    }
}

fn check_gain(name: &str, v: f64) -> Result<(), (String, f64, &'static str)> {
    if !v.is_finite() {
        return Err((name.into(), v, "must be finite"));
    }
    if v < 0.0 {
        return Err((name.into(), v, "must be >= 0"));
    }
    Ok(())
}

/// Any controller's memory, for snapshot/restore.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "controller", rename_all = "lowercase")]
pub enum FlightState {
    /// PIDA.
    Pida(PidaLawState),
    /// Cascade.
    Cascade(CascadeState),
    /// SE(3).
    Se3(Se3State),
}

/// Why a snapshot could not be restored.
#[derive(Debug, thiserror::Error)]
pub enum RestoreError {
    /// Not a snapshot.
    #[error("not a controller snapshot: {0}")]
    Malformed(String),
    /// A snapshot of another controller.
    #[error("a snapshot of controller `{found}` cannot restore controller `{expected}`")]
    WrongController {
        /// The controller restored.
        expected: &'static str,
        /// The snapshot's.
        found: &'static str,
    },
}

/// Any controller of the line-up, flying.
#[derive(Debug, Clone, PartialEq)]
pub enum FlightController {
    /// PIDA.
    Pida(Box<PidaLaw>),
    /// Cascade.
    Cascade(Box<Cascade>),
    /// SE(3).
    Se3(Box<Se3>),
}

impl FlightController {
    /// The controller of `gains` for `params`' airframe; `full_state_estimate` says whether the
    /// run's estimator estimates velocities (decides [`VelocitySource::Auto`]).
    pub fn new(gains: &ControllerGains, params: &Params, full_state_estimate: bool) -> Self {
        let resolve = |s: VelocitySource| match s {
            VelocitySource::Auto if full_state_estimate => VelocitySource::Estimate,
            VelocitySource::Auto => VelocitySource::Observer,
            other => other,
        };
        match gains {
            ControllerGains::Pida(g) => Self::Pida(Box::new(PidaLaw::new(g, params))),
            ControllerGains::Cascade(g) => {
                Self::Cascade(Box::new(Cascade::new(g, params, resolve(g.velocity_source))))
            }
            ControllerGains::Se3(g) => Self::Se3(Box::new(Se3::new(g, params, resolve(g.velocity_source)))),
        }
    }

    /// Takes an estimator's parameter estimates (mass, roll angular acceleration bias): PIDA feeds
    /// both forward ([`PidaLaw::adapt`]); the cascade and SE(3) laws take the mass (their
    /// thrust is mass times the demanded acceleration) and leave the roll bias to their integrators.
    /// Not part of a snapshot: the loop adapts before every step, so a restored controller is
    /// adapted again before it decides.
    pub fn adapt(&mut self, mass: f64, roll_bias: f64) {
        match self {
            Self::Pida(c) => c.adapt(mass, roll_bias),
            Self::Cascade(c) => c.adapt_mass(mass),
            Self::Se3(c) => c.adapt_mass(mass),
        }
    }

    /// One control period: setpoint and estimate at t_k, period h.
    pub fn step(&mut self, sp: &Setpoint, est: &State, h: f64) -> Command {
        match self {
            Self::Pida(c) => c.step(sp, est, h),
            Self::Cascade(c) => c.step(sp, est, h),
            Self::Se3(c) => c.step(sp, est, h),
        }
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        match self {
            Self::Pida(c) => c.reset(),
            Self::Cascade(c) => c.reset(),
            Self::Se3(c) => c.reset(),
        }
    }

    /// The whole memory (integrators, filters, observers).
    pub fn snapshot(&self) -> FlightState {
        match self {
            Self::Pida(c) => FlightState::Pida(c.snapshot()),
            Self::Cascade(c) => FlightState::Cascade(c.snapshot()),
            Self::Se3(c) => FlightState::Se3(c.snapshot()),
        }
    }

    /// The memory as bytes (JSON, every f64 exact).
    pub fn snapshot_bytes(&self) -> Vec<u8> {
        // Plain structs of f64 and bool: serialising cannot fail.
        serde_json::to_vec(&self.snapshot()).unwrap_or_default()
    }

    /// Restores a memory taken by [`FlightController::snapshot`] of the same controller.
    pub fn restore(&mut self, s: &FlightState) -> Result<(), RestoreError> {
        match (self, s) {
            (Self::Pida(c), FlightState::Pida(s)) => c.restore(s),
            (Self::Cascade(c), FlightState::Cascade(s)) => c.restore(s),
            (Self::Se3(c), FlightState::Se3(s)) => c.restore(s),
            (me, s) => {
                let found = match s {
                    FlightState::Pida(_) => "pida",
                    FlightState::Cascade(_) => "cascade",
                    FlightState::Se3(_) => "se3",
                };
                return Err(RestoreError::WrongController {
                    expected: me.kind().name(),
                    found,
                });
            }
        }
        Ok(())
    }

    /// Restores from [`FlightController::snapshot_bytes`].
    pub fn restore_bytes(&mut self, bytes: &[u8]) -> Result<(), RestoreError> {
        let s: FlightState =
            serde_json::from_slice(bytes).map_err(|e| RestoreError::Malformed(e.to_string()))?;
        self.restore(&s)
    }

    /// Which controller.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Self::Pida(_) => ControllerKind::Pida,
            Self::Cascade(_) => ControllerKind::Cascade,
            Self::Se3(_) => ControllerKind::Se3,
        }
    }
}

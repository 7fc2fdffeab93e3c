//! Gains files (TOML): one table per channel, the law's options, the position loop.

use serde::{Deserialize, Serialize};

use crate::channel::{AntiWindup, ChannelGains, DerivativeOn};

/// Why a gains file was refused. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum GainsError {
    /// Not TOML, an unknown key, a missing channel or key, or a wrong type (the parser names the key).
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// The parser's message.
        message: String,
    },
    /// A value out of range.
    #[error("{file}: `{key}` = {value}: {reason}")]
    Invalid {
        /// The file.
        file: String,
        /// Dotted key, e.g. `roll.tf`.
        key: String,
        /// The value.
        value: f64,
        /// Why it is refused.
        reason: &'static str,
    },
}

/// The outer position loop (ours: the paper has none). It maps north/east errors to accelerations
/// with a PIDA channel each (derivative on the error: trajectories are smooth), then to roll/pitch
/// references, limited to `tilt_limit_deg`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PositionGains {
    /// Off: position references are ignored and the attitude references are the scenario's.
    pub enabled: bool,
    /// Proportional gain, (m/s²)/m.
    pub kp: f64,
    /// Integral gain, (m/s²)/(m·s).
    pub ki: f64,
    /// Derivative gain, (m/s²)/(m/s).
    pub kd: f64,
    /// Acceleration gain, (m/s²)/(m/s²).
    pub ka: f64,
    /// Derivative filter time constant, s.
    pub tf: f64,
    /// Largest roll or pitch reference the loop may command, degrees.
    pub tilt_limit_deg: f64,
    /// Time constant of a low-pass on the roll/pitch references the loop commands, s (0: none, the
    /// default, as flown with the paper's gains). The loop's derivative sees the position noise
    /// (0.02 m by default): unfiltered, a roll/pitch loop stiff enough to reject the paper's roll
    /// disturbance turns it into torque noise at the limits.
    pub reference_lowpass: f64,
}

impl Default for PositionGains {
    /// Our choice: a 1 rad/s, ζ = 0.8 outer loop with a 0.5 s derivative filter, several times
    /// slower than the attitude loops so the cascade does not fight. On the noisy spiral, faster
    /// loops or shorter filters pass the position noise into the roll/pitch references, saturate the
    /// mixer and starve the collective (kp 2, kd 2.4, Tf 0.1: 0.22 m RMSE but the altitude runs away);
    /// this choice gives about 0.43 m RMSE with the altitude held, 0.18 m with the trajectory's
    /// acceleration fed forward. 20° tilt keeps the small-angle mapping accurate.
    fn default() -> Self {
        Self {
            enabled: true,
            kp: 1.0,
            ki: 0.0,
            kd: 1.6,
            ka: 0.0,
            tf: 0.5,
            tilt_limit_deg: 20.0,
            reference_lowpass: 0.0,
        }
    }
}

impl PositionGains {
    /// The channel gains of the north and east loops.
    pub fn channel(&self) -> ChannelGains {
        ChannelGains {
            kp: self.kp,
            ki: self.ki,
            kd: self.kd,
            ka: self.ka,
            tf: self.tf,
        }
    }
}

/// Channel output limits, as fractions of what the rotors can deliver around hover (ours: the paper
/// gives none).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Roll and pitch torque limit as a fraction of l·F_max. Default 1.
    pub roll_pitch: f64,
    /// Yaw torque limit as a fraction of the hover yaw authority c·m·g (all of the differential
    /// thrust the rotors have while carrying the weight). Default 0.5: the mixer keeps yaw before
    /// collective, and a saturated yaw channel at full authority leaves the altitude channel no
    /// thrust range at all (with the paper's c the yaw channel saturates for most of a 30° step).
    pub yaw: f64,
    /// Share of the yaw room the mixer has left beside roll, pitch and the collective at this step
    /// that the yaw channel may use, in (0, 1]. Default 0.9: the yaw demand then never makes the
    /// mixer cut, and the margin absorbs the room's own jitter under sensor noise.
    #[serde(default = "default_yaw_room")]
    pub yaw_room: f64,
}

fn default_yaw_room() -> f64 {
    0.9
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            roll_pitch: 1.0,
            yaw: 0.5,
            yaw_room: default_yaw_room(),
        }
    }
}

/// Reference generators ahead of the yaw and altitude channels (ours: the paper has none). A step
/// command becomes a time-optimal reference of bounded acceleration (accelerate, then brake along
/// sqrt(2·a·|e|)), which a linear law can track without saturating: with the paper's c the whole
/// yaw authority is 2.4e-4 N·m, and a linear PD on a 30° step either overshoots or crawls (its
/// switching line is straight, the time-optimal one a parabola). Zero switches a generator off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Prefilter {
    /// The yaw reference's largest acceleration, as a fraction of the hover yaw authority c·m·g/Izz,
    /// in [0, 1].
    pub yaw: f64,
    /// The altitude reference's largest acceleration, m/s² (≥ 0).
    pub altitude: f64,
}

/// A complete gains set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidaGains {
    /// What the derivative and acceleration terms act on (default: the measurement).
    #[serde(default)]
    pub derivative_on: DerivativeOn,
    /// Integrator behaviour under saturation (default: conditional integration).
    #[serde(default)]
    pub anti_windup: AntiWindup,
    /// Roll channel: error in rad, output roll torque u_φ in N·m.
    pub roll: ChannelGains,
    /// Pitch channel: error in rad, output pitch torque u_θ in N·m.
    pub pitch: ChannelGains,
    /// Yaw channel: error in rad, output yaw torque u_ψ in N·m.
    pub yaw: ChannelGains,
    /// Altitude channel: error in m, output thrust in N added to the hover/tilt feed-forward.
    pub altitude: ChannelGains,
    /// The outer position loop.
    #[serde(default)]
    pub position: PositionGains,
    /// Channel output limits.
    #[serde(default)]
    pub limits: Limits,
    /// Reference generators (off by default, as in the paper).
    #[serde(default)]
    pub prefilter: Prefilter,
}

/// `gains/paper.toml`, compiled in so that the default needs no file.
pub const PAPER_GAINS: &str = include_str!("../../gains/paper.toml");
/// `gains/paper-literal.toml`: the paper's literal law (derivative and acceleration on the error).
pub const PAPER_LITERAL_GAINS: &str = include_str!("../../gains/paper-literal.toml");

impl PidaGains {
    /// Parses and validates gains; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, GainsError> {
        let gains: PidaGains = toml::from_str(text).map_err(|e| GainsError::Parse {
            file: origin.to_owned(),
            message: e.to_string(),
        })?;
        gains.validate(origin)?;
        Ok(gains)
    }

    /// The shipped paper gains.
    pub fn paper() -> Self {
        // The shipped file is checked by a test; failing here is a build defect, not user input.
        Self::from_toml_str(PAPER_GAINS, "gains/paper.toml").expect("gains/paper.toml is valid")
    }

    /// The shipped paper gains under the paper's literal law (derivative on the error).
    pub fn paper_literal() -> Self {
        // As for `paper`: a test checks the shipped file.
        Self::from_toml_str(PAPER_LITERAL_GAINS, "gains/paper-literal.toml")
            .expect("gains/paper-literal.toml is valid")
    }

    /// Checks every value; the error names the first offending key.
    pub fn validate(&self, file: &str) -> Result<(), GainsError> {
        let bad = |key: String, value: f64, reason: &'static str| GainsError::Invalid {
            file: file.to_owned(),
            key,
            value,
            reason,
        };
        let p = &self.position;
        for (name, g) in [
            ("roll", self.roll),
            ("pitch", self.pitch),
            ("yaw", self.yaw),
            ("altitude", self.altitude),
            ("position", p.channel()),
        ] {
            for (k, v) in [
                ("kp", g.kp),
                ("ki", g.ki),
                ("kd", g.kd),
                ("ka", g.ka),
                ("tf", g.tf),
            ] {
                if !v.is_finite() {
                    return Err(bad(format!("{name}.{k}"), v, "must be finite"));
                }
                if v < 0.0 {
                    return Err(bad(format!("{name}.{k}"), v, "must be >= 0"));
                }
            }
            if g.tf <= 0.0 {
                return Err(bad(
                    format!("{name}.tf"),
                    g.tf,
                    "the derivative filter time constant must be > 0",
                ));
            }
        }
        if !(p.reference_lowpass.is_finite() && (0.0..=1.0).contains(&p.reference_lowpass)) {
            return Err(bad(
                "position.reference_lowpass".into(),
                p.reference_lowpass,
                "must be in [0, 1] s",
            ));
        }
        if !(p.tilt_limit_deg.is_finite() && p.tilt_limit_deg > 0.0 && p.tilt_limit_deg < 60.0) {
            return Err(bad(
                "position.tilt_limit_deg".into(),
                p.tilt_limit_deg,
                "must be in (0, 60) degrees",
            ));
        }
        for (k, v) in [
            ("limits.roll_pitch", self.limits.roll_pitch),
            ("limits.yaw", self.limits.yaw),
            ("limits.yaw_room", self.limits.yaw_room),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                return Err(bad(k.into(), v, "must be in (0, 1]"));
            }
        }
        let pf = &self.prefilter;
        if !(pf.yaw.is_finite() && (0.0..=1.0).contains(&pf.yaw)) {
            return Err(bad("prefilter.yaw".into(), pf.yaw, "must be in [0, 1]"));
        }
        if !(pf.altitude.is_finite() && pf.altitude >= 0.0) {
            return Err(bad(
                "prefilter.altitude".into(),
                pf.altitude,
                "must be finite and >= 0",
            ));
        }
        if let AntiWindup::BackCalculation { tt } = self.anti_windup
            && !(tt.is_finite() && tt > 0.0)
        {
            return Err(bad("anti_windup.tt".into(), tt, "must be finite and > 0"));
        }
        Ok(())
    }

    /// The gains as TOML text that [`PidaGains::from_toml_str`] reads back.
    pub fn to_toml_string(&self) -> String {
        // Serialising plain structs of f64/bool/enums cannot fail.
        toml::to_string(self).unwrap_or_default()
    }
}

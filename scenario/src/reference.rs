//! The reference signals a scenario's controller tracks: hold, step, spiral, with the trajectory's
//! velocity and acceleration where it has them.

use serde::{Deserialize, Serialize};

use crate::{Initial, ScenarioError, Setpoint};

/// 1/(2π) rad/s, the paper's spiral ω.
pub const PAPER_SPIRAL_OMEGA: f64 = 1.0 / (2.0 * std::f64::consts::PI);

/// The reference the controller tracks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Reference {
    /// Hold the initial attitude and altitude (no position reference: the vehicle may drift; the
    /// paper's open-loop hover).
    Hover,
    /// Hold the initial position, altitude and heading with the position loop (the benchmark's
    /// hover in noise and disturbance rejection).
    Hold,
    /// Step commands applied after a delay (paper: φ = −5°, θ = 10°, ψ = 30°, altitude 50 → 20 m, 2 s).
    Step {
        /// Time before the commands apply, s.
        delay: f64,
        /// Commanded roll, degrees.
        roll_deg: f64,
        /// Commanded pitch, degrees.
        pitch_deg: f64,
        /// Commanded yaw, degrees.
        yaw_deg: f64,
        /// Commanded altitude, m.
        altitude: f64,
    },
    /// The paper's spiral: x = a·sin(3ωt) + a·cos(ωt), y = a·sin(ωt) + a·cos(3ωt), h = climb·t,
    /// applied as offsets from the start point (so the reference starts where the vehicle is).
    Spiral {
        /// ω, rad/s. Paper: 1/(2π).
        #[serde(default = "paper_omega")]
        omega: f64,
        /// a, m. Paper: 2.
        #[serde(default = "paper_amplitude")]
        amplitude: f64,
        /// Climb rate, m/s. Paper: 0.3.
        #[serde(default = "paper_climb")]
        climb_rate: f64,
    },
}

fn paper_omega() -> f64 {
    PAPER_SPIRAL_OMEGA
}
fn paper_amplitude() -> f64 {
    2.0
}
fn paper_climb() -> f64 {
    0.3
}

impl Reference {
    /// A step reference's delay, s, and its targets in channel order (roll, pitch, yaw in rad;
    /// altitude in m); `None` for any other reference.
    pub fn step_targets(&self) -> Option<(f64, [f64; 4])> {
        match *self {
            Reference::Step {
                delay,
                roll_deg,
                pitch_deg,
                yaw_deg,
                altitude,
            } => Some((
                delay,
                [
                    roll_deg.to_radians(),
                    pitch_deg.to_radians(),
                    yaw_deg.to_radians(),
                    altitude,
                ],
            )),
            _ => None,
        }
    }

    /// The setpoint at time `t` for a run that started at `initial`.
    pub fn setpoint(&self, t: f64, initial: &Initial) -> Setpoint {
        let hold = Setpoint {
            attitude: initial.attitude_deg.map(f64::to_radians),
            altitude: initial.altitude,
            position: None,
            acceleration: None,
            velocity: None,
        };
        match *self {
            Reference::Hover => hold,
            Reference::Hold => Setpoint {
                attitude: [0.0, 0.0, initial.attitude_deg[2].to_radians()],
                position: Some(initial.position),
                acceleration: Some([0.0; 2]),
                velocity: Some([0.0; 3]),
                ..hold
            },
            Reference::Step {
                delay,
                roll_deg,
                pitch_deg,
                yaw_deg,
                altitude,
            } => {
                if t < delay {
                    hold
                } else {
                    Setpoint {
                        attitude: [
                            roll_deg.to_radians(),
                            pitch_deg.to_radians(),
                            yaw_deg.to_radians(),
                        ],
                        altitude,
                        position: None,
                        acceleration: None,
                        velocity: None,
                    }
                }
            }
            Reference::Spiral {
                omega,
                amplitude,
                climb_rate,
            } => {
                let a = amplitude;
                let wt = omega * t;
                // Offsets from the start: subtract the shape's value at t = 0, which is (a, a).
                let x = a * (3.0 * wt).sin() + a * wt.cos() - a;
                let y = a * wt.sin() + a * (3.0 * wt).cos() - a;
                let w2 = omega * omega;
                let ax = -9.0 * a * w2 * (3.0 * wt).sin() - a * w2 * wt.cos();
                let ay = -a * w2 * wt.sin() - 9.0 * a * w2 * (3.0 * wt).cos();
                let vx = 3.0 * a * omega * (3.0 * wt).cos() - a * omega * wt.sin();
                let vy = a * omega * wt.cos() - 3.0 * a * omega * (3.0 * wt).sin();
                Setpoint {
                    attitude: [0.0, 0.0, initial.attitude_deg[2].to_radians()],
                    altitude: initial.altitude + climb_rate * t,
                    position: Some([initial.position[0] + x, initial.position[1] + y]),
                    acceleration: Some([ax, ay]),
                    velocity: Some([vx, vy, climb_rate]),
                }
            }
        }
    }
}

impl Reference {
    /// Checks the reference's numbers; `bad(key, value, reason)` makes the error that names the
    /// scenario's source.
    pub(crate) fn check(
        &self,
        bad: &dyn Fn(&str, String, &str) -> ScenarioError,
    ) -> Result<(), ScenarioError> {
        let finite = |key: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(bad(key, v.to_string(), "must be finite"))
            }
        };
        match self {
            Reference::Hover | Reference::Hold => {}
            Reference::Step {
                delay,
                roll_deg,
                pitch_deg,
                yaw_deg,
                altitude,
            } => {
                finite("reference.delay", *delay)?;
                if *delay < 0.0 {
                    return Err(bad("reference.delay", delay.to_string(), "must be >= 0 s"));
                }
                finite("reference.roll_deg", *roll_deg)?;
                finite("reference.pitch_deg", *pitch_deg)?;
                finite("reference.yaw_deg", *yaw_deg)?;
                finite("reference.altitude", *altitude)?;
                for (k, v) in [
                    ("reference.roll_deg", roll_deg),
                    ("reference.pitch_deg", pitch_deg),
                ] {
                    if v.abs() >= 89.0 {
                        return Err(bad(k, v.to_string(), "must be within ±89°"));
                    }
                }
            }
            Reference::Spiral {
                omega,
                amplitude,
                climb_rate,
            } => {
                finite("reference.omega", *omega)?;
                finite("reference.amplitude", *amplitude)?;
                finite("reference.climb_rate", *climb_rate)?;
                if *omega <= 0.0 {
                    return Err(bad("reference.omega", omega.to_string(), "must be > 0 rad/s"));
                }
                if *amplitude < 0.0 {
                    return Err(bad(
                        "reference.amplitude",
                        amplitude.to_string(),
                        "must be >= 0 m",
                    ));
                }
            }
        }
        Ok(())
    }
}

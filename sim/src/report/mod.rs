//! Metrics of a recorded run: per channel step-response and effort figures, and for trajectories the
//! position error.

use plant::Params;
use scenario::Scenario;
use serde::Serialize;
use tuner::metrics::{ChannelMetrics, settling_bound};

use crate::Sample;

mod running;
pub use running::Running;

/// Channel names in channel order.
pub const CHANNELS: [&str; 4] = ["roll", "pitch", "yaw", "altitude"];

/// Every metric of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunMetrics {
    /// Scenario name.
    pub scenario: String,
    /// A label for the variant (gains file, derivative mode).
    pub label: String,
    /// Seed.
    pub seed: u64,
    /// Simulated time reached, s.
    pub duration: f64,
    /// Per channel.
    pub channels: Vec<ChannelMetrics>,
    /// Horizontal position RMSE against the trajectory, m (trajectories only).
    pub position_rmse: Option<f64>,
    /// Largest horizontal position error, m (trajectories only).
    pub position_max_error: Option<f64>,
    /// RMS of estimate − truth per state the controller uses (φ, θ, ψ in rad, p, q, r in rad/s,
    /// altitude in m, w in m/s).
    pub estimation_rmse: Vec<(String, f64)>,
    /// Mean wall time per estimator update, µs (filled in by the caller, who timed the run).
    pub estimator_us_per_update: Option<f64>,
    /// Time-averaged diagonal NEES Σ((estimate − truth)/σ)² from t = 1 s (12 when the stated σ are
    /// honest), for an estimator that states σ.
    pub estimator_nees: Option<f64>,
    /// How long the estimator's health flag said `diverged`, s, for an estimator that watches its
    /// innovations (0 for a healthy run).
    pub estimator_diverged_s: Option<f64>,
}

/// The reference of channel `c` the controller tracked.
fn reference(s: &Sample, c: usize) -> f64 {
    if c < 3 {
        s.command
            .map_or(s.setpoint.attitude[c], |cmd| cmd.attitude_ref[c])
    } else {
        s.setpoint.altitude
    }
}

/// The settling-time target of channel `c` (roll, pitch, yaw, altitude) for a step of `distance`
/// on `p`'s airframe, as the flight targets set it: 2 s for roll and pitch (the paper's), 1.5× the
/// bang-bang bound for yaw, 2× for altitude (2 % band).
pub fn settling_target(p: &Params, c: usize, distance: f64) -> f64 {
    let (a_go, a_stop) = axis_accelerations(p, c, distance);
    let bound = settling_bound(distance, 0.02 * distance.abs(), a_go, a_stop);
    match c {
        0 | 1 => 2.0,
        2 => 1.5 * bound,
        _ => 2.0 * bound,
    }
}

/// Computes the metrics of `samples` (as handed out by [`crate::Episode::run`]): the same as
/// pushing each into a [`Running`], which is how a flight computes them without keeping its samples.
pub fn metrics(scenario: &Scenario, label: &str, seed: u64, samples: &[Sample]) -> RunMetrics {
    let mut running = Running::new(scenario);
    for s in samples {
        running.push(s);
    }
    running.metrics(label, seed)
}

/// The largest accelerations the actuators allow on channel `c`, towards a step of sign `step` and
/// back: roll/pitch l·F_max/I, yaw 2c·F_max/Izz (two rotors at F_max, two off), altitude g down
/// (rotors off) and 4F_max/m − g up. They ignore coupling (the rotational bounds assume the whole
/// torque is free), so they are optimistic: a real settling time can only be longer.
pub fn axis_accelerations(p: &Params, c: usize, step: f64) -> (f64, f64) {
    match c {
        0 => (
            p.arm_length * p.max_thrust / p.ixx,
            p.arm_length * p.max_thrust / p.ixx,
        ),
        1 => (
            p.arm_length * p.max_thrust / p.iyy,
            p.arm_length * p.max_thrust / p.iyy,
        ),
        2 => {
            let a = 2.0 * p.yaw_coefficient * p.max_thrust / p.izz;
            (a, a)
        }
        _ => {
            let up = 4.0 * p.max_thrust / p.mass - p.gravity;
            let down = p.gravity;
            if step < 0.0 { (down, up) } else { (up, down) }
        }
    }
}

//! Metrics of a recorded run: per channel step-response and effort figures, and for trajectories the
//! position error.

use plant::Params;
use scenario::{Reference, Scenario};
use serde::Serialize;
use tuner::metrics::{
    ChannelMetrics, jitter, overshoot_pct, rms, rms_diff, settling_bound, settling_time, steady_state_error,
};

use crate::Sample;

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

/// The response of channel `c` (true roll, pitch, yaw in rad; altitude in m).
fn response(s: &Sample, c: usize) -> f64 {
    if c < 3 {
        s.truth.euler()[c]
    } else {
        s.truth.altitude()
    }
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

/// Computes the metrics of `samples` (as handed out by [`crate::Episode::run`]).
pub fn metrics(scenario: &Scenario, label: &str, seed: u64, samples: &[Sample]) -> RunMetrics {
    let params = scenario.plant_params();
    let t: Vec<f64> = samples.iter().map(|s| s.t).collect();
    let time_saturated = samples
        .iter()
        .filter(|s| s.command.is_some_and(|c| c.saturated))
        .count() as f64
        * scenario.period;
    let mut channels = Vec::with_capacity(4);
    let mut y = Vec::with_capacity(samples.len());
    let mut r = Vec::with_capacity(samples.len());
    let mut u = Vec::with_capacity(samples.len());
    for (c, name) in CHANNELS.iter().enumerate() {
        y.clear();
        r.clear();
        u.clear();
        for s in samples {
            y.push(response(s, c));
            r.push(reference(s, c));
            u.push(s.command.map_or(0.0, |cmd| cmd.wrench[c]));
        }
        let (mut overshoot, mut settling, mut bound) = (None, None, None);
        if let Reference::Step {
            delay,
            roll_deg,
            pitch_deg,
            yaw_deg,
            altitude,
        } = scenario.reference
        {
            let y0 = y.first().copied().unwrap_or(0.0);
            let target = [
                roll_deg.to_radians(),
                pitch_deg.to_radians(),
                yaw_deg.to_radians(),
                altitude,
            ][c];
            let band = 0.02 * (target - y0).abs();
            overshoot = overshoot_pct(&t, &y, y0, target, delay);
            settling = settling_time(&t, &y, target, band, delay);
            let (a_go, a_stop) = axis_accelerations(&params, c, target - y0);
            bound = Some(settling_bound(target - y0, band, a_go, a_stop));
        }
        let target_end = r.last().copied().unwrap_or(0.0);
        channels.push(ChannelMetrics {
            channel: name,
            overshoot_pct: overshoot,
            settling_time: settling,
            settling_bound: bound,
            settling_ratio: settling
                .zip(bound)
                .map(|(s, b)| if b > 0.0 { s / b } else { f64::INFINITY }),
            steady_state_error: steady_state_error(&t, &y, target_end, 1.0),
            rms_error: rms_diff(&r, &y),
            peak_effort: u.iter().fold(0.0_f64, |m, v| m.max(v.abs())),
            rms_effort: rms(&u),
            time_saturated,
            jitter: jitter(&y),
        });
    }
    let (mut position_rmse, mut position_max_error) = (None, None);
    if samples.iter().any(|s| s.setpoint.position.is_some()) {
        let err: Vec<f64> = samples
            .iter()
            .filter_map(|s| {
                s.setpoint
                    .position
                    .map(|[n, e]| ((s.truth.x[0] - n).powi(2) + (s.truth.x[1] - e).powi(2)).sqrt())
            })
            .collect();
        position_rmse = Some(rms(&err));
        position_max_error = Some(err.iter().fold(0.0_f64, |m, v| m.max(*v)));
    }
    let est = |name: &str, f: &dyn Fn(&Sample) -> f64| {
        let v: Vec<f64> = samples.iter().map(f).collect();
        (name.to_owned(), rms(&v))
    };
    use plant::state::{P, PHI, PSI, Q, R, THETA, W};
    let estimation_rmse = vec![
        est("phi", &|s| s.estimate.x[PHI] - s.truth.x[PHI]),
        est("theta", &|s| s.estimate.x[THETA] - s.truth.x[THETA]),
        est("psi", &|s| s.estimate.x[PSI] - s.truth.x[PSI]),
        est("p", &|s| s.estimate.x[P] - s.truth.x[P]),
        est("q", &|s| s.estimate.x[Q] - s.truth.x[Q]),
        est("r", &|s| s.estimate.x[R] - s.truth.x[R]),
        est("altitude", &|s| s.estimate.altitude() - s.truth.altitude()),
        est("w", &|s| s.estimate.x[W] - s.truth.x[W]),
    ];
    let mut consistency = crate::consistency::Consistency::new(1.0);
    for s in samples {
        consistency.push(s);
    }
    let period = samples.get(1).map_or(0.0, |s| s.t) - samples.first().map_or(0.0, |s| s.t);
    let watched = samples.iter().any(|s| s.health.is_some());
    let diverged = samples
        .iter()
        .filter(|s| s.health == Some(crate::Health::Diverged))
        .count();
    RunMetrics {
        estimation_rmse,
        estimator_us_per_update: None,
        estimator_nees: consistency.report().nees,
        estimator_diverged_s: watched.then_some(diverged as f64 * period),
        scenario: scenario.name.clone(),
        label: label.to_owned(),
        seed,
        duration: samples.last().map_or(0.0, |s| s.t),
        channels,
        position_rmse,
        position_max_error,
    }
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

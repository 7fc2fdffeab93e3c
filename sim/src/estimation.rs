//! One in-loop estimator flight read against the truth: what `pida bench estimators` runs per
//! row and what the estimator tests assert on.
//!
//! Why in the loop: an estimator replayed on a recorded flight never meets the consequences of its
//! own errors; here the controller flies on the estimate, so a filter that lags or loses the
//! vehicle shows it in the flight as well as in its numbers.

use controller::ControllerGains;
use plant::state::{PHI, X, Y};
use scenario::Scenario;

use crate::consistency::{Consistency, ConsistencyReport};
use crate::{Episode, EstimatorKind, Health, Outcome, SimError};

/// How far the estimate may be from the truth for the flight to count as held, m (position).
pub const HELD_POSITION: f64 = 0.5;
/// The same for altitude, m.
pub const HELD_ALTITUDE: f64 = 0.5;
/// The latency search's range, s: the lag of the estimate is sought in [−range, +range].
pub const LAG_RANGE: f64 = 0.12;

/// What one flight says of its estimator.
#[derive(Debug, Clone, serde::Serialize)]
pub struct EstimatorFlight {
    /// How the run ended.
    pub outcome: String,
    /// Completed, and the estimate stayed within [`HELD_POSITION`] / [`HELD_ALTITUDE`] of the truth.
    pub held: bool,
    /// Error and consistency from t = 1 s.
    pub consistency: ConsistencyReport,
    /// Largest |estimate − truth| of the position, m.
    pub max_position_error: f64,
    /// Largest |estimate − truth| of the altitude, m.
    pub max_altitude_error: f64,
    /// The shift of the roll estimate against the truth that fits best, s (positive: the estimate
    /// lags); from t = 1 s.
    pub roll_lag: f64,
    /// Time the mixer cut something, s.
    pub saturated: f64,
    /// Time the estimator's health flag said `diverged`, s (`None`: it watches nothing).
    pub diverged: Option<f64>,
    /// The last estimated mass, kg, and its time-average over the last half of the flight.
    pub mass: Option<(f64, f64)>,
    /// The estimated mass at t = 2 s, kg.
    pub mass_at_2s: Option<f64>,
    /// Wall time per estimator update, µs.
    pub us_per_update: f64,
}

/// Flies `scenario` with `gains` and `kind` from `seed`, in process.
pub fn fly(
    scenario: &Scenario,
    gains: &ControllerGains,
    kind: EstimatorKind,
    seed: u64,
) -> Result<EstimatorFlight, SimError> {
    let mut ep = Episode::flying(scenario, gains, seed, kind)?;
    let h = scenario.period;
    let mut c = Consistency::new(1.0);
    let (mut max_pos, mut max_alt, mut sat, mut diverged, mut watched) =
        (0.0_f64, 0.0_f64, 0u64, 0u64, false);
    let (mut mass, mut mass_at_2s, mut mass_sum, mut mass_n) = (None, None, 0.0, 0u64);
    let half = scenario.duration / 2.0;
    let (mut roll_est, mut roll_true) = (Vec::new(), Vec::new());
    let outcome = ep.run(|s| {
        c.push(s);
        let e = s.estimate.x - s.truth.x;
        max_pos = max_pos.max((e[X].powi(2) + e[Y].powi(2)).sqrt());
        max_alt = max_alt.max((s.estimate.altitude() - s.truth.altitude()).abs());
        if s.command.is_some_and(|c| c.saturated) {
            sat += 1;
        }
        if let Some(hl) = s.health {
            watched = true;
            if hl == Health::Diverged {
                diverged += 1;
            }
        }
        if let Some(p) = s.parameters {
            mass = Some(p.mass);
            if mass_at_2s.is_none() && s.t >= 2.0 {
                mass_at_2s = Some(p.mass);
            }
            if s.t >= half {
                mass_sum += p.mass;
                mass_n += 1;
            }
        }
        if s.t >= 1.0 {
            roll_est.push(s.estimate.x[PHI]);
            roll_true.push(s.truth.x[PHI]);
        }
    });
    let completed = outcome == Outcome::Completed;
    Ok(EstimatorFlight {
        outcome: outcome.status(),
        held: completed && max_pos < HELD_POSITION && max_alt < HELD_ALTITUDE,
        consistency: c.report(),
        max_position_error: max_pos,
        max_altitude_error: max_alt,
        roll_lag: best_lag(&roll_est, &roll_true, h),
        saturated: sat as f64 * h,
        diverged: watched.then_some(diverged as f64 * h),
        mass: mass.map(|m| (m, if mass_n > 0 { mass_sum / mass_n as f64 } else { m })),
        mass_at_2s,
        us_per_update: ep.estimator_seconds_per_update() * 1e6,
    })
}

/// The shift τ (a whole number of periods within ±[`LAG_RANGE`]) that minimises the mean square
/// of est(t) − truth(t − τ): how late the estimate is.
pub fn best_lag(est: &[f64], truth: &[f64], h: f64) -> f64 {
    let n = est.len().min(truth.len());
    let range = (LAG_RANGE / h).round() as i64;
    if n as i64 <= 2 * range + 1 {
        return 0.0;
    }
    let mut best = (f64::INFINITY, 0i64);
    for lag in -range..=range {
        let r = range as usize;
        let sum: f64 = est[r..n - r]
            .iter()
            .enumerate()
            .map(|(i, e)| (e - truth[((i + r) as i64 - lag) as usize]).powi(2))
            .sum();
        if sum < best.0 {
            best = (sum, lag);
        }
    }
    best.1 as f64 * h
}

#[cfg(test)]
mod tests {
    use super::best_lag;

    #[test]
    fn the_lag_of_a_delayed_copy_is_its_delay() {
        let h = 1e-3;
        let truth: Vec<f64> = (0..3000).map(|i| (i as f64 * h * 7.0).sin()).collect();
        for d in [0usize, 5, 20, 50] {
            let est: Vec<f64> = (0..3000usize).map(|i| truth[i.saturating_sub(d)]).collect();
            assert!(
                (best_lag(&est, &truth, h) - d as f64 * h).abs() < 1e-12,
                "delay {d}"
            );
        }
    }
}

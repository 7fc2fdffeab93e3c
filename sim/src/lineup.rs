//! The controller line-up flown side by side: one row per controller × scenario × estimator, medians
//! over seeds (what `pida bench controllers` writes).

use controller::ControllerGains;
use scenario::Scenario;
use serde::Serialize;

use crate::report::{RunMetrics, metrics};
use crate::{Episode, EstimatorKind, Outcome, Sample};

/// One channel's medians.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelRow {
    /// roll, pitch, yaw or altitude.
    pub channel: String,
    /// Overshoot, % (null where the scenario has no step or the channel did not move).
    pub overshoot_pct: Option<f64>,
    /// 2 % settling time after the step, s (null where it never settled or there is no step).
    pub settling_s: Option<f64>,
    /// The bang-bang settling bound from the actuator limits, s (steps only).
    pub bound_s: Option<f64>,
    /// RMS of the channel's demand (N·m or N).
    pub rms_effort: f64,
}

/// One row of the benchmark.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchRow {
    /// Controller name.
    pub controller: String,
    /// Gains file name.
    pub gains: String,
    /// Scenario name.
    pub scenario: String,
    /// Estimator name.
    pub estimator: String,
    /// Seeds flown (1..=seeds).
    pub seeds: u64,
    /// Median horizontal position RMSE, m (trajectories only).
    pub position_rmse_m: Option<f64>,
    /// Median largest horizontal position error from the start point or the trajectory, m.
    pub position_max_m: f64,
    /// Median fraction of the flight with the mixer cutting the demand, 0..1.
    pub time_saturated_fraction: f64,
    /// Per channel.
    pub channels: Vec<ChannelRow>,
    /// Median wall time per closed-loop step, µs.
    pub us_per_step: f64,
}

/// What one benchmark flight gave.
#[derive(Debug, Clone, PartialEq)]
pub struct Flown {
    /// Its metrics.
    pub metrics: RunMetrics,
    /// The largest horizontal distance from the reference (the start point where there is none), m.
    pub position_max: f64,
    /// Every step ran.
    pub completed: bool,
    /// Wall time per step, µs.
    pub us_per_step: f64,
}

/// One flight of `scenario` with `gains`, `seed` and `estimator`.
pub fn fly(
    scenario: &Scenario,
    gains: &ControllerGains,
    seed: u64,
    estimator: EstimatorKind,
) -> Result<Flown, crate::SimError> {
    let mut ep = Episode::flying(scenario, gains, seed, estimator)?;
    let mut samples: Vec<Sample> = Vec::with_capacity(scenario.steps() as usize + 1);
    let start = std::time::Instant::now();
    let outcome = ep.run(|s| samples.push(*s));
    let us = start.elapsed().as_secs_f64() * 1e6 / samples.len().max(1) as f64;
    let m = metrics(scenario, gains.kind().name(), seed, &samples);
    let origin = [scenario.initial.position[0], scenario.initial.position[1]];
    let max = samples
        .iter()
        .map(|s| {
            let [n, e] = s.setpoint.position.unwrap_or(origin);
            (s.truth.x[0] - n).hypot(s.truth.x[1] - e)
        })
        .fold(0.0_f64, f64::max);
    Ok(Flown {
        metrics: m,
        position_max: max,
        completed: matches!(outcome, Outcome::Completed),
        us_per_step: us,
    })
}

/// The median of finite values; NaN when there are none (an always-failing channel).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The medians over seeds 1..=`seeds` of one controller × scenario × estimator. A settling time is
/// the median over the seeds where the channel settled, or null if it settled in fewer than half.
pub fn bench_row(
    scenario: &Scenario,
    gains: &ControllerGains,
    gains_name: &str,
    estimator: EstimatorKind,
    seeds: u64,
) -> Result<BenchRow, crate::SimError> {
    let mut runs = Vec::new();
    for seed in 1..=seeds {
        runs.push(fly(scenario, gains, seed, estimator)?);
    }
    let col = |f: &dyn Fn(&Flown) -> f64| median(runs.iter().map(f).collect());
    let opt = |f: &dyn Fn(&Flown) -> Option<f64>| {
        let v: Vec<f64> = runs.iter().filter_map(f).collect();
        (2 * v.len() >= runs.len() && !v.is_empty()).then(|| median(v))
    };
    let dur = scenario.duration.max(scenario.period);
    let channels = (0..4)
        .map(|c| ChannelRow {
            channel: crate::report::CHANNELS[c].to_owned(),
            overshoot_pct: opt(&|r| r.metrics.channels[c].overshoot_pct),
            settling_s: opt(&|r| r.metrics.channels[c].settling_time),
            bound_s: opt(&|r| r.metrics.channels[c].settling_bound),
            rms_effort: col(&|r| r.metrics.channels[c].rms_effort),
        })
        .collect();
    Ok(BenchRow {
        controller: gains.kind().name().to_owned(),
        gains: gains_name.to_owned(),
        scenario: scenario.name.clone(),
        estimator: estimator.name().to_owned(),
        seeds,
        position_rmse_m: opt(&|r| r.metrics.position_rmse),
        position_max_m: col(&|r| r.position_max),
        time_saturated_fraction: col(&|r| r.metrics.channels[0].time_saturated / dur),
        channels,
        us_per_step: col(&|r| r.us_per_step),
    })
}

//! The metrics of a run accumulated while it flies, one sample at a time.
//!
//! Why: a run's metrics used to be computed at the end from a vector of every sample (583 bytes a
//! step: 5.8 GB for a 10⁷-step soak). Every metric is a running sum, a running extreme or a
//! last-crossing, except the steady-state error, a mean over the last second, which keeps that
//! second's responses; so memory is bounded by the window, not by the run. The sums are taken in
//! sample order with the same expressions as the slice functions of [`tuner::metrics`], so the
//! result is the same to the bit as theirs over the recorded samples (a test holds it to that).

use std::collections::VecDeque;

use plant::Params;
use plant::state::{P, PHI, PSI, Q, R, THETA, W};
use scenario::Scenario;
use tuner::metrics::{ChannelMetrics, settling_bound};

use super::{CHANNELS, RunMetrics, axis_accelerations, reference};
use crate::Sample;
use crate::consistency::Consistency;

/// The window of the steady-state error, s (the last second of the record).
const STEADY_WINDOW: f64 = 1.0;

/// The states whose estimation RMSE is reported, in order.
const ESTIMATED: [&str; 8] = ["phi", "theta", "psi", "p", "q", "r", "altitude", "w"];

/// A step reference's timing and targets.
#[derive(Debug, Clone, Copy)]
struct Step {
    delay: f64,
    target: [f64; 4],
}

/// Where a channel's response last left its settling band.
#[derive(Debug, Clone, Copy, Default)]
struct Settling {
    /// A sample at or after the step has been seen.
    started: bool,
    /// The last sample (t, y) outside the band from the step on.
    last_out: Option<(f64, f64)>,
    /// The sample right after `last_out`.
    after: Option<(f64, f64)>,
    /// The latest sample was outside the band.
    outside_now: bool,
}

/// One channel's running sums.
#[derive(Debug, Clone, Copy, Default)]
struct Channel {
    y0: f64,
    peak: f64,
    settling: Settling,
    sq_error: f64,
    peak_effort: f64,
    sq_effort: f64,
    /// y[k−2], y[k−1].
    previous: [f64; 2],
    sq_jitter: f64,
    last_reference: f64,
}

/// A run's metrics so far: [`Running::push`] each sample in order, [`Running::metrics`] at any
/// time.
#[derive(Debug, Clone)]
pub struct Running {
    scenario: String,
    params: Params,
    period: f64,
    step: Option<Step>,
    samples: u64,
    first_t: f64,
    second_t: Option<f64>,
    last_t: f64,
    saturated: u64,
    channels: [Channel; 4],
    /// Σ e² and max e of the horizontal position error, and how many samples had a position
    /// reference.
    position: (f64, f64, u64),
    estimation_sq: [f64; 8],
    consistency: Consistency,
    watched: bool,
    diverged: u64,
    /// (t, response per channel) of the samples within [`STEADY_WINDOW`] of the latest.
    tail: VecDeque<(f64, [f64; 4])>,
}

impl Running {
    /// Nothing seen yet, for a run of `scenario`.
    pub fn new(scenario: &Scenario) -> Self {
        let step = scenario
            .reference
            .step_targets()
            .map(|(delay, target)| Step { delay, target });
        Self {
            scenario: scenario.name.clone(),
            params: scenario.plant_params(),
            period: scenario.period,
            step,
            samples: 0,
            first_t: 0.0,
            second_t: None,
            last_t: 0.0,
            saturated: 0,
            channels: [Channel::default(); 4],
            position: (0.0, 0.0, 0),
            estimation_sq: [0.0; 8],
            consistency: Consistency::new(1.0),
            watched: false,
            diverged: 0,
            tail: VecDeque::new(),
        }
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Adds the next sample of the run.
    pub fn push(&mut self, s: &Sample) {
        let first = self.samples == 0;
        match self.samples {
            0 => self.first_t = s.t,
            1 => self.second_t = Some(s.t),
            _ => {}
        }
        self.samples += 1;
        self.last_t = s.t;
        if s.command.is_some_and(|c| c.saturated) {
            self.saturated += 1;
        }
        // The responses (true roll, pitch, yaw in rad; altitude in m), the Euler angles taken once.
        let e = s.truth.euler();
        let y = [e[0], e[1], e[2], s.truth.altitude()];
        for (c, ch) in self.channels.iter_mut().enumerate() {
            let (yc, r) = (y[c], reference(s, c));
            let u = s.command.map_or(0.0, |cmd| cmd.wrench[c]);
            if first {
                ch.y0 = yc;
            }
            ch.sq_error += (r - yc).powi(2);
            ch.peak_effort = ch.peak_effort.max(u.abs());
            ch.sq_effort += u * u;
            if self.samples >= 3 {
                ch.sq_jitter += (yc - 2.0 * ch.previous[1] + ch.previous[0]).powi(2);
            }
            ch.previous = [ch.previous[1], yc];
            ch.last_reference = r;
            if let Some(step) = self.step {
                let target = step.target[c];
                let size = target - ch.y0;
                let band = 0.02 * size.abs();
                let outside = (yc - target).abs() > band;
                let st = &mut ch.settling;
                if s.t >= step.delay {
                    st.started = true;
                    ch.peak = ch.peak.max((yc - target) * size.signum());
                }
                if st.started {
                    if outside {
                        st.last_out = Some((s.t, yc));
                        st.after = None;
                    } else if st.last_out.is_some() && st.after.is_none() {
                        st.after = Some((s.t, yc));
                    }
                }
                st.outside_now = outside;
            }
        }
        if let Some([n, e]) = s.setpoint.position {
            let err = ((s.truth.x[0] - n).powi(2) + (s.truth.x[1] - e).powi(2)).sqrt();
            let (sq, max, count) = &mut self.position;
            *sq += err * err;
            *max = max.max(err);
            *count += 1;
        }
        let d = [
            s.estimate.x[PHI] - s.truth.x[PHI],
            s.estimate.x[THETA] - s.truth.x[THETA],
            s.estimate.x[PSI] - s.truth.x[PSI],
            s.estimate.x[P] - s.truth.x[P],
            s.estimate.x[Q] - s.truth.x[Q],
            s.estimate.x[R] - s.truth.x[R],
            s.estimate.altitude() - s.truth.altitude(),
            s.estimate.x[W] - s.truth.x[W],
        ];
        for (sq, v) in self.estimation_sq.iter_mut().zip(d) {
            *sq += v * v;
        }
        self.consistency.push(s);
        self.watched |= s.health.is_some();
        if s.health == Some(crate::Health::Diverged) {
            self.diverged += 1;
        }
        // What can no longer be in the last second of the record: t only grows, so the final
        // window's start is at or after this one's.
        while self.tail.front().is_some_and(|(t, _)| *t < s.t - STEADY_WINDOW) {
            self.tail.pop_front();
        }
        self.tail.push_back((s.t, y));
    }

    /// The metrics of the samples pushed so far, labelled `label` and `seed`.
    pub fn metrics(&self, label: &str, seed: u64) -> RunMetrics {
        let n = self.samples;
        let mean_root = |sq: f64| if n == 0 { 0.0 } else { (sq / n as f64).sqrt() };
        let time_saturated = self.saturated as f64 * self.period;
        let window_start = self.last_t - STEADY_WINDOW;
        let channels = self
            .channels
            .iter()
            .enumerate()
            .map(|(c, ch)| {
                let (mut overshoot, mut settling, mut bound) = (None, None, None);
                if let Some(step) = self.step {
                    let target = step.target[c];
                    let size = target - ch.y0;
                    let band = 0.02 * size.abs();
                    overshoot = (size != 0.0).then(|| 100.0 * ch.peak / size.abs());
                    settling = self.settling_time(&ch.settling, target, band, step.delay);
                    let (a_go, a_stop) = axis_accelerations(&self.params, c, size);
                    bound = Some(settling_bound(size, band, a_go, a_stop));
                }
                let (sum, count) = self
                    .tail
                    .iter()
                    .filter(|(t, _)| *t >= window_start)
                    .fold((0.0, 0usize), |(s, k), (_, y)| {
                        (s + (ch.last_reference - y[c]).abs(), k + 1)
                    });
                ChannelMetrics {
                    channel: CHANNELS[c],
                    overshoot_pct: overshoot,
                    settling_time: settling,
                    settling_bound: bound,
                    settling_ratio: settling
                        .zip(bound)
                        .map(|(s, b)| if b > 0.0 { s / b } else { f64::INFINITY }),
                    steady_state_error: if count == 0 { 0.0 } else { sum / count as f64 },
                    rms_error: mean_root(ch.sq_error),
                    peak_effort: ch.peak_effort,
                    rms_effort: mean_root(ch.sq_effort),
                    time_saturated,
                    jitter: if n < 3 {
                        0.0
                    } else {
                        (ch.sq_jitter / (n - 2) as f64).sqrt()
                    },
                }
            })
            .collect();
        let (sq, max, count) = self.position;
        let (position_rmse, position_max_error) = if count > 0 {
            (Some((sq / count as f64).sqrt()), Some(max))
        } else {
            (None, None)
        };
        let estimation_rmse = ESTIMATED
            .iter()
            .zip(self.estimation_sq)
            .map(|(name, sq)| ((*name).to_owned(), mean_root(sq)))
            .collect();
        let period = self.second_t.unwrap_or(0.0) - if n == 0 { 0.0 } else { self.first_t };
        RunMetrics {
            estimation_rmse,
            estimator_us_per_update: None,
            estimator_nees: self.consistency.report().nees,
            estimator_diverged_s: self.watched.then_some(self.diverged as f64 * period),
            scenario: self.scenario.clone(),
            label: label.to_owned(),
            seed,
            duration: if n == 0 { 0.0 } else { self.last_t },
            channels,
            position_rmse,
            position_max_error,
        }
    }

    /// The settling time after `delay` into |y − target| ≤ `band` (as
    /// [`tuner::metrics::settling_time`]: the band crossing after the last sample outside it,
    /// interpolated; `None` if never started or outside at the end).
    fn settling_time(&self, st: &Settling, target: f64, band: f64, delay: f64) -> Option<f64> {
        if !st.started || st.outside_now {
            return None;
        }
        let Some((t0, y0)) = st.last_out else {
            return Some(0.0);
        };
        let (t1, y1) = st.after?;
        let (e0, e1) = ((y0 - target).abs(), (y1 - target).abs());
        let frac = if e0 > e1 {
            ((e0 - band) / (e0 - e1)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        Some(t0 + frac * (t1 - t0) - delay)
    }
}

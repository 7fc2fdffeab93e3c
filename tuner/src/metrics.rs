//! Step-response and tracking metrics on sampled signals.
//!
//! All functions take parallel slices `t` (s, increasing) and `y`; samples before `t_step` are
//! ignored where a step is involved. Settling and crossing times are interpolated linearly between
//! samples, so they are accurate to much better than one sample period.

use serde::Serialize;

/// Percentage overshoot of a step from `y0` to `target` applied at `t_step`: the largest excursion
/// beyond the target, in the direction of the step, relative to the step size; 0 if none.
/// Returns `None` when the step size is zero.
pub fn overshoot_pct(t: &[f64], y: &[f64], y0: f64, target: f64, t_step: f64) -> Option<f64> {
    let size = target - y0;
    if size == 0.0 {
        return None;
    }
    let dir = size.signum();
    let peak = t
        .iter()
        .zip(y)
        .filter(|(ti, _)| **ti >= t_step)
        .map(|(_, yi)| (yi - target) * dir)
        .fold(0.0_f64, f64::max);
    Some(100.0 * peak / size.abs())
}

/// Settling time after `t_step` into the band |y − target| ≤ `band`: the time after which the signal
/// never leaves the band again, measured from `t_step`. `None` if the last sample is outside the band
/// (never settled within the record).
pub fn settling_time(t: &[f64], y: &[f64], target: f64, band: f64, t_step: f64) -> Option<f64> {
    let start = t.iter().position(|ti| *ti >= t_step)?;
    let outside = |i: usize| (y[i] - target).abs() > band;
    let last = *t.len().checked_sub(1).as_ref()?;
    if outside(last) {
        return None;
    }
    // The last sample outside the band, if any.
    let Some(i) = (start..=last).rev().find(|&i| outside(i)) else {
        return Some(0.0);
    };
    // Interpolate the band crossing between sample i (outside) and i + 1 (inside).
    let (e0, e1) = ((y[i] - target).abs(), (y[i + 1] - target).abs());
    let frac = if e0 > e1 {
        ((e0 - band) / (e0 - e1)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    Some(t[i] + frac * (t[i + 1] - t[i]) - t_step)
}

/// Mean |target − y| over the samples with t ≥ t_end − `window`.
pub fn steady_state_error(t: &[f64], y: &[f64], target: f64, window: f64) -> f64 {
    let t_end = t.last().copied().unwrap_or(0.0);
    let (sum, n) = t
        .iter()
        .zip(y)
        .filter(|(ti, _)| **ti >= t_end - window)
        .fold((0.0, 0usize), |(s, n), (_, yi)| (s + (target - yi).abs(), n + 1));
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// Root mean square.
pub fn rms(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// Root mean square of a − b.
pub fn rms_diff(a: &[f64], b: &[f64]) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

/// Jitter: RMS of the second difference y[k+1] − 2y[k] + y[k−1], which measures roughness
/// independently of slow motion.
pub fn jitter(y: &[f64]) -> f64 {
    if y.len() < 3 {
        return 0.0;
    }
    let sum: f64 = y.windows(3).map(|w| (w[2] - 2.0 * w[1] + w[0]).powi(2)).sum();
    (sum / (y.len() - 2) as f64).sqrt()
}

/// The time-optimal (bang-bang) time for a double integrator to move `distance` from rest to rest
/// with acceleration `a_go` towards the target and deceleration `a_stop`: no controller can settle
/// a step of that size faster with those actuator limits. Reaching the band edge (`band` short of
/// the target) is the settling-time bound.
pub fn bang_bang_time(distance: f64, a_go: f64, a_stop: f64) -> f64 {
    let d = distance.abs();
    if d == 0.0 {
        return 0.0;
    }
    if !(a_go > 0.0 && a_stop > 0.0) {
        return f64::INFINITY;
    }
    let v_peak = (2.0 * d * a_go * a_stop / (a_go + a_stop)).sqrt();
    v_peak / a_go + v_peak / a_stop
}

/// The time-optimal settling-time bound for a step of `distance` into a band of half-width `band`:
/// a bang-bang manoeuvre that stops exactly at the band's far edge crosses its near edge no later
/// than any other admissible trajectory can enter the band for good.
pub fn settling_bound(distance: f64, band: f64, a_go: f64, a_stop: f64) -> f64 {
    let d = distance.abs();
    if d <= band {
        return 0.0;
    }
    if !(a_go > 0.0 && a_stop > 0.0) {
        return f64::INFINITY;
    }
    let far = d + band;
    let near = d - band;
    let v_peak = (2.0 * far * a_go * a_stop / (a_go + a_stop)).sqrt();
    let x_acc = v_peak * v_peak / (2.0 * a_go);
    if near <= x_acc {
        (2.0 * near / a_go).sqrt()
    } else {
        bang_bang_time(far, a_go, a_stop) - (2.0 * (far - near) / a_stop).sqrt()
    }
}

/// Metrics of one channel's step response.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ChannelMetrics {
    /// Channel name.
    pub channel: &'static str,
    /// Overshoot, %.
    pub overshoot_pct: Option<f64>,
    /// 2 % settling time from the step, s (`None`: not settled).
    pub settling_time: Option<f64>,
    /// The time-optimal settling bound from the actuator limits, s.
    pub settling_bound: Option<f64>,
    /// Settling time / bound.
    pub settling_ratio: Option<f64>,
    /// Mean |r_end − y| over the last second, r_end the reference's final value: on a reference that
    /// still moves in the last second (a ramp) it includes that motion; `rms_error` is the tracking
    /// error.
    pub steady_state_error: f64,
    /// RMS of reference − response over the run.
    pub rms_error: f64,
    /// Peak |channel output|.
    pub peak_effort: f64,
    /// RMS channel output.
    pub rms_effort: f64,
    /// Time the mixer spent saturated, s (shared by all channels).
    pub time_saturated: f64,
    /// RMS second difference of the response.
    pub jitter: f64,
}

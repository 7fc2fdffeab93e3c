//! The tuning objective on step-response metrics (paper eq. 222; our reading of it is documented on
//! each [`ObjectiveKind`] variant below).

use serde::{Deserialize, Serialize};

/// Which objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ObjectiveKind {
    /// Σ (M_s − 5 %)² + (t_s − 2 s)²: the paper's eq. 222 with its sign slip and its always-zero
    /// term read as intended. Overshoot in percent, 2 % settling time in seconds.
    #[default]
    Paper,
    /// As `Paper` but overshoot below 5 % costs nothing: max(0, M_s − 5)² + (t_s − 2)².
    OneSided,
    /// Integral of time-weighted absolute error, ∫ t |e| dt (s²·unit), per channel normalised by the
    /// step size.
    Itae,
    /// The flight targets: max(0, M_s − 5)² + max(0, t_s − T)² + t_s/T per channel, with T the
    /// channel's settling target (2 s for roll and pitch as in the paper; for yaw and altitude a
    /// multiple of the bang-bang bound the actuators set, see `ChannelResult::target`). Unlike the
    /// paper's form it does not let a channel that cannot settle in 2 s (yaw with the paper's c)
    /// outweigh every other channel.
    Targets,
}

/// Cost charged for a channel that never settles within the record, on top of the settling term
/// computed with the record's length.
pub const UNSETTLED_PENALTY: f64 = 1e3;
/// Cost of a run the plant stopped (diverged, tumbled into the Euler singularity).
pub const DIVERGED_PENALTY: f64 = 1e6;
/// Cost per unit fraction of the run spent with the mixer saturated beyond half of it.
pub const SATURATION_PENALTY: f64 = 1e3;

/// What the objective needs of one channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelResult {
    /// Overshoot, %.
    pub overshoot_pct: f64,
    /// 2 % settling time from the step, s, if it settled.
    pub settling_time: Option<f64>,
    /// ∫ t |e| dt / |step|, s².
    pub itae: f64,
    /// The settling-time target of [`ObjectiveKind::Targets`], s (> 0).
    pub target: f64,
}

/// The cost of one channel; `record` is the time available after the step, s.
pub fn channel_cost(kind: ObjectiveKind, c: &ChannelResult, record: f64) -> f64 {
    let ts = c.settling_time.unwrap_or(record);
    let unsettled = if c.settling_time.is_none() {
        UNSETTLED_PENALTY
    } else {
        0.0
    };
    match kind {
        ObjectiveKind::Paper => (c.overshoot_pct - 5.0).powi(2) + (ts - 2.0).powi(2) + unsettled,
        ObjectiveKind::OneSided => (c.overshoot_pct - 5.0).max(0.0).powi(2) + (ts - 2.0).powi(2) + unsettled,
        ObjectiveKind::Itae => c.itae + unsettled,
        ObjectiveKind::Targets => {
            let t = c.target.max(1e-3);
            (c.overshoot_pct - 5.0).max(0.0).powi(2) + (ts - t).max(0.0).powi(2) + ts / t + unsettled
        }
    }
}

/// The cost of a run: the channel costs summed, plus penalties for a diverged run and for long
/// saturation.
pub fn run_cost(
    kind: ObjectiveKind,
    channels: &[ChannelResult],
    record: f64,
    diverged: bool,
    saturated_fraction: f64,
) -> f64 {
    if diverged {
        return DIVERGED_PENALTY;
    }
    let sum: f64 = channels.iter().map(|c| channel_cost(kind, c, record)).sum();
    sum + SATURATION_PENALTY * (saturated_fraction - 0.5).max(0.0)
}

/// ∫ t |e| dt by the trapezoid rule, over samples at or after `t_step` (time measured from it).
pub fn itae(t: &[f64], y: &[f64], target: f64, t_step: f64) -> f64 {
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(y)
        .filter(|(ti, _)| **ti >= t_step)
        .map(|(ti, yi)| (ti - t_step, (target - yi).abs()))
        .collect();
    pts.windows(2)
        .map(|w| 0.5 * (w[0].0 * w[0].1 + w[1].0 * w[1].1) * (w[1].0 - w[0].0))
        .sum()
}

//! The missing-measurement sweep of `pida paper`: the `step_dropout` experiment at dropout 0 / 10 /
//! 30 % and latency 0 / 20 ms, flown with PIDA alone, PIDA-GF and PIDA-EKF. The comparison the
//! paper argues the GF from ("the delay time causes missing measurements in the noisy
//! environment, so the robust heuristic filters is required"), which it never shows.

use controller::ControllerGains;
use flight::{Result, bail};
use scenario::Scenario;
use serde::Serialize;
use sim::EstimatorKind;

use crate::paper::{num, row};
use flight::results::ResultsFolder;
use flight::{figures as plots, write_atomic};

/// Missing fractions swept.
pub const DROPOUTS: [f64; 3] = [0.0, 0.1, 0.3];
/// Latencies swept, s.
pub const LATENCIES: [f64; 2] = [0.0, 0.02];
/// Estimators compared, with their labels.
pub const ESTIMATORS: [(EstimatorKind, &str); 3] = [
    (EstimatorKind::None, "PIDA"),
    (EstimatorKind::Gf, "PIDA-GF"),
    (EstimatorKind::Ekf, "PIDA-EKF"),
];

/// One channel of one flight of the sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Channel {
    /// Channel name.
    pub channel: &'static str,
    /// Overshoot, %.
    pub overshoot_pct: Option<f64>,
    /// 2 % settling time, s (`None`: not settled).
    pub settling_time: Option<f64>,
    /// RMS of reference − response, rad or m.
    pub rms_error: f64,
}

/// One flight of the sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// PIDA, PIDA-GF or PIDA-EKF.
    pub estimator: &'static str,
    /// Missing fraction of every sensor.
    pub dropout: f64,
    /// Latency, s.
    pub latency: f64,
    /// Where the flight ended early (the plant refused a step), s.
    pub stopped_at: Option<f64>,
    /// Time the mixer was saturated, s (one mixer for all channels).
    pub time_saturated: f64,
    /// Roll, pitch, yaw, altitude.
    pub channels: Vec<Channel>,
}

impl Row {
    /// Summed RMS error of the attitude channels, rad: the figure the GF is compared on (the
    /// altitude is reported apart, in metres).
    pub fn attitude_rms(&self) -> f64 {
        self.channels[..3].iter().map(|c| c.rms_error).sum()
    }
}

/// Flies the sweep; writes `dropout_sweep.md`, `dropout_sweep.json` and the overlay of the three
/// estimators at the hardest point (`step_dropout_overlay.png`).
pub fn run(folder: &ResultsFolder<'_>, seed: Option<u64>, gains: &ControllerGains) -> Result<Vec<Row>> {
    let (out, lockstep) = (folder.path(), folder.lockstep());
    let base = Scenario::load("step_dropout")?;
    let seed = crate::paper::seed_of(&base, seed);
    let mut points = Vec::new();
    for latency in LATENCIES {
        for dropout in DROPOUTS {
            let mut sc = base.clone();
            sc.plant.set_dropout(dropout);
            sc.plant.latency_periods = (latency / sc.period).round() as u32;
            sc.name = format!("step_dropout_{:.0}pct_{:.0}ms", dropout * 100.0, latency * 1e3);
            sc.validate("the dropout sweep")?;
            points.push((sc, dropout, latency));
        }
    }
    let jobs: Vec<(usize, EstimatorKind, &'static str)> = (0..points.len())
        .flat_map(|i| ESTIMATORS.iter().map(move |(kind, label)| (i, *kind, *label)))
        .collect();
    let spec = |&(i, estimator, label): &(usize, EstimatorKind, &'static str)| flight::FlightSpec {
        scenario: &points[i].0,
        gains,
        label,
        seed,
        estimator,
        lockstep,
    };
    // The flights are independent and each is deterministic, so they fly side by side (the
    // machine's cores, through rayon) and come back in the sweep's order: the same numbers as
    // one after the other. Not when someone watches (the live view shows one flight at a time, at
    // its pace) or under a run id of the user's (the three estimators of a point would share it).
    let sinks = folder.sinks();
    let side_by_side = sinks.live.is_none() && sinks.pace == 0.0 && lockstep.run_id.is_none();
    // Only the hardest point's samples are kept (for its overlay): the others go as they land.
    let hardest_point = |i: usize| points[i].1 == DROPOUTS[2] && points[i].2 == LATENCIES[1];
    let fly = |j: &(usize, EstimatorKind, &'static str), sinks| {
        flight::fly(&spec(j), sinks).map(|f| (f.end, f.metrics, hardest_point(j.0).then_some(f.samples)))
    };
    let flights: Vec<_> = if side_by_side {
        use rayon::prelude::*;
        jobs.par_iter()
            .map(|j| fly(j, flight::Sinks::default()))
            .collect::<Result<_>>()?
    } else {
        jobs.iter().map(|j| fly(j, sinks)).collect::<Result<_>>()?
    };
    let mut rows = Vec::new();
    let mut hardest = Vec::new();
    for (&(i, _, label), (end, metrics, samples)) in jobs.iter().zip(flights) {
        let (sc, dropout, latency) = (&points[i].0, points[i].1, points[i].2);
        let stopped_at = match &end {
            sim::Outcome::Completed => None,
            sim::Outcome::Stopped { t, .. } => Some(*t),
            sim::Outcome::Aborted(e) => bail!("{} with {label}: {e}", sc.name),
        };
        let m = &metrics;
        println!(
            "{}: {label}: attitude rms {:.4} rad, altitude rms {:.3} m{}",
            sc.name,
            m.channels[..3].iter().map(|c| c.rms_error).sum::<f64>(),
            m.channels[3].rms_error,
            stopped_at.map_or(String::new(), |t| format!(", stopped at {t} s"))
        );
        rows.push(Row {
            estimator: label,
            dropout,
            latency,
            stopped_at,
            time_saturated: m.channels[0].time_saturated,
            channels: m
                .channels
                .iter()
                .map(|c| Channel {
                    channel: c.channel,
                    overshoot_pct: c.overshoot_pct,
                    settling_time: c.settling_time,
                    rms_error: c.rms_error,
                })
                .collect(),
        });
        if let Some(samples) = samples {
            hardest.push((label, samples));
        }
    }
    let runs: Vec<(&str, &[sim::Sample])> = hardest.iter().map(|(l, s)| (*l, &s[..])).collect();
    plots::overlay(
        &out.join("step_dropout_overlay.png"),
        "step_dropout: 30 % missing in 5 ms bursts, 20 ms latency: PIDA vs PIDA-GF vs PIDA-EKF",
        &runs,
    )?;
    write_atomic(&out.join("dropout_sweep.md"), table(&rows))?;
    write_atomic(
        &out.join("dropout_sweep.json"),
        serde_json::to_string_pretty(&rows)?,
    )?;
    Ok(rows)
}

/// The sweep as a markdown table.
pub fn table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| dropout | latency [ms] | estimator | channel | overshoot [%] | settling [s] | rms error | saturated [s] | ended |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        for c in &r.channels {
            s.push_str(&row(&[
                format!("{:.0} %", r.dropout * 100.0),
                format!("{:.0}", r.latency * 1e3),
                r.estimator.to_owned(),
                c.channel.to_owned(),
                num(c.overshoot_pct, 1),
                num(c.settling_time, 2),
                format!("{:.4}", c.rms_error),
                format!("{:.2}", r.time_saturated),
                r.stopped_at
                    .map_or("completed".to_owned(), |t| format!("stopped at {t:.2} s")),
            ]));
        }
    }
    s
}

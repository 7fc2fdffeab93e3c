//! The quadcopter tuning problem: 4 channels × {kp, ki, kd, ka, Tf} within bounds from a file,
//! evaluated by flying a step scenario.

use controller::{ChannelGains, Gains};
use scenario::{Reference, Scenario};
use serde::{Deserialize, Serialize};
use tuner::Objective;
use tuner::metrics::{overshoot_pct, settling_time};
use tuner::objective::{ChannelResult, ObjectiveKind, itae, run_cost};

use crate::{Episode, EstimatorKind, Outcome};

/// Names of the tuned variables, in vector order.
pub fn variable_names() -> Vec<String> {
    let mut v = Vec::new();
    for c in ["roll", "pitch", "yaw", "altitude"] {
        for k in ["kp", "ki", "kd", "ka", "tf"] {
            v.push(format!("{c}.{k}"));
        }
    }
    v
}

/// Bounds of one channel's five numbers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelBounds {
    /// [lo, hi] of kp.
    pub kp: [f64; 2],
    /// [lo, hi] of ki.
    pub ki: [f64; 2],
    /// [lo, hi] of kd.
    pub kd: [f64; 2],
    /// [lo, hi] of ka.
    pub ka: [f64; 2],
    /// [lo, hi] of Tf (lo > 0).
    pub tf: [f64; 2],
}

/// The bounds file (`gains/bounds.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bounds {
    /// Roll.
    pub roll: ChannelBounds,
    /// Pitch.
    pub pitch: ChannelBounds,
    /// Yaw.
    pub yaw: ChannelBounds,
    /// Altitude.
    pub altitude: ChannelBounds,
}

/// `gains/bounds.toml`, compiled in.
pub const DEFAULT_BOUNDS: &str = include_str!("../../gains/bounds.toml");

impl Bounds {
    /// Parses and checks a bounds file; errors name the key.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, String> {
        let b: Bounds = toml::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
        for (c, cb) in [
            ("roll", b.roll),
            ("pitch", b.pitch),
            ("yaw", b.yaw),
            ("altitude", b.altitude),
        ] {
            for (k, [lo, hi]) in [
                ("kp", cb.kp),
                ("ki", cb.ki),
                ("kd", cb.kd),
                ("ka", cb.ka),
                ("tf", cb.tf),
            ] {
                if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi) {
                    return Err(format!(
                        "{origin}: `{c}.{k}` = [{lo}, {hi}]: need 0 <= lo <= hi, finite"
                    ));
                }
                if k == "tf" && lo <= 0.0 {
                    return Err(format!("{origin}: `{c}.tf` lower bound must be > 0"));
                }
            }
        }
        Ok(b)
    }

    /// (lo, hi) vectors in variable order.
    pub fn vectors(&self) -> (Vec<f64>, Vec<f64>) {
        let mut lo = Vec::new();
        let mut hi = Vec::new();
        for cb in [self.roll, self.pitch, self.yaw, self.altitude] {
            for [l, h] in [cb.kp, cb.ki, cb.kd, cb.ka, cb.tf] {
                lo.push(l);
                hi.push(h);
            }
        }
        (lo, hi)
    }
}

/// Gains → vector.
pub fn to_vector(g: &Gains) -> Vec<f64> {
    [g.roll, g.pitch, g.yaw, g.altitude]
        .iter()
        .flat_map(|c| [c.kp, c.ki, c.kd, c.ka, c.tf])
        .collect()
}

/// Vector → gains, the rest (options, position loop, limits) from `base`.
pub fn from_vector(base: &Gains, x: &[f64]) -> Gains {
    let ch = |i: usize| ChannelGains {
        kp: x[5 * i],
        ki: x[5 * i + 1],
        kd: x[5 * i + 2],
        ka: x[5 * i + 3],
        tf: x[5 * i + 4],
    };
    Gains {
        roll: ch(0),
        pitch: ch(1),
        yaw: ch(2),
        altitude: ch(3),
        ..base.clone()
    }
}

/// Flying a step scenario as an objective.
pub struct TuningProblem {
    /// The scenario (its reference must be a step).
    pub scenario: Scenario,
    /// Options, position loop and limits come from here.
    pub base: Gains,
    /// Variable bounds.
    pub bounds: Bounds,
    /// Which objective.
    pub kind: ObjectiveKind,
    /// The estimator in the loop.
    pub estimator: EstimatorKind,
}

impl TuningProblem {
    /// The cost of `gains` with episode seed `seed`.
    pub fn cost(&self, gains: &Gains, seed: u64) -> f64 {
        if !matches!(self.scenario.reference, Reference::Step { .. }) {
            return tuner::objective::DIVERGED_PENALTY;
        }
        if gains.validate("candidate").is_err() {
            return tuner::objective::DIVERGED_PENALTY;
        }
        let Ok(mut ep) = Episode::with_estimator(&self.scenario, gains, seed, self.estimator) else {
            return tuner::objective::DIVERGED_PENALTY;
        };
        let mut trace = StepTrace::with_capacity(self.scenario.steps() as usize + 1);
        let outcome = ep.run(|s| trace.push(s.t, &s.truth, s.command.is_some_and(|c| c.saturated)));
        trace.diverged = !matches!(outcome, Outcome::Completed);
        self.score(&trace)
    }

    /// The objective of a flown step response, however it was flown (in process, or in lockstep
    /// from the telemetry).
    pub fn score(&self, trace: &StepTrace) -> f64 {
        let Reference::Step {
            delay,
            roll_deg,
            pitch_deg,
            yaw_deg,
            altitude,
        } = self.scenario.reference
        else {
            return tuner::objective::DIVERGED_PENALTY;
        };
        let targets = [
            roll_deg.to_radians(),
            pitch_deg.to_radians(),
            yaw_deg.to_radians(),
            altitude,
        ];
        let (t, ys) = (&trace.t, &trace.ys);
        let channels: Vec<ChannelResult> = (0..4)
            .map(|c| {
                let y0 = ys[c].first().copied().unwrap_or(0.0);
                let size = (targets[c] - y0).abs().max(1e-12);
                ChannelResult {
                    overshoot_pct: overshoot_pct(t, &ys[c], y0, targets[c], delay).unwrap_or(0.0),
                    settling_time: settling_time(t, &ys[c], targets[c], 0.02 * size, delay),
                    itae: itae(t, &ys[c], targets[c], delay) / size,
                }
            })
            .collect();
        let record = self.scenario.duration - delay;
        run_cost(
            self.kind,
            &channels,
            record,
            trace.diverged,
            trace.saturated as f64 / t.len().max(1) as f64,
        )
    }
}

/// What the objective reads of a flown step response: time, the true roll, pitch, yaw and altitude,
/// how many steps saturated the mixer, and whether the flight diverged.
#[derive(Debug, Clone, Default)]
pub struct StepTrace {
    /// t_k, s.
    pub t: Vec<f64>,
    /// φ, θ, ψ (rad) and altitude (m) at t_k.
    pub ys: [Vec<f64>; 4],
    /// Steps whose command saturated.
    pub saturated: usize,
    /// The flight stopped before its end.
    pub diverged: bool,
}

impl StepTrace {
    /// An empty trace with room for `n` steps.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            t: Vec::with_capacity(n),
            ys: [(); 4].map(|_| Vec::with_capacity(n)),
            saturated: 0,
            diverged: false,
        }
    }

    /// Appends step (t, true state, saturated).
    pub fn push(&mut self, t: f64, truth: &plant::State, saturated: bool) {
        self.t.push(t);
        let e = truth.euler();
        self.ys[0].push(e[0]);
        self.ys[1].push(e[1]);
        self.ys[2].push(e[2]);
        self.ys[3].push(truth.altitude());
        self.saturated += usize::from(saturated);
    }
}

impl Objective for TuningProblem {
    fn dim(&self) -> usize {
        20
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.bounds.vectors()
    }
    fn eval(&self, x: &[f64], seed: u64) -> f64 {
        self.cost(&from_vector(&self.base, x), seed)
    }
}

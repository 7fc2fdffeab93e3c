//! The quadcopter tuning problem: any controller's parameter vector (PIDA: 4 channels × {kp, ki, kd,
//! ka, Tf} within bounds from a file; cascade and SE(3): their built-in tables), evaluated by flying
//! one or more scenarios: the paper's objective on steps, position RMSE on trajectories, and a
//! saturation penalty on both, weighted by a weights file.

use controller::{ChannelGains, ControllerGains, ControllerKind, PidaGains};
use scenario::{Reference, Scenario};
use serde::{Deserialize, Serialize};
use tuner::Objective;
use tuner::metrics::{overshoot_pct, settling_time};
use tuner::objective::{ChannelResult, ObjectiveKind, itae, run_cost};

use crate::{Episode, EstimatorKind, Outcome, Sample};

pub mod checkpoint;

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

/// Bounds of the reference generators' accelerations (see `controller::gains::Prefilter`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrefilterBounds {
    /// [lo, hi] of `prefilter.yaw` (fraction of the hover yaw authority).
    pub yaw: [f64; 2],
    /// [lo, hi] of `prefilter.altitude`, m/s².
    pub altitude: [f64; 2],
}

/// The bounds file (`gains/bounds.toml`). The four channels are always tuned; a `[position]` table
/// adds the position loop's five numbers and a `[prefilter]` table the two reference generators
/// (`gains/bounds-flight.toml` has both).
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
    /// The position loop, when it is tuned too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<ChannelBounds>,
    /// The reference generators, when they are tuned too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prefilter: Option<PrefilterBounds>,
}

/// `gains/bounds.toml`, compiled in.
pub const DEFAULT_BOUNDS: &str = include_str!("../../../gains/bounds.toml");

impl Bounds {
    /// Parses and checks a bounds file; errors name the key.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, String> {
        let b: Bounds = toml::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
        let mut channels = vec![
            ("roll", b.roll),
            ("pitch", b.pitch),
            ("yaw", b.yaw),
            ("altitude", b.altitude),
        ];
        if let Some(p) = b.position {
            channels.push(("position", p));
        }
        if let Some(p) = b.prefilter {
            for (k, [lo, hi]) in [("yaw", p.yaw), ("altitude", p.altitude)] {
                if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi) {
                    return Err(format!(
                        "{origin}: `prefilter.{k}` = [{lo}, {hi}]: need 0 <= lo <= hi, finite"
                    ));
                }
            }
            if p.yaw[1] > 1.0 {
                return Err(format!("{origin}: `prefilter.yaw` upper bound must be <= 1"));
            }
        }
        for (c, cb) in channels {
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

    /// (lo, hi) vectors in variable order ([`pida_names`]).
    pub fn vectors(&self) -> (Vec<f64>, Vec<f64>) {
        let mut lo = Vec::new();
        let mut hi = Vec::new();
        let mut channels = vec![self.roll, self.pitch, self.yaw, self.altitude];
        channels.extend(self.position);
        for cb in channels {
            for [l, h] in [cb.kp, cb.ki, cb.kd, cb.ka, cb.tf] {
                lo.push(l);
                hi.push(h);
            }
        }
        if let Some(p) = self.prefilter {
            for [l, h] in [p.yaw, p.altitude] {
                lo.push(l);
                hi.push(h);
            }
        }
        (lo, hi)
    }
}

/// Gains → vector.
pub fn to_vector(g: &PidaGains) -> Vec<f64> {
    [g.roll, g.pitch, g.yaw, g.altitude]
        .iter()
        .flat_map(|c| [c.kp, c.ki, c.kd, c.ka, c.tf])
        .collect()
}

/// Vector → gains, the rest (options, position loop, limits) from `base`.
pub fn from_vector(base: &PidaGains, x: &[f64]) -> PidaGains {
    let ch = |i: usize| ChannelGains {
        kp: x[5 * i],
        ki: x[5 * i + 1],
        kd: x[5 * i + 2],
        ka: x[5 * i + 3],
        tf: x[5 * i + 4],
    };
    PidaGains {
        roll: ch(0),
        pitch: ch(1),
        yaw: ch(2),
        altitude: ch(3),
        ..base.clone()
    }
}

/// The PIDA names `bounds` tunes: [`variable_names`], then `position.*` and `prefilter.*` when
/// the bounds have those tables.
pub fn pida_names(bounds: &Bounds) -> Vec<String> {
    let mut v = variable_names();
    if bounds.position.is_some() {
        v.extend(["kp", "ki", "kd", "ka", "tf"].map(|k| format!("position.{k}")));
    }
    if bounds.prefilter.is_some() {
        v.extend(["prefilter.yaw".to_owned(), "prefilter.altitude".to_owned()]);
    }
    v
}

/// The tunable names of any controller (PIDA: [`pida_names`]).
pub fn names_of(g: &ControllerGains, bounds: &Bounds) -> Vec<String> {
    match g {
        ControllerGains::Pida(_) => pida_names(bounds),
        other => ControllerGains::builtin_bounds(other.kind())
            .iter()
            .map(|(n, _, _)| (*n).to_owned())
            .collect(),
    }
}

/// The tunable values of any controller, in [`names_of`] order.
pub fn values_of(g: &ControllerGains, bounds: &Bounds) -> Vec<f64> {
    match g {
        ControllerGains::Pida(p) => {
            let mut v = to_vector(p);
            if bounds.position.is_some() {
                let c = p.position.channel();
                v.extend([c.kp, c.ki, c.kd, c.ka, c.tf]);
            }
            if bounds.prefilter.is_some() {
                v.extend([p.prefilter.yaw, p.prefilter.altitude]);
            }
            v
        }
        other => other.builtin_values(),
    }
}

/// `base` with its tunable values replaced by `x` (in [`names_of`] order).
pub fn with_values(base: &ControllerGains, bounds: &Bounds, x: &[f64]) -> ControllerGains {
    match base {
        ControllerGains::Pida(p) => {
            let mut g = from_vector(p, x);
            let mut i = 20;
            if bounds.position.is_some() && x.len() >= i + 5 {
                let pos = &mut g.position;
                (pos.kp, pos.ki, pos.kd, pos.ka, pos.tf) = (x[i], x[i + 1], x[i + 2], x[i + 3], x[i + 4]);
                i += 5;
            }
            if bounds.prefilter.is_some() && x.len() >= i + 2 {
                g.prefilter.yaw = x[i];
                g.prefilter.altitude = x[i + 1];
            }
            ControllerGains::Pida(g)
        }
        other => other.with_builtin_values(x),
    }
}

/// (lo, hi) of any controller's tunable values: PIDA's from `pida` (its bounds file), the others'
/// built in.
pub fn bounds_of(kind: ControllerKind, pida: &Bounds) -> (Vec<f64>, Vec<f64>) {
    match kind {
        ControllerKind::Pida => pida.vectors(),
        k => ControllerGains::builtin_bounds(k)
            .iter()
            .map(|(_, l, h)| (*l, *h))
            .unzip(),
    }
}

/// How the scenarios of a tuning are weighed (`gains/weights.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Weights {
    /// Multiplies the step objective (the paper's, or the one chosen with --objective).
    pub step: f64,
    /// Per metre of horizontal position RMSE on a trajectory.
    pub position_rmse: f64,
    /// Per unit of the fraction of a flight (any scenario) with the mixer cutting the demand.
    pub saturation: f64,
}

impl Default for Weights {
    /// The shipped `gains/weights.toml` (which gives the reasoning).
    fn default() -> Self {
        Self {
            step: 1.0,
            position_rmse: 1000.0,
            saturation: 1000.0,
        }
    }
}

/// `gains/weights.toml`, compiled in.
pub const DEFAULT_WEIGHTS: &str = include_str!("../../../gains/weights.toml");

impl Weights {
    /// Parses and checks a weights file; errors name the key.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, String> {
        let w: Weights = toml::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
        for (k, v) in [
            ("step", w.step),
            ("position_rmse", w.position_rmse),
            ("saturation", w.saturation),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{origin}: `{k}` = {v}: must be finite and >= 0"));
            }
        }
        Ok(w)
    }
}

/// Where a tuned gains file came from: the `[provenance]` table `pida tune` writes into it, enough to
/// re-run the command and to re-evaluate the recorded objective.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// The `pida` arguments that wrote the file.
    pub command: String,
    /// The controller tuned.
    pub controller: String,
    /// The scenarios flown, in order.
    pub scenarios: Vec<String>,
    /// The estimator in the loop.
    pub estimator: String,
    /// The step objective.
    pub objective_kind: ObjectiveKind,
    /// The weights.
    pub weights: Weights,
    /// SDSA's seed.
    pub tuning_seed: u64,
    /// SDSA iterations run.
    pub iterations: u64,
    /// Objective evaluations.
    pub evaluations: u64,
    /// SDSA's best value (on that candidate's own episode seed).
    pub best_found: f64,
    /// The episode seed the recorded objective was evaluated with.
    pub evaluation_seed: u64,
    /// The gains' objective on `evaluation_seed`.
    pub objective: f64,
}

impl Provenance {
    /// The `[provenance]` table of a gains file, if it has one.
    pub fn from_gains_file(text: &str, origin: &str) -> Result<Option<Self>, String> {
        #[derive(Deserialize)]
        struct File {
            provenance: Option<Provenance>,
        }
        // Only the provenance is read here; the rest is the gains' parser's business.
        let table: toml::Table = toml::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
        let Some(p) = table.get("provenance") else {
            return Ok(None);
        };
        let mut t = toml::Table::new();
        t.insert("provenance".into(), p.clone());
        let f: File = t.try_into().map_err(|e| format!("{origin}: [provenance]: {e}"))?;
        Ok(f.provenance)
    }

    /// As a `[provenance]` table.
    pub fn to_toml_string(&self) -> String {
        #[derive(Serialize)]
        struct File<'a> {
            provenance: &'a Provenance,
        }
        // Plain data: serialising cannot fail.
        toml::to_string(&File { provenance: self }).unwrap_or_default()
    }
}

/// Flying one or more scenarios as an objective.
pub struct TuningProblem {
    /// The first scenario (a step, or a trajectory).
    pub scenario: Scenario,
    /// More scenarios whose costs are added.
    pub extra: Vec<Scenario>,
    /// How the costs are weighed.
    pub weights: Weights,
    /// Options, position loop and limits come from here.
    pub base: ControllerGains,
    /// Variable bounds.
    pub bounds: Bounds,
    /// Which objective.
    pub kind: ObjectiveKind,
    /// The estimator in the loop.
    pub estimator: EstimatorKind,
}

impl TuningProblem {
    /// The cost of `gains` with episode seed `seed`: the sum over the scenarios.
    pub fn cost(&self, gains: &ControllerGains, seed: u64) -> f64 {
        self.cost_watched(gains, seed, &mut |_| {})
    }

    /// [`TuningProblem::cost`], showing every sample of the flights to `on_sample` (a live view);
    /// the cost is the same.
    pub fn cost_watched(
        &self,
        gains: &ControllerGains,
        seed: u64,
        on_sample: &mut dyn FnMut(&Sample),
    ) -> f64 {
        if gains.validate("candidate").is_err() {
            return tuner::objective::DIVERGED_PENALTY;
        }
        let mut total = 0.0;
        for sc in std::iter::once(&self.scenario).chain(&self.extra) {
            let Ok(mut ep) = Episode::flying(sc, gains, seed, self.estimator) else {
                return tuner::objective::DIVERGED_PENALTY;
            };
            let mut trace = StepTrace::with_capacity(sc.steps() as usize + 1);
            let outcome = ep.run(|s| {
                trace.push_sample(s);
                on_sample(s);
            });
            trace.diverged = !matches!(outcome, Outcome::Completed);
            total += self.score_for(sc, &trace);
        }
        total
    }

    /// The cost of the first scenario's flight, however it was flown (in process, or in lockstep
    /// from the telemetry).
    pub fn score(&self, trace: &StepTrace) -> f64 {
        self.score_for(&self.scenario, trace)
    }

    /// The cost of one flight of `scenario`: the weighted step objective or trajectory RMSE, plus
    /// the weighted saturated fraction.
    pub fn score_for(&self, scenario: &Scenario, trace: &StepTrace) -> f64 {
        if trace.diverged {
            return tuner::objective::DIVERGED_PENALTY;
        }
        let sat = trace.saturated as f64 / trace.t.len().max(1) as f64;
        let w = &self.weights;
        match scenario.reference {
            Reference::Step { .. } => w.step * self.step_cost(scenario, trace) + w.saturation * sat,
            _ if trace.position_samples > 0 => {
                let rmse = (trace.position_error_sq / trace.position_samples as f64).sqrt();
                w.position_rmse * rmse + w.saturation * sat
            }
            _ => w.saturation * sat,
        }
    }

    fn step_cost(&self, scenario: &Scenario, trace: &StepTrace) -> f64 {
        let Some((delay, targets)) = scenario.reference.step_targets() else {
            return tuner::objective::DIVERGED_PENALTY;
        };
        let (t, ys) = (&trace.t, &trace.ys);
        let params = scenario.plant_params();
        let channels: Vec<ChannelResult> = (0..4)
            .map(|c| {
                let y0 = ys[c].first().copied().unwrap_or(0.0);
                let size = (targets[c] - y0).abs().max(1e-12);
                ChannelResult {
                    overshoot_pct: overshoot_pct(t, &ys[c], y0, targets[c], delay).unwrap_or(0.0),
                    settling_time: settling_time(t, &ys[c], targets[c], 0.02 * size, delay),
                    itae: itae(t, &ys[c], targets[c], delay) / size,
                    target: crate::report::settling_target(&params, c, targets[c] - y0),
                }
            })
            .collect();
        let record = scenario.duration - delay;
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
    /// Σ of the squared horizontal distance to the trajectory, m² (trajectories only).
    pub position_error_sq: f64,
    /// Samples with a horizontal reference.
    pub position_samples: usize,
}

impl StepTrace {
    /// An empty trace with room for `n` steps.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            t: Vec::with_capacity(n),
            ys: [(); 4].map(|_| Vec::with_capacity(n)),
            saturated: 0,
            diverged: false,
            position_error_sq: 0.0,
            position_samples: 0,
        }
    }

    /// Appends one sample of a flight: its true state, saturation flag and position error.
    pub fn push_sample(&mut self, s: &crate::Sample) {
        self.push(s.t, &s.truth, s.command.is_some_and(|c| c.saturated));
        if let Some([n, e]) = s.setpoint.position {
            self.push_position_error((s.truth.x[0] - n).hypot(s.truth.x[1] - e));
        }
    }

    /// Adds one horizontal position error, m.
    pub fn push_position_error(&mut self, e: f64) {
        self.position_error_sq += e * e;
        self.position_samples += 1;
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
        names_of(&self.base, &self.bounds).len()
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        bounds_of(self.base.kind(), &self.bounds)
    }
    fn eval(&self, x: &[f64], seed: u64) -> f64 {
        self.cost(&with_values(&self.base, &self.bounds, x), seed)
    }
}

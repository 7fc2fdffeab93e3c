//! The Genetic Filter's parameter individuals: the mass and a roll bias, estimated with the states
//! (the paper's "integrated estimation of the observed states and parameters").
//!
//! Why a second population rather than two more genes on the state individuals: a state
//! individual's fitness is one step's misfit, and over one 1 ms step a 15 % mass error moves the
//! altitude by 1e-6 m against 5e-3 m of noise, so selection cannot see it. Measured: with the mass
//! and bias appended to the state individuals, the mass estimate went to 0.952 kg within 2 s and
//! stayed there whether the plant weighed 0.8 or 0.92 kg. Here an individual is (mass, roll bias)
//! and its fitness is the output error over a window of the last measurements: the model is flown
//! from the state filter's estimate at the window's start with the thrusts the plant applied, and
//! the misfit of altitude, roll and roll rate is taken after removing what an error of the starting
//! state explains (an offset and a slope of altitude and roll, an offset of the roll rate), so only
//! the curvature the parameters cause is scored. Over a 0.2 s window the same 15 % is 3 cm.
//! The population is carried from window to window (like the state GF's) and evolved by tournament
//! selection, blend crossover, Gaussian mutation and elitism; its mean is the estimate, fed back
//! into the state filter's model.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::model::Model;
use crate::quad::{MEAS_DIM, QuadModel};

/// Settings of the parameter individuals. Ours (the paper gives none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParameterConfig {
    /// Individuals.
    pub population: usize,
    /// Generations per evaluation.
    pub generations: usize,
    /// Samples in the window.
    pub window: usize,
    /// Samples between evaluations.
    pub every: usize,
    /// Prior standard deviation of the mass, as a fraction of the model's.
    pub mass_prior: f64,
    /// Prior standard deviation of the roll bias, rad/s².
    pub bias_prior: f64,
}

impl Default for ParameterConfig {
    fn default() -> Self {
        Self {
            population: 16,
            generations: 3,
            window: 200,
            every: 100,
            mass_prior: 0.25,
            bias_prior: 0.5,
        }
    }
}

/// The largest standard deviation of the accumulated mass, as a fraction of the model's, at which
/// it reaches the model and the controller (ours: 2 %).
pub const MASS_GATE: f64 = 0.02;
/// The same for the roll bias, rad/s² (ours).
pub const BIAS_GATE: f64 = 0.05;
/// A window's result further from the belief than this many standard deviations is refused.
pub const GATE_SIGMAS: f64 = 3.0;
/// Random walk of the mass between windows, fraction of the model's (ours: the mass of a flight
/// is constant; at 0.1 % a window the belief wandered 0.9 % on the correct step, at 0.01 % 0.5 %,
/// and the payload is still found by 2 s, from the prior). A mass that changes in flight by more
/// than the gate allows (a dropped payload) is refused window after window (`gated`): not handled.
pub const MASS_WALK: f64 = 1e-4;
/// Random walk of the roll bias between windows, rad/s² (ours).
pub const BIAS_WALK: f64 = 5e-3;

/// One sample of the window: the state filter's estimate, the measurement, and the thrust applied
/// over the period after it (known one step later).
#[derive(Debug, Clone)]
struct Entry {
    x: [f64; 12],
    z: [f64; MEAS_DIM],
    present: [bool; MEAS_DIM],
    u_after: Option<[f64; 4]>,
}

/// The parameter population and its window.
#[derive(Debug, Clone)]
pub struct ParameterIndividuals {
    cfg: ParameterConfig,
    model: QuadModel,
    rng: ChaCha8Rng,
    /// (mass, roll bias) per individual.
    pop: Vec<[f64; 2]>,
    /// Per individual: the altitude misfit (what selects the mass) and the roll misfit (what
    /// selects the bias).
    cost: Vec<[f64; 2]>,
    mean: [f64; 2],
    /// Smallest mutation per coordinate, so the population can follow a change (ours: 0.2 % of the
    /// mass, 0.005 rad/s²).
    floor: [f64; 2],
    window: std::collections::VecDeque<Entry>,
    since: usize,
    /// The evidence accumulated over the windows: mean and variance per parameter (the prior
    /// until the first window), and how many window results the gate refused.
    belief: [f64; 2],
    belief_var: [f64; 2],
    gated: u64,
    /// Work space of an evaluation, kept so that a step allocates nothing: the residual series,
    /// the ranking, the next generation and its costs.
    series: [Vec<(f64, f64)>; 3],
    order: [Vec<usize>; 2],
    next: Vec<[f64; 2]>,
    next_cost: Vec<[f64; 2]>,
}

/// Measurement components scored: roll (0), roll rate (3), altitude (6).
const PHI: usize = 0;
const P: usize = 3;
const H: usize = 6;

impl ParameterIndividuals {
    /// A population around `model`'s mass and no bias, every draw from `seed`.
    pub fn new(model: QuadModel, cfg: ParameterConfig, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m0 = model.params().mass;
        let n = cfg.population.max(4);
        let pop: Vec<[f64; 2]> = (0..n)
            .map(|_| {
                let a: f64 = rng.sample(StandardNormal);
                let b: f64 = rng.sample(StandardNormal);
                [m0 * (1.0 + cfg.mass_prior * a).max(0.2), cfg.bias_prior * b]
            })
            .collect();
        let mut s = Self {
            cfg: ParameterConfig { population: n, ..cfg },
            model,
            rng,
            cost: vec![[0.0; 2]; n],
            mean: [m0, 0.0],
            floor: [2e-3 * m0, 5e-3],
            pop,
            window: std::collections::VecDeque::with_capacity(cfg.window + 1),
            since: 0,
            belief: [m0, 0.0],
            belief_var: [(cfg.mass_prior * m0).powi(2), cfg.bias_prior.powi(2)],
            gated: 0,
            series: std::array::from_fn(|_| Vec::with_capacity(cfg.window)),
            order: [Vec::with_capacity(n), Vec::with_capacity(n)],
            next: Vec::with_capacity(n),
            next_cost: Vec::with_capacity(n),
        };
        s.mean = s.population_mean();
        s
    }

    /// The population, its costs, its window of samples and its RNG as bytes (see
    /// [`crate::snapshot`]).
    pub fn snapshot(&self) -> Vec<u8> {
        let mut w = crate::snapshot::Writer::new("gf-params individuals");
        w.f64s(self.pop.as_flattened());
        w.f64s(self.cost.as_flattened());
        w.f64s(&self.mean);
        w.u64(self.since as u64);
        w.f64s(&self.belief);
        w.f64s(&self.belief_var);
        w.u64(self.gated);
        w.u64(self.window.len() as u64);
        for e in &self.window {
            w.f64s(&e.x);
            w.f64s(&e.z);
            w.bools(&e.present);
            w.u64(u64::from(e.u_after.is_some()));
            w.f64s(&e.u_after.unwrap_or_default());
        }
        w.rng(&self.rng);
        w.finish()
    }

    /// Restores [`ParameterIndividuals::snapshot`] of individuals built the same way.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), crate::snapshot::SnapshotError> {
        use crate::snapshot::SnapshotError;
        let mut r = crate::snapshot::Reader::new(bytes, "gf-params individuals")?;
        r.f64s("population", self.pop.as_flattened_mut())?;
        r.f64s("cost", self.cost.as_flattened_mut())?;
        r.f64s("mean", &mut self.mean)?;
        self.since =
            usize::try_from(r.u64()?).map_err(|_| SnapshotError::Malformed("`since` too large".into()))?;
        r.f64s("belief", &mut self.belief)?;
        r.f64s("belief variance", &mut self.belief_var)?;
        self.gated = r.u64()?;
        let n = r.u64()?;
        if n > self.cfg.window as u64 {
            return Err(SnapshotError::Size {
                field: "window",
                expected: self.cfg.window,
                found: usize::try_from(n).unwrap_or(usize::MAX),
            });
        }
        self.window.clear();
        for _ in 0..n {
            let mut e = Entry {
                x: [0.0; 12],
                z: [0.0; MEAS_DIM],
                present: [false; MEAS_DIM],
                u_after: None,
            };
            r.f64s("window x", &mut e.x)?;
            r.f64s("window z", &mut e.z)?;
            r.bools("window present", &mut e.present)?;
            let has_u = r.u64()? == 1;
            let mut u = [0.0; 4];
            r.f64s("window u", &mut u)?;
            e.u_after = has_u.then_some(u);
            self.window.push_back(e);
        }
        self.rng = r.rng()?;
        r.finish()
    }

    /// The estimate that reaches the model and the controller (mass kg, roll bias rad/s²): the
    /// evidence accumulated over the windows, each parameter once its standard deviation is below
    /// its gate ([`MASS_GATE`] of the model's mass, [`BIAS_GATE`]), the model's value until then.
    pub fn estimate(&self) -> [f64; 2] {
        let m0 = self.model.params().mass;
        let sd = self.belief_var.map(f64::sqrt);
        [
            if sd[0] < MASS_GATE * m0 {
                self.belief[0]
            } else {
                m0
            },
            if sd[1] < BIAS_GATE { self.belief[1] } else { 0.0 },
        ]
    }

    /// The accumulated evidence: mean and standard deviation per parameter.
    pub fn belief(&self) -> ([f64; 2], [f64; 2]) {
        (self.belief, self.belief_var.map(f64::sqrt))
    }

    /// Window results the innovation gate refused.
    pub fn gated(&self) -> u64 {
        self.gated
    }

    /// Fuses one window's result (the population's mean and spread) into the belief: a random walk
    /// between windows, then a scalar Kalman update per parameter, refused when the innovation is
    /// beyond [`GATE_SIGMAS`] of its spread.
    fn accumulate(&mut self) {
        let m0 = self.model.params().mass;
        let walk = [MASS_WALK * m0, BIAS_WALK];
        let spread = self.spread();
        for j in 0..2 {
            self.belief_var[j] += walk[j] * walk[j];
            // Windows overlap by half and the population's spread understates what a window
            // knows: its variance is counted twice.
            let r = 2.0 * spread[j] * spread[j];
            let nu = self.mean[j] - self.belief[j];
            let s = self.belief_var[j] + r;
            if !(s > 0.0 && nu.is_finite()) || nu * nu > GATE_SIGMAS * GATE_SIGMAS * s {
                self.gated += 1;
                continue;
            }
            let k = self.belief_var[j] / s;
            self.belief[j] += k * nu;
            self.belief_var[j] *= 1.0 - k;
        }
    }

    /// Takes step k: the thrust applied since the previous sample, the state filter's estimate and
    /// the measurement of this one; evaluates and evolves the population every `every` samples
    /// once the window is full.
    pub fn push(&mut self, applied: &[f64; 4], x: &[f64], z: &[f64; MEAS_DIM], present: &[bool; MEAS_DIM]) {
        if let Some(last) = self.window.back_mut() {
            last.u_after = Some(*applied);
        }
        let mut xs = [0.0; 12];
        xs.copy_from_slice(&x[..12]);
        self.window.push_back(Entry {
            x: xs,
            z: *z,
            present: *present,
            u_after: None,
        });
        if self.window.len() > self.cfg.window {
            self.window.pop_front();
        }
        self.since += 1;
        if self.window.len() == self.cfg.window && self.since >= self.cfg.every {
            self.since = 0;
            self.evolve();
        }
    }

    fn population_mean(&self) -> [f64; 2] {
        let n = self.pop.len() as f64;
        let mut m = [0.0; 2];
        for p in &self.pop {
            m[0] += p[0] / n;
            m[1] += p[1] / n;
        }
        m
    }

    fn spread(&self) -> [f64; 2] {
        let n = self.pop.len() as f64;
        let m = self.population_mean();
        let mut s = [0.0; 2];
        for p in &self.pop {
            s[0] += (p[0] - m[0]).powi(2) / n;
            s[1] += (p[1] - m[1]).powi(2) / n;
        }
        [s[0].sqrt().max(self.floor[0]), s[1].sqrt().max(self.floor[1])]
    }

    /// The window's output error for (mass, bias), after removing what a wrong start explains: the
    /// altitude's, which the mass moves, and the roll's and roll rate's, which the bias moves.
    fn fitness(&self, p: [f64; 2], series: &mut [Vec<(f64, f64)>; 3]) -> [f64; 2] {
        // QuadModel holds no heap data: this copy allocates nothing.
        let mut model = self.model.clone();
        model.set_parameters(p[0], p[1]);
        let r = model.r_std();
        let Some(first) = self.window.front() else {
            return [f64::INFINITY; 2];
        };
        let mut x = first.x;
        let mut zbuf = [0.0; MEAS_DIM];
        for s in series.iter_mut() {
            s.clear();
        }
        let h = model.period();
        for (i, e) in self.window.iter().enumerate() {
            if i > 0 {
                let Some(u) = self.window[i - 1].u_after else {
                    break;
                };
                model.propagate(0, &mut x, &u);
            }
            model.measure(&x, &mut zbuf);
            let t = i as f64 * h;
            for (slot, c) in [(0, H), (1, PHI), (2, P)] {
                if e.present[c] {
                    series[slot].push((t, (e.z[c] - zbuf[c]) / r[c]));
                }
            }
        }
        // Altitude and roll: remove an offset and a slope (a wrong start position and rate);
        // roll rate: an offset.
        [
            detrended(&series[0], true),
            detrended(&series[1], true) + detrended(&series[2], false),
        ]
    }

    /// Evaluates the population on the window and evolves it. Each gene is selected on the output
    /// it moves: the mass on the altitude misfit, the bias on the roll misfit. Why: selected on
    /// their sum, the roll's misfit (the white roll disturbance leaves a curvature no constant bias
    /// fits) decides which individuals survive and their mass genes ride along unselected: fed the
    /// true state on the noisy step, the mass so drifted to 0.786 kg for a 0.8 kg plant (exact
    /// without noise, 0.8015 at hover); selected apart, the two do not disturb each other (the
    /// mass hardly moves the roll, the bias hardly the altitude).
    fn evolve(&mut self) {
        let n = self.pop.len();
        let mut series = std::mem::take(&mut self.series);
        let (mut order, mut next, mut next_cost) = (
            std::mem::take(&mut self.order),
            std::mem::take(&mut self.next),
            std::mem::take(&mut self.next_cost),
        );
        for i in 0..n {
            self.cost[i] = self.fitness(self.pop[i], &mut series);
        }
        for _ in 0..self.cfg.generations {
            let spread = self.spread();
            for (j, o) in order.iter_mut().enumerate() {
                o.clear();
                o.extend(0..n);
                o.sort_by(|a, b| self.cost[*a][j].total_cmp(&self.cost[*b][j]));
            }
            next.clear();
            next_cost.clear();
            // Elitism per gene: the best mass with the best bias, the second with the second.
            for (&a, &b) in order[0].iter().zip(&order[1]).take(2) {
                let child = [self.pop[a][0], self.pop[b][1]];
                next_cost.push(self.fitness(child, &mut series));
                next.push(child);
            }
            while next.len() < n {
                let mut child = [0.0; 2];
                for (j, c) in child.iter_mut().enumerate() {
                    let cost = &self.cost;
                    let pick = |rng: &mut ChaCha8Rng| {
                        let (a, b) = (rng.random_range(0..n), rng.random_range(0..n));
                        if cost[a][j] <= cost[b][j] { a } else { b }
                    };
                    let (a, b) = (pick(&mut self.rng), pick(&mut self.rng));
                    let alpha: f64 = self.rng.random();
                    let g: f64 = self.rng.sample(StandardNormal);
                    *c = alpha * self.pop[a][j] + (1.0 - alpha) * self.pop[b][j] + 0.5 * spread[j] * g;
                }
                child[0] = child[0].max(0.1 * self.model.params().mass);
                next_cost.push(self.fitness(child, &mut series));
                next.push(child);
            }
            std::mem::swap(&mut self.pop, &mut next);
            std::mem::swap(&mut self.cost, &mut next_cost);
        }
        (self.series, self.order, self.next, self.next_cost) = (series, order, next, next_cost);
        self.mean = self.population_mean();
        self.accumulate();
    }
}

/// Sum of squares of the residuals left after a least-squares fit of an offset (and a slope).
fn detrended(s: &[(f64, f64)], slope: bool) -> f64 {
    let n = s.len() as f64;
    if s.is_empty() {
        return 0.0;
    }
    let (mt, my) = (
        s.iter().map(|(t, _)| t).sum::<f64>() / n,
        s.iter().map(|(_, y)| y).sum::<f64>() / n,
    );
    let b = if slope {
        let stt: f64 = s.iter().map(|(t, _)| (t - mt).powi(2)).sum();
        let sty: f64 = s.iter().map(|(t, y)| (t - mt) * (y - my)).sum();
        if stt > 0.0 { sty / stt } else { 0.0 }
    } else {
        0.0
    };
    s.iter().map(|(t, y)| (y - my - b * (t - mt)).powi(2)).sum()
}

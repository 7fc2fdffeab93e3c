//! The filters: Kalman (linear KF / EKF) and the carried-population Genetic Filter (the particle
//! filter is in `particle`, the consistent GF in `gf`).

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::model::{Meas, Model};
use crate::snapshot::{Reader, SnapshotError, Writer};

/// What every filter offers the closed loop and the benchmarks.
pub trait Estimator: Send {
    /// Short name (`kf`, `ekf`, `pf`, `gf`).
    fn name(&self) -> &'static str;
    /// Advances one step with the applied input.
    fn predict(&mut self, u: &[f64]);
    /// Corrects with a measurement; `None` (all sensors missing) leaves the prediction.
    fn update(&mut self, m: Option<Meas<'_>>);
    /// The estimate.
    fn estimate(&self) -> &[f64];
    /// Standard deviation of the estimate per state (covariance diagonal or population spread).
    fn spread(&self) -> Vec<f64>;
    /// [`Estimator::spread`] into `out` (one per state), allocating nothing: what the loop reports
    /// every step.
    fn spread_into(&self, out: &mut [f64]);
    /// Whether the innovations stay in their band, for a filter that watches them.
    fn health(&self) -> Option<crate::Health> {
        None
    }
    /// Restarts at x0 with standard deviation std0 per state.
    fn reset(&mut self, x0: &[f64], std0: &[f64]);
    /// The whole memory as bytes (states, covariance or population, RNG stream, step counter,
    /// the model's estimated parameters): an estimator built the same way and restored from it
    /// continues bit for bit.
    fn snapshot(&self) -> Vec<u8>;
    /// Restores a [`Estimator::snapshot`]; refuses one of another estimator or size.
    fn restore(&mut self, bytes: &[u8]) -> Result<(), SnapshotError>;
}

pub(crate) fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// Kalman filter on any [`Model`], with Jacobians by central differences. On a linear model the
/// Jacobians are the model's matrices (to rounding), so this is the linear Kalman filter; on a
/// nonlinear one it is the extended Kalman filter.
///
/// The update processes the present measurement components one at a time (R is diagonal, so this
/// is the batch update, with H linearised once at the prior): no matrix inverse, a variable number
/// of present components without resizing anything, and for one scalar component Joseph's form
/// with the optimal gain is exactly P − p pᵀ / s (p = P hᵀ), symmetric by construction. Every matrix
/// is allocated once, so a step allocates nothing.
#[derive(Debug, Clone)]
pub struct Kalman<M: Model> {
    model: M,
    name: &'static str,
    k: u64,
    x: DVector<f64>,
    p: DMatrix<f64>,
    /// Work space, sized at construction: the state Jacobian F, F·P, the
    /// measurement Jacobian H, the predicted measurement, the finite-difference buffers, P·hᵀ and
    /// the accumulated correction.
    f: DMatrix<f64>,
    fp: DMatrix<f64>,
    h: DMatrix<f64>,
    zhat: Vec<f64>,
    xp: Vec<f64>,
    plus: Vec<f64>,
    minus: Vec<f64>,
    ph: DVector<f64>,
    dx: DVector<f64>,
}

/// Writes the central-difference Jacobian of `f` at `x` into `j` (rows: outputs), with `xp`,
/// `plus` and `minus` as work space (lengths: x's, and at least j's rows).
fn jacobian_into(
    j: &mut DMatrix<f64>,
    x: &[f64],
    xp: &mut [f64],
    plus: &mut [f64],
    minus: &mut [f64],
    f: impl Fn(&[f64], &mut [f64]),
) {
    let n_out = j.nrows();
    xp.copy_from_slice(x);
    for c in 0..x.len() {
        let d = 1e-6 * x[c].abs().max(1.0);
        xp[c] = x[c] + d;
        f(xp, &mut plus[..n_out]);
        xp[c] = x[c] - d;
        f(xp, &mut minus[..n_out]);
        xp[c] = x[c];
        for r in 0..n_out {
            j[(r, c)] = (plus[r] - minus[r]) / (2.0 * d);
        }
    }
}

impl<M: Model + Send> Kalman<M> {
    /// A filter at x0 with standard deviation std0; `name` is `kf` or `ekf`.
    pub fn new(model: M, name: &'static str, x0: &[f64], std0: &[f64]) -> Self {
        let (n, nz) = (x0.len(), model.meas_dim());
        let w = n.max(nz);
        let mut f = Self {
            model,
            name,
            k: 0,
            x: DVector::zeros(n),
            p: DMatrix::zeros(n, n),
            f: DMatrix::zeros(n, n),
            fp: DMatrix::zeros(n, n),
            h: DMatrix::zeros(nz, n),
            zhat: vec![0.0; nz],
            xp: vec![0.0; n],
            plus: vec![0.0; w],
            minus: vec![0.0; w],
            ph: DVector::zeros(n),
            dx: DVector::zeros(n),
        };
        f.reset(x0, std0);
        f
    }

    /// The covariance.
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }
}

impl<M: Model + Send> Estimator for Kalman<M> {
    fn name(&self) -> &'static str {
        self.name
    }
    fn snapshot(&self) -> Vec<u8> {
        let mut w = Writer::new(self.name);
        w.u64(self.k);
        w.f64s(self.x.as_slice());
        w.f64s(self.p.as_slice());
        self.model.save(&mut w);
        w.finish()
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = Reader::new(bytes, self.name)?;
        self.k = r.u64()?;
        r.f64s("x", self.x.as_mut_slice())?;
        r.f64s("P", self.p.as_mut_slice())?;
        self.model.load(&mut r)?;
        r.finish()
    }
    fn predict(&mut self, u: &[f64]) {
        self.k += 1;
        let (m, k) = (&self.model, self.k);
        jacobian_into(
            &mut self.f,
            self.x.as_slice(),
            &mut self.xp,
            &mut self.plus,
            &mut self.minus,
            |x, out| {
                out.copy_from_slice(x);
                m.propagate(k, out, u);
            },
        );
        m.propagate(k, self.x.as_mut_slice(), u);
        // P ← F P Fᵀ + Q through the preallocated F·P, in plain loops: nalgebra's gemm hands
        // matrices of this size to matrixmultiply, which allocates its packing buffers per call.
        let n = self.x.len();
        for r in 0..n {
            for c in 0..n {
                self.fp[(r, c)] = (0..n).map(|k| self.f[(r, k)] * self.p[(k, c)]).sum();
            }
        }
        for r in 0..n {
            for c in 0..n {
                self.p[(r, c)] = (0..n).map(|k| self.fp[(r, k)] * self.f[(c, k)]).sum();
            }
        }
        for (i, q) in m.q_std().iter().enumerate() {
            self.p[(i, i)] += q * q;
        }
    }
    fn update(&mut self, meas: Option<Meas<'_>>) {
        let Some(meas) = meas else { return };
        let m = &self.model;
        if !meas.present.iter().any(|p| *p) {
            return;
        }
        let n = self.x.len();
        jacobian_into(
            &mut self.h,
            self.x.as_slice(),
            &mut self.xp,
            &mut self.plus,
            &mut self.minus,
            |x, out| m.measure(x, out),
        );
        m.measure(self.x.as_slice(), &mut self.zhat);
        self.dx.fill(0.0);
        for i in (0..m.meas_dim()).filter(|i| meas.present[*i]) {
            // The innovation of component i after the components before it moved the state.
            // Plain loops: a row view's transpose would be a new matrix.
            let predicted = self.zhat[i] + (0..n).map(|c| self.h[(i, c)] * self.dx[c]).sum::<f64>();
            let innovation = meas.z[i] - predicted;
            for r in 0..n {
                self.ph[r] = (0..n).map(|c| self.p[(r, c)] * self.h[(i, c)]).sum();
            }
            let s = (0..n).map(|c| self.h[(i, c)] * self.ph[c]).sum::<f64>() + m.r_std()[i].powi(2);
            if !(s.is_finite() && s > 0.0) {
                continue;
            }
            self.dx.axpy(innovation / s, &self.ph, 1.0);
            for r in 0..n {
                for c in 0..n {
                    self.p[(r, c)] -= self.ph[r] * self.ph[c] / s;
                }
            }
        }
        self.x += &self.dx;
    }
    fn estimate(&self) -> &[f64] {
        self.x.as_slice()
    }
    fn spread(&self) -> Vec<f64> {
        self.p.diagonal().iter().map(|v| v.max(0.0).sqrt()).collect()
    }
    fn spread_into(&self, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.p[(i, i)].max(0.0).sqrt();
        }
    }
    fn reset(&mut self, x0: &[f64], std0: &[f64]) {
        self.k = 0;
        self.x.copy_from_slice(x0);
        self.p.fill(0.0);
        for (i, s) in std0.iter().enumerate() {
            self.p[(i, i)] = s * s;
        }
    }
}

/// Gaussian log-likelihood misfit Σ ((z − h(x)) / r)² over the present components.
pub(crate) fn misfit<M: Model>(m: &M, x: &[f64], meas: &Meas<'_>, zbuf: &mut [f64]) -> f64 {
    m.measure(x, zbuf);
    let r = m.r_std();
    (0..zbuf.len())
        .filter(|i| meas.present[*i])
        .map(|i| ((meas.z[i] - zbuf[i]) / r[i]).powi(2))
        .sum()
}

/// [`population_spread`] into `out` (no allocation).
fn spread_into(pop: &[f64], mean: &[f64], n: usize, out: &mut [f64]) {
    let d = mean.len();
    for (j, o) in out.iter_mut().enumerate() {
        *o = ((0..n).map(|i| (pop[i * d + j] - mean[j]).powi(2)).sum::<f64>() / n as f64).sqrt();
    }
}

fn population_spread(pop: &[f64], mean: &[f64], n: usize) -> Vec<f64> {
    let d = mean.len();
    (0..d)
        .map(|j| ((0..n).map(|i| (pop[i * d + j] - mean[j]).powi(2)).sum::<f64>() / n as f64).sqrt())
        .collect()
}

/// Settings of the Genetic Filter. Defaults are ours (the paper gives none): small populations and
/// few generations, because the population is carried from step to step (see [`Genetic`]) and only
/// has to refine, not rediscover, the posterior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GfConfig {
    /// Individuals.
    pub population: usize,
    /// GA generations per measurement (the paper's i_max of Algorithm 2).
    pub generations: usize,
    /// Probability that a child is a blend of two parents (else a copy of the first).
    pub crossover: f64,
    /// Probability that each state of a child is mutated.
    pub mutation: f64,
    /// Mutation standard deviation as a fraction of the prior spread of that state.
    pub mutation_scale: f64,
    /// Best individuals copied unchanged into the next generation.
    pub elites: usize,
    /// Tournament size of the selection.
    pub tournament: usize,
}

impl Default for GfConfig {
    fn default() -> Self {
        Self {
            population: 40,
            generations: 2,
            crossover: 0.8,
            mutation: 0.1,
            mutation_scale: 0.5,
            elites: 2,
            tournament: 2,
        }
    }
}

/// The Genetic Filter (paper Algorithm 2), as we read it:
///
/// - the population is carried from one measurement to the next; each step first propagates every
///   individual through the model with process noise drawn from Q (Algorithm 2's "propagate
///   individuals"), which makes the population a sample of the prior;
/// - the cost of an individual is a negative log-posterior: the measurement misfit weighted by R⁻¹
///   plus its deviation from its own propagated (prior) state, weighted by the prior's spread (the
///   population's per-state standard deviation, floored at Q); children inherit the prior state of
///   their first parent. Without the prior term, states no sensor sees (velocities) are not
///   estimable and the GA degenerates to a likelihood search. Measuring the deviation from each
///   individual's own prior rather than from the population mean keeps multimodal priors (UNGM's
///   sign ambiguity) intact: on UNGM that took the mean RMSE from 10.0 to 7.3 at 200 × 5, and
///   fewer generations (less selection pressure) to 5.7 at 200 × 2;
/// - `generations` rounds of tournament selection, blend crossover, Gaussian mutation and elitism;
/// - the estimate is the mean of the last generation (the paper's choice), which also becomes the
///   next step's population.
///
/// A missing measurement leaves the propagated population as it is (predict only), so its spread
/// grows with Q. Every draw comes from the seeded RNG.
#[derive(Debug, Clone)]
pub struct Genetic<M: Model> {
    model: M,
    cfg: GfConfig,
    k: u64,
    pop: Vec<f64>,
    next: Vec<f64>,
    /// Each individual's propagated (prior) state, inherited from its first parent.
    origin: Vec<f64>,
    next_origin: Vec<f64>,
    cost: Vec<f64>,
    mean: Vec<f64>,
    prior_mean: Vec<f64>,
    prior_std: Vec<f64>,
    rng: ChaCha8Rng,
    zbuf: Vec<f64>,
    order: Vec<usize>,
    /// A child being bred (kept between updates: no allocation per step).
    child: Vec<f64>,
}

impl<M: Model + Send> Genetic<M> {
    /// A filter with its population drawn around x0, every draw from `seed`.
    pub fn new(model: M, cfg: GfConfig, x0: &[f64], std0: &[f64], seed: u64) -> Self {
        let d = x0.len();
        let zdim = model.meas_dim();
        let cfg = GfConfig {
            population: cfg.population.max(2),
            tournament: cfg.tournament.max(1),
            ..cfg
        };
        let mut f = Self {
            model,
            cfg,
            k: 0,
            pop: Vec::new(),
            next: Vec::new(),
            origin: Vec::new(),
            next_origin: Vec::new(),
            cost: vec![0.0; cfg.population],
            mean: vec![0.0; d],
            prior_mean: vec![0.0; d],
            prior_std: vec![0.0; d],
            rng: ChaCha8Rng::seed_from_u64(seed),
            zbuf: vec![0.0; zdim],
            order: (0..cfg.population).collect(),
            child: vec![0.0; d],
        };
        f.reset(x0, std0);
        f
    }

    /// The model the population is propagated with (e.g. to give it newly estimated parameters).
    pub fn model_mut(&mut self) -> &mut M {
        &mut self.model
    }

    fn mean_of_population(&mut self) {
        let (n, d) = (self.cfg.population, self.mean.len());
        self.mean.iter_mut().for_each(|m| *m = 0.0);
        for i in 0..n {
            for j in 0..d {
                self.mean[j] += self.pop[i * d + j] / n as f64;
            }
        }
    }

    /// Costs of the whole population (fields borrowed apart, so no copies).
    fn evaluate(&mut self, meas: &Meas<'_>) {
        let d = self.mean.len();
        for (i, c) in self.cost.iter_mut().enumerate() {
            let x = &self.pop[i * d..(i + 1) * d];
            let o = &self.origin[i * d..(i + 1) * d];
            let prior: f64 = x
                .iter()
                .zip(o.iter().zip(&self.prior_std))
                .map(|(xi, (m, s))| ((xi - m) / s).powi(2))
                .sum();
            *c = misfit(&self.model, x, meas, &mut self.zbuf) + prior;
        }
    }

    fn select(&mut self) -> usize {
        let n = self.cfg.population;
        let mut best = self.rng.random_range(0..n);
        for _ in 1..self.cfg.tournament {
            let c = self.rng.random_range(0..n);
            if self.cost[c] < self.cost[best] {
                best = c;
            }
        }
        best
    }
}

impl<M: Model + Send> Estimator for Genetic<M> {
    fn name(&self) -> &'static str {
        "gf"
    }
    // Everything an update reads before writing it, and what the accessors report: the
    // population, the ranking (sorted stably from the last one), the costs, the mean, the prior
    // (`prior_mean`, `prior_std`), the RNG. `origin`, `next`, `next_origin`, `child` and `zbuf` are
    // written before they are read in every update.
    fn snapshot(&self) -> Vec<u8> {
        let mut w = Writer::new("gf");
        w.u64(self.k);
        w.f64s(&self.pop);
        w.f64s(&self.cost);
        w.usizes(&self.order);
        w.f64s(&self.mean);
        w.f64s(&self.prior_mean);
        w.f64s(&self.prior_std);
        w.rng(&self.rng);
        self.model.save(&mut w);
        w.finish()
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = Reader::new(bytes, "gf")?;
        self.k = r.u64()?;
        r.f64s("population", &mut self.pop)?;
        r.f64s("cost", &mut self.cost)?;
        let n = self.order.len();
        r.usizes("order", &mut self.order, n)?;
        r.f64s("mean", &mut self.mean)?;
        r.f64s("prior_mean", &mut self.prior_mean)?;
        r.f64s("prior_std", &mut self.prior_std)?;
        self.rng = r.rng()?;
        self.model.load(&mut r)?;
        r.finish()
    }
    fn predict(&mut self, u: &[f64]) {
        self.k += 1;
        let (n, d) = (self.cfg.population, self.mean.len());
        for i in 0..n {
            let x = &mut self.pop[i * d..(i + 1) * d];
            self.model.propagate(self.k, x, u);
            for (j, xj) in x.iter_mut().enumerate() {
                *xj += self.model.q_std()[j] * normal(&mut self.rng);
            }
        }
        self.mean_of_population();
    }
    fn update(&mut self, meas: Option<Meas<'_>>) {
        // No measurement, or one with every component missing: predict only. Generations on the
        // prior term alone would only shrink the population's spread without any information.
        let Some(meas) = meas.filter(|m| m.present.iter().any(|p| *p)) else {
            return;
        };
        let (n, d) = (self.cfg.population, self.mean.len());
        // The prior: the propagated population's mean and spread (floored at Q).
        self.prior_mean.copy_from_slice(&self.mean);
        spread_into(&self.pop, &self.mean, n, &mut self.prior_std);
        for (p, q) in self.prior_std.iter_mut().zip(self.model.q_std()) {
            *p = p.max(*q).max(1e-12);
        }
        self.origin.clone_from(&self.pop);
        self.evaluate(&meas);
        let mut child = std::mem::take(&mut self.child);
        for _ in 0..self.cfg.generations {
            self.order.sort_by(|a, b| self.cost[*a].total_cmp(&self.cost[*b]));
            self.next.clear();
            self.next_origin.clear();
            let elites = self.cfg.elites.min(n);
            for e in 0..elites {
                let i = self.order[e];
                self.next.extend_from_slice(&self.pop[i * d..(i + 1) * d]);
                self.next_origin
                    .extend_from_slice(&self.origin[i * d..(i + 1) * d]);
            }
            while self.next.len() < n * d {
                let (a, b) = (self.select(), self.select());
                let blend = self.rng.random::<f64>() < self.cfg.crossover;
                let alpha: f64 = self.rng.random();
                for (j, c) in child.iter_mut().enumerate() {
                    let (xa, xb) = (self.pop[a * d + j], self.pop[b * d + j]);
                    *c = if blend {
                        alpha * xa + (1.0 - alpha) * xb
                    } else {
                        xa
                    };
                    if self.rng.random::<f64>() < self.cfg.mutation {
                        *c += self.cfg.mutation_scale * self.prior_std[j] * normal(&mut self.rng);
                    }
                }
                self.next.extend_from_slice(&child);
                self.next_origin
                    .extend_from_slice(&self.origin[a * d..(a + 1) * d]);
            }
            std::mem::swap(&mut self.pop, &mut self.next);
            std::mem::swap(&mut self.origin, &mut self.next_origin);
            self.evaluate(&meas);
        }
        self.child = child;
        self.mean_of_population();
    }
    fn estimate(&self) -> &[f64] {
        &self.mean
    }
    fn spread(&self) -> Vec<f64> {
        population_spread(&self.pop, &self.mean, self.cfg.population)
    }
    fn spread_into(&self, out: &mut [f64]) {
        spread_into(&self.pop, &self.mean, self.cfg.population, out);
    }
    fn reset(&mut self, x0: &[f64], std0: &[f64]) {
        let d = x0.len();
        self.k = 0;
        self.pop = (0..self.cfg.population * d)
            .map(|i| x0[i % d] + std0[i % d] * normal(&mut self.rng))
            .collect();
        self.mean_of_population();
    }
}

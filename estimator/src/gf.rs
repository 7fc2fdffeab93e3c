//! The Genetic Filter with a correlated update: the paper's regeneration per measurement, a GA on
//! the full posterior cost, and a stated covariance that stays consistent.
//!
//! Why not the population carried from step to step ([`crate::Genetic`]): selection shrinks a
//! carried population at every update whether or not the data say so (measured: ×0.72 a step on
//! altitude), so after a few steps a correction is bounded by a spread of millimetres, not by the
//! error, and a diagonal prior never lets a position error correct a velocity (velocity NEES 6e3).
//!
//! One step, as the paper's two loops:
//! - **outer loop, regeneration**: the population is generated anew around the last estimate from
//!   its stated covariance P⁺ (Cholesky factor L: correlated draws). [`Regeneration::Symmetric`]
//!   (default) takes the 2n points m ± √n·Lₑⱼ, whose propagated mean and covariance are the prior's to
//!   second order with no sampling noise; [`Regeneration::Random`] draws N individuals from
//!   N(m, P⁺), the literal reading;
//! - **propagate** every individual through the model; their mean and covariance, plus the process
//!   noise Q scaled by the inflation factor λ, are the prior (m⁻, P⁻);
//! - **inner loop, the GA**, in the prior's whitened coordinates ξ (x = m⁻ + L⁻ξ, so a mutation
//!   isotropic in ξ is correlated in x along the prior's covariance): the cost of an individual is
//!   the negative log-posterior |ξ|² + Σ((z − h(x))/r)²; tournament selection, blend crossover,
//!   Gaussian mutation scaled by the generation's own spread (so it refines as it converges), and
//!   elitism, for `generations` rounds; the estimate is the mean of the last generation;
//! - **the stated covariance** is the posterior's Laplace approximation at the estimate,
//!   P⁺ = L⁻(I + GᵀG)⁻¹L⁻ᵀ with G = R^{-1/2}·∂h/∂x·L⁻ (the curvature of the cost the GA minimised);
//! - **inflation**: λ follows the largest windowed normalised innovation squared (1 when
//!   consistent): a model error (a wrong mass) shows as innovations larger than the prior says, and
//!   λ widens the process noise until they are not.
//!
//! Every draw comes from the seeded RNG; every buffer is allocated at construction.

// The update is dense linear algebra on row-major buffers allocated once (a step allocates
// nothing); written with indices, as the formulas are, rather than zipped iterators.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::filters::Estimator;
use crate::health::HealthMonitor;
use crate::model::{Meas, Model};
use crate::snapshot::{Reader, SnapshotError, Writer};

/// How the population is generated around the last estimate at each measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Regeneration {
    /// The 2n symmetric points m ± √n·(columns of L), then random individuals up to the population.
    Symmetric,
    /// Every individual drawn from N(m, P⁺) (the paper's text, literally).
    Random,
}

/// Settings of [`GeneticFilter`]. Ours (the paper gives none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeneticConfig {
    /// Individuals of the GA (at least 2n + 1 with [`Regeneration::Symmetric`]).
    pub population: usize,
    /// GA generations per measurement (the paper's i_max).
    pub generations: usize,
    /// Probability that a child is a blend of two parents.
    pub crossover: f64,
    /// Mutation standard deviation, a fraction of the generation's spread per whitened coordinate.
    pub mutation_scale: f64,
    /// Best individuals copied unchanged into the next generation.
    pub elites: usize,
    /// Tournament size.
    pub tournament: usize,
    /// How the population is regenerated.
    pub regeneration: Regeneration,
    /// The search region of generation 0, in units of how far the measurement can move the mode
    /// per whitened coordinate.
    pub search_scale: f64,
    /// Largest inflation factor of Q (ours: 3e3; at a 5 % mass error 3e2 held altitude to 2.7 cm,
    /// 3e3 to 2.3 cm, 1e6 lost it: the GA's search noise grows with the prior it searches).
    pub max_inflation: f64,
    /// Gain of the inflation's integrator per step (on log λ, per unit of excess NIS).
    pub inflation_gain: f64,
}

impl Default for GeneticConfig {
    fn default() -> Self {
        Self {
            population: 80,
            generations: 8,
            crossover: 0.9,
            mutation_scale: 0.3,
            elites: 2,
            tournament: 3,
            regeneration: Regeneration::Symmetric,
            search_scale: 3.0,
            max_inflation: 3e3,
            inflation_gain: 2e-3,
        }
    }
}

/// Writes the lower Cholesky factor of the symmetric n×n `a` into `l` (row-major both), with a
/// jitter added to the diagonal where a pivot is not positive.
///
/// Hand-written rather than nalgebra's `Cholesky`: that one takes its matrix by value, so a step
/// would allocate a copy; this works in buffers allocated once.
fn cholesky(n: usize, a: &[f64], l: &mut [f64]) {
    l.fill(0.0);
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                let floor = 1e-18 * a[i * n + i].abs().max(1e-30);
                l[i * n + i] = s.max(floor).sqrt();
            } else {
                l[i * n + j] = s / l[j * n + j];
            }
        }
    }
}

/// The consistent Genetic Filter. See the module documentation.
#[derive(Debug, Clone)]
pub struct GeneticFilter<M: Model> {
    model: M,
    cfg: GeneticConfig,
    k: u64,
    /// Last estimate and its stated covariance (row-major).
    mean: Vec<f64>,
    cov: Vec<f64>,
    /// The prior of the measurement being fused.
    prior: Vec<f64>,
    prior_cov: Vec<f64>,
    /// Cholesky factors (row-major lower).
    chol: Vec<f64>,
    prior_chol: Vec<f64>,
    /// Individuals in state space (propagation) and whitened (GA), costs, ranking.
    states: Vec<f64>,
    xi: Vec<f64>,
    next: Vec<f64>,
    cost: Vec<f64>,
    order: Vec<usize>,
    child: Vec<f64>,
    xbuf: Vec<f64>,
    zbuf: Vec<f64>,
    zplus: Vec<f64>,
    /// Whitened measurement Jacobian G (nz × n) and the posterior's information matrix I + GᵀG.
    g: Vec<f64>,
    /// The search region and the mutation per whitened coordinate.
    scale: Vec<f64>,
    mutation: Vec<f64>,
    info: Vec<f64>,
    info_chol: Vec<f64>,
    inflation: f64,
    health: HealthMonitor,
    rng: ChaCha8Rng,
    /// Whether a prediction waits for its measurement (the prior is set).
    predicted: bool,
}

impl<M: Model + Send> GeneticFilter<M> {
    /// A filter at x0 with standard deviation std0 (stepped at period `h` for the health window),
    /// every draw from `seed`.
    pub fn new(model: M, cfg: GeneticConfig, x0: &[f64], std0: &[f64], h: f64, seed: u64) -> Self {
        let n = x0.len();
        let nz = model.meas_dim();
        let min = if cfg.regeneration == Regeneration::Symmetric {
            2 * n + 1
        } else {
            2
        };
        let cfg = GeneticConfig {
            population: cfg.population.max(min),
            tournament: cfg.tournament.max(1),
            ..cfg
        };
        let np = cfg.population;
        let mut f = Self {
            model,
            cfg,
            k: 0,
            mean: vec![0.0; n],
            cov: vec![0.0; n * n],
            prior: vec![0.0; n],
            prior_cov: vec![0.0; n * n],
            chol: vec![0.0; n * n],
            prior_chol: vec![0.0; n * n],
            states: vec![0.0; np * n],
            xi: vec![0.0; np * n],
            next: vec![0.0; np * n],
            cost: vec![0.0; np],
            order: (0..np).collect(),
            child: vec![0.0; n],
            xbuf: vec![0.0; n],
            zbuf: vec![0.0; nz],
            zplus: vec![0.0; nz],
            g: vec![0.0; nz * n],
            scale: vec![0.0; n],
            mutation: vec![0.0; n],
            info: vec![0.0; n * n],
            info_chol: vec![0.0; n * n],
            inflation: 1.0,
            health: HealthMonitor::new(h),
            rng: ChaCha8Rng::seed_from_u64(seed),
            predicted: false,
        };
        f.reset(x0, std0);
        f
    }

    /// The model the population is propagated with (e.g. to give it newly estimated parameters).
    pub fn model_mut(&mut self) -> &mut M {
        &mut self.model
    }

    /// The stated covariance (row-major n×n).
    pub fn covariance(&self) -> &[f64] {
        &self.cov
    }

    /// The inflation factor of the prior covariance now.
    pub fn inflation(&self) -> f64 {
        self.inflation
    }

    fn dim(&self) -> usize {
        self.mean.len()
    }

    /// The cost of the whitened individual `xi` (|ξ|² + measurement misfit), its state in `xbuf`.
    fn cost_of(
        model: &M,
        prior: &[f64],
        l: &[f64],
        xi: &[f64],
        meas: &Meas<'_>,
        xbuf: &mut [f64],
        zbuf: &mut [f64],
    ) -> f64 {
        let n = prior.len();
        for (r, (x, row)) in xbuf.iter_mut().zip(l.chunks_exact(n)).enumerate() {
            *x = prior[r] + row[..=r].iter().zip(xi).map(|(a, b)| a * b).sum::<f64>();
        }
        model.measure(xbuf, zbuf);
        let rs = model.r_std();
        let misfit: f64 = (0..zbuf.len())
            .filter(|i| meas.present[*i])
            .map(|i| ((meas.z[i] - zbuf[i]) / rs[i]).powi(2))
            .sum();
        xi.iter().map(|v| v * v).sum::<f64>() + misfit
    }

    /// The costs of every individual of the generation in `xi`.
    fn evaluate(&mut self, meas: &Meas<'_>) {
        let n = self.dim();
        for (i, c) in self.cost.iter_mut().enumerate() {
            *c = Self::cost_of(
                &self.model,
                &self.prior,
                &self.prior_chol,
                &self.xi[i * n..(i + 1) * n],
                meas,
                &mut self.xbuf,
                &mut self.zbuf,
            );
        }
    }

    fn select(&mut self) -> usize {
        let np = self.cfg.population;
        let mut best = self.rng.random_range(0..np);
        for _ in 1..self.cfg.tournament {
            let c = self.rng.random_range(0..np);
            if self.cost[c] < self.cost[best] {
                best = c;
            }
        }
        best
    }

    /// The innovations of the prior, normalised, into the health monitor and the inflation.
    fn watch_innovations(&mut self, meas: &Meas<'_>) {
        let n = self.dim();
        self.model.measure(&self.prior, &mut self.zbuf);
        // Innovation variance per component: (H P⁻ Hᵀ)_ii + r_i², H by central differences.
        self.jacobian_into_g(false);
        let rs = self.model.r_std();
        for i in (0..self.zbuf.len()).filter(|i| meas.present[*i]) {
            let mut s = 0.0;
            for a in 0..n {
                for b in 0..n {
                    s += self.g[i * n + a] * self.prior_cov[a * n + b] * self.g[i * n + b];
                }
            }
            s += rs[i] * rs[i];
            let nu = meas.z[i] - self.zbuf[i];
            if s > 0.0 && s.is_finite() {
                self.health.observe(i, nu * nu / s);
            }
        }
        self.health.end_step();
        // λ never goes below 1: the prior the population states is the least it can be.
        self.inflation = self
            .health
            .inflate(self.inflation, self.cfg.inflation_gain, self.cfg.max_inflation);
    }

    /// ∂h/∂x at `prior` (whiten: false) or ∂h/∂x·L⁻ scaled by 1/r at `mean` (whiten: true) into g.
    fn jacobian_into_g(&mut self, whiten: bool) {
        let n = self.dim();
        let nz = self.zbuf.len();
        let at = if whiten { &self.mean } else { &self.prior };
        self.xbuf.copy_from_slice(at);
        for c in 0..n {
            let d = 1e-6 * at[c].abs().max(1.0);
            self.xbuf[c] = at[c] + d;
            self.model.measure(&self.xbuf, &mut self.zplus);
            self.xbuf[c] = at[c] - d;
            self.model.measure(&self.xbuf, &mut self.zbuf);
            self.xbuf[c] = at[c];
            for r in 0..nz {
                self.g[r * n + c] = (self.zplus[r] - self.zbuf[r]) / (2.0 * d);
            }
        }
        if whiten {
            // G = R^{-1/2} H L⁻, in place row by row (child as the row buffer).
            let rs = self.model.r_std();
            for r in 0..nz {
                for c in 0..n {
                    self.child[c] = (c..n)
                        .map(|k| self.g[r * n + k] * self.prior_chol[k * n + c])
                        .sum::<f64>()
                        / rs[r];
                }
                self.g[r * n..(r + 1) * n].copy_from_slice(&self.child);
            }
        }
    }
}

impl<M: Model + Send> Estimator for GeneticFilter<M> {
    fn name(&self) -> &'static str {
        "gf"
    }

    fn predict(&mut self, u: &[f64]) {
        self.k += 1;
        let (n, np) = (self.dim(), self.cfg.population);
        cholesky(n, &self.cov, &mut self.chol);
        // Outer loop: the population generated anew around the last estimate.
        let sym = self.cfg.regeneration == Regeneration::Symmetric;
        let spread = (n as f64).sqrt();
        // The symmetric points alone carry the prior's moments (and generation 0 is drawn anew in
        // the update), so only they are propagated; the literal reading propagates every draw.
        let m = if sym { 2 * n } else { np };
        for i in 0..m {
            for j in 0..n {
                self.child[j] = if sym && i < 2 * n {
                    let sign = if i < n { spread } else { -spread };
                    if j == i % n { sign } else { 0.0 }
                } else {
                    self.rng.sample(StandardNormal)
                };
            }
            let x = &mut self.states[i * n..(i + 1) * n];
            for r in 0..n {
                x[r] = self.mean[r] + (0..=r).map(|c| self.chol[r * n + c] * self.child[c]).sum::<f64>();
            }
            self.model.propagate(self.k, x, u);
        }
        // The prior: the propagated points' mean and covariance (the symmetric points alone when
        // there are, which carry the moments exactly; all of them otherwise), Q, the inflation.
        for j in 0..n {
            self.prior[j] = (0..m).map(|i| self.states[i * n + j]).sum::<f64>() / m as f64;
        }
        let denom = if sym { m as f64 } else { (m - 1) as f64 };
        for a in 0..n {
            for b in 0..=a {
                let c = (0..m)
                    .map(|i| {
                        (self.states[i * n + a] - self.prior[a]) * (self.states[i * n + b] - self.prior[b])
                    })
                    .sum::<f64>()
                    / denom;
                self.prior_cov[a * n + b] = c;
                self.prior_cov[b * n + a] = c;
            }
        }
        let q = self.model.q_std();
        // λ on Q, not on the whole prior: multiplying the prior at every step compounds (a λ of
        // 10 for a second of late samples is 10^1000) and let the GA's search noise into the
        // velocities (0.6 m/s RMS at a 5 % mass error).
        for a in 0..n {
            self.prior_cov[a * n + a] += q[a] * q[a] * self.inflation;
        }
        self.mean.copy_from_slice(&self.prior);
        self.cov.copy_from_slice(&self.prior_cov);
        self.predicted = true;
    }

    fn update(&mut self, meas: Option<Meas<'_>>) {
        let Some(meas) = meas.filter(|m| m.present.iter().any(|p| *p)) else {
            return;
        };
        if !self.predicted {
            // The first measurement: the initial estimate is the prior.
            self.prior.copy_from_slice(&self.mean);
            self.prior_cov.copy_from_slice(&self.cov);
        }
        let propagated = std::mem::replace(&mut self.predicted, false);
        self.watch_innovations(&meas);
        let (n, np) = (self.dim(), self.cfg.population);
        cholesky(n, &self.prior_cov, &mut self.prior_chol);
        // Generation 0: the propagated individuals whitened (solve L⁻ξ = x − m⁻), or before any
        // prediction draws from the prior; and the prior mean itself (ξ = 0) in place of the last.
        if self.cfg.regeneration == Regeneration::Random && propagated {
            // The literal reading: generation 0 is the propagated draws (whitened: L⁻ξ = x − m⁻).
            for i in 0..np {
                for r in 0..n {
                    let s: f64 = (0..r)
                        .map(|c| self.prior_chol[r * n + c] * self.xi[i * n + c])
                        .sum();
                    self.xi[i * n + r] =
                        (self.states[i * n + r] - self.prior[r] - s) / self.prior_chol[r * n + r];
                }
            }
        } else {
            // The search region: per whitened coordinate j, how far the measurement can move the
            // mode, sqrt(d_j / (1 + d_j)) with d_j = Σ_r G_rj² (the share of the prior variance the
            // sample removes), times `search_scale`. At 1 kHz a sample moves the mode by a few
            // hundredths of the prior's σ; a population spread over the whole prior has its mean
            // scattered by σ/√N, more than the correction itself (measured on a 12-state linear
            // update: a GA error of 1.7× the Kalman correction; with the region, 0.6×).
            self.jacobian_into_g(true);
            let nz = self.zbuf.len();
            for j in 0..n {
                let d: f64 = (0..nz)
                    .filter(|r| meas.present[*r])
                    .map(|r| self.g[r * n + j].powi(2))
                    .sum();
                self.scale[j] = self.cfg.search_scale * (d / (1.0 + d)).sqrt();
            }
            // Generation 0, regenerated for this measurement: mirrored pairs around the prior mean
            // (so its mean is the prior's exactly).
            for i in 0..np {
                for j in 0..n {
                    self.xi[i * n + j] = if i % 2 == 1 {
                        -self.xi[(i - 1) * n + j]
                    } else {
                        self.scale[j] * self.rng.sample::<f64, _>(StandardNormal)
                    };
                }
            }
        }
        // And the prior mean itself as the last individual.
        self.xi[(np - 1) * n..].fill(0.0);
        self.evaluate(&meas);
        let mut child = std::mem::take(&mut self.child);
        for _ in 0..self.cfg.generations {
            // The ranking from scratch each time (a stable sort of the last one would make ties
            // depend on memory a snapshot does not keep).
            self.order.clear();
            self.order.extend(0..np);
            self.order.sort_by(|a, b| self.cost[*a].total_cmp(&self.cost[*b]));
            // The generation's spread per whitened coordinate sets that coordinate's mutation
            // (one pass over the individuals, contiguous: `scale` holds the sums, `mutation` the
            // sums of squares until they become the spread).
            self.scale.fill(0.0);
            self.mutation.fill(0.0);
            for ind in self.xi.chunks_exact(n) {
                for j in 0..n {
                    self.scale[j] += ind[j];
                    self.mutation[j] += ind[j] * ind[j];
                }
            }
            for j in 0..n {
                let mu = self.scale[j] / np as f64;
                let var = (self.mutation[j] / np as f64 - mu * mu).max(0.0);
                self.mutation[j] = self.cfg.mutation_scale * var.sqrt();
            }
            let elites = self.cfg.elites.min(np);
            for e in 0..elites {
                let i = self.order[e];
                self.next[e * n..(e + 1) * n].copy_from_slice(&self.xi[i * n..(i + 1) * n]);
            }
            for slot in elites..np {
                let (a, b) = (self.select(), self.select());
                let blend = self.rng.random::<f64>() < self.cfg.crossover;
                let alpha: f64 = self.rng.random();
                for (j, c) in child.iter_mut().enumerate() {
                    let (xa, xb) = (self.xi[a * n + j], self.xi[b * n + j]);
                    *c = if blend {
                        alpha * xa + (1.0 - alpha) * xb
                    } else {
                        xa
                    };
                    *c += self.mutation[j] * self.rng.sample::<f64, _>(StandardNormal);
                }
                self.next[slot * n..(slot + 1) * n].copy_from_slice(&child);
            }
            std::mem::swap(&mut self.xi, &mut self.next);
            self.evaluate(&meas);
        }
        // The estimate: the mean of the last generation, back in state space.
        child.fill(0.0);
        for i in 0..np {
            for j in 0..n {
                child[j] += self.xi[i * n + j] / np as f64;
            }
        }
        for r in 0..n {
            self.mean[r] = self.prior[r]
                + (0..=r)
                    .map(|c| self.prior_chol[r * n + c] * child[c])
                    .sum::<f64>();
        }
        self.child = child;
        // The stated covariance: P⁺ = L⁻ (I + GᵀG)⁻¹ L⁻ᵀ, the curvature of the cost at the estimate.
        self.jacobian_into_g(true);
        let nz = self.zbuf.len();
        for a in 0..n {
            for b in 0..=a {
                let mut s = if a == b { 1.0 } else { 0.0 };
                for r in (0..nz).filter(|r| meas.present[*r]) {
                    s += self.g[r * n + a] * self.g[r * n + b];
                }
                self.info[a * n + b] = s;
                self.info[b * n + a] = s;
            }
        }
        cholesky(n, &self.info, &mut self.info_chol);
        // W = L⁻ · C⁻ᵀ where C Cᵀ = I + GᵀG, so P⁺ = W Wᵀ. Solve row by row: W Cᵀ = L⁻, i.e. for each
        // row w of W, C w = (row of L⁻) — forward substitution; `states` is free work space now.
        for r in 0..n {
            for c in 0..n {
                let s: f64 = (0..c)
                    .map(|k| self.info_chol[c * n + k] * self.states[r * n + k])
                    .sum();
                self.states[r * n + c] = (self.prior_chol[r * n + c] - s) / self.info_chol[c * n + c];
            }
        }
        for a in 0..n {
            for b in 0..=a {
                let v: f64 = (0..n)
                    .map(|k| self.states[a * n + k] * self.states[b * n + k])
                    .sum();
                self.cov[a * n + b] = v;
                self.cov[b * n + a] = v;
            }
        }
        // The GA's own search error: the last generation's mean is a mean of N individuals whose
        // scatter is the generation's covariance D, so it is off the mode by about D/N (in the
        // whitened coordinates); stated as L⁻ D L⁻ᵀ / N on top of the curvature's P⁺. Without it the
        // filter would claim the precision of an exact mode while its selection noise, at 1 kHz
        // larger than a step's correction, accumulates unseen (measured: position NEES 20 per state).
        for j in 0..n {
            self.child[j] = 0.0;
        }
        for ind in self.xi.chunks_exact(n) {
            for j in 0..n {
                self.child[j] += ind[j] / np as f64;
            }
        }
        self.info.fill(0.0);
        for ind in self.xi.chunks_exact(n) {
            for a in 0..n {
                let da = ind[a] - self.child[a];
                for b in 0..=a {
                    self.info[a * n + b] += da * (ind[b] - self.child[b]);
                }
            }
        }
        let norm = (np * np) as f64;
        for a in 0..n {
            for b in 0..=a {
                let d = self.info[a * n + b] / norm;
                self.info[a * n + b] = d;
                self.info[b * n + a] = d;
            }
        }
        // states ← L⁻ D (row r: Σ_k L⁻_rk D_kc), then cov += states · L⁻ᵀ.
        for r in 0..n {
            for c in 0..n {
                self.states[r * n + c] = (0..=r)
                    .map(|k| self.prior_chol[r * n + k] * self.info[k * n + c])
                    .sum();
            }
        }
        for a in 0..n {
            for b in 0..=a {
                let v: f64 = (0..=b)
                    .map(|k| self.states[a * n + k] * self.prior_chol[b * n + k])
                    .sum();
                self.cov[a * n + b] += v;
                if a != b {
                    self.cov[b * n + a] += v;
                }
            }
        }
    }

    fn estimate(&self) -> &[f64] {
        &self.mean
    }

    fn spread(&self) -> Vec<f64> {
        let n = self.dim();
        (0..n).map(|i| self.cov[i * n + i].max(0.0).sqrt()).collect()
    }

    fn spread_into(&self, out: &mut [f64]) {
        let n = self.dim();
        for (i, o) in out.iter_mut().enumerate().take(n) {
            *o = self.cov[i * n + i].max(0.0).sqrt();
        }
    }

    fn health(&self) -> Option<crate::Health> {
        Some(self.health.health())
    }

    fn reset(&mut self, x0: &[f64], std0: &[f64]) {
        let n = x0.len();
        self.k = 0;
        self.mean.copy_from_slice(x0);
        self.cov.fill(0.0);
        for i in 0..n {
            self.cov[i * n + i] = std0[i] * std0[i];
        }
        self.inflation = 1.0;
        self.predicted = false;
        self.health = HealthMonitor::new(self.health_period());
    }

    fn snapshot(&self) -> Vec<u8> {
        let mut w = Writer::new("gf");
        w.u64(self.k);
        w.f64s(&self.mean);
        w.f64s(&self.cov);
        w.f64s(&self.prior);
        w.f64s(&self.prior_cov);
        w.f64s(&self.states);
        w.f64s(&[self.inflation]);
        w.u64(u64::from(self.predicted));
        self.health.save(&mut w);
        w.rng(&self.rng);
        self.model.save(&mut w);
        w.finish()
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = Reader::new(bytes, "gf")?;
        self.k = r.u64()?;
        r.f64s("mean", &mut self.mean)?;
        r.f64s("covariance", &mut self.cov)?;
        r.f64s("prior", &mut self.prior)?;
        r.f64s("prior covariance", &mut self.prior_cov)?;
        r.f64s("population", &mut self.states)?;
        let mut l = [0.0];
        r.f64s("inflation", &mut l)?;
        self.inflation = l[0];
        self.predicted = r.u64()? == 1;
        self.health.load(&mut r)?;
        self.rng = r.rng()?;
        self.model.load(&mut r)?;
        r.finish()
    }
}

impl<M: Model> GeneticFilter<M> {
    fn health_period(&self) -> f64 {
        self.health.period()
    }
}

/// For the tests: the dense matrices of a filter.
impl<M: Model> GeneticFilter<M> {
    /// The stated covariance as a matrix.
    pub fn covariance_matrix(&self) -> DMatrix<f64> {
        let n = self.mean.len();
        DMatrix::from_row_slice(n, n, &self.cov)
    }
    /// The estimate as a vector.
    pub fn mean_vector(&self) -> DVector<f64> {
        DVector::from_column_slice(&self.mean)
    }
}

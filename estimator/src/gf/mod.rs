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

mod estimate;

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

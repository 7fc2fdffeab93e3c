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
//!   the negative log-posterior |ξ|² + Σ((z − h(x))/r)². Generation 0 is drawn around the mode of
//!   that cost linearised at the prior ([`Seed::Linearised`], default: one Gauss–Newton step, the
//!   mode itself one individual) or around the prior mean ([`Seed::Prior`], issue 28's GF). With
//!   the linearised seed, a generation 0 in which no individual beats the mode ends the search
//!   there: the mode is the estimate (where h is linear, always: it is the exact mode, and the GA
//!   could only move off it at random). Otherwise tournament selection, blend crossover, Gaussian
//!   mutation scaled by the generation's own spread (so it refines as it converges) and elitism,
//!   until a generation lowers the best cost by less than [`GeneticConfig::tolerance`] or after
//!   `generations`; the estimate is the mean of the last generation;
//! - **the stated covariance** is the posterior's Laplace approximation,
//!   P⁺ = L⁻(I + GᵀG)⁻¹L⁻ᵀ with G = R^{-1/2}·∂h/∂x·L⁻ (the curvature of the cost the GA minimised;
//!   at the prior with the linearised seed, whose factorisation it reuses, at the estimate
//!   otherwise), plus the search error of the last generation's mean when the GA ran;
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
use rand_xoshiro::Xoshiro256PlusPlus;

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

/// Where generation 0 of the GA is drawn at each measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seed {
    /// Around the mode of the cost linearised at the prior (one Gauss–Newton step from m⁻, with the
    /// G and the factorisation the stated covariance needs anyway), from that linearisation's
    /// Laplace posterior scaled by [`GeneticConfig::posterior_scale`], the mode itself one of the
    /// individuals. The GA then searches where the posterior is, not where the prior was: seeded
    /// at the prior (issue 28's GF), the last generation's mean still lagged the mode after
    /// 8 generations of 80 (its bias grew to a NEES of 695 at 4 generations of 40), and the GA
    /// cost 220 µs an update. Where h is linear the seed is the mode and the GA stops at its first
    /// generation; where it is not, the GA corrects the linearisation with the true cost.
    Linearised,
    /// Around the prior mean, over the region the measurement can move the mode
    /// ([`GeneticConfig::search_scale`]): issue 28's GF.
    Prior,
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
    /// Where generation 0 is drawn (with [`Regeneration::Symmetric`]; the literal reading's is the
    /// propagated draws).
    pub seed: Seed,
    /// With [`Seed::Prior`]: the search region of generation 0, in units of how far the
    /// measurement can move the mode per whitened coordinate.
    pub search_scale: f64,
    /// With [`Seed::Linearised`]: the spread of generation 0 around the linearised mode, in units
    /// of that linearisation's posterior σ.
    pub posterior_scale: f64,
    /// The GA stops after a generation that lowered the best cost by less than this (a cost is a
    /// χ²: 1e-3 is a move of 0.03 posterior σ); 0 runs every generation.
    pub tolerance: f64,
    /// Largest inflation factor of Q (ours: 3e3; at a 5 % mass error 3e2 held altitude to 2.7 cm,
    /// 3e3 to 2.3 cm, 1e6 lost it: the GA's search noise grows with the prior it searches).
    pub max_inflation: f64,
    /// Gain of the inflation's integrator per step (on log λ, per unit of excess NIS).
    pub inflation_gain: f64,
}

impl Default for GeneticConfig {
    fn default() -> Self {
        Self {
            population: 16,
            generations: 8,
            crossover: 0.9,
            mutation_scale: 0.3,
            elites: 2,
            tournament: 3,
            regeneration: Regeneration::Symmetric,
            seed: Seed::Linearised,
            search_scale: 3.0,
            posterior_scale: 1.0,
            tolerance: 1e-3,
            max_inflation: 3e3,
            inflation_gain: 2e-3,
        }
    }
}

impl GeneticConfig {
    /// Issue 28's GF: generation 0 around the prior mean, 80 individuals, every one of the 8
    /// generations run (the paper's i_max). 220 µs an update where the default takes 15.
    pub fn prior_seeded() -> Self {
        Self {
            population: 80,
            seed: Seed::Prior,
            tolerance: 0.0,
            ..Self::default()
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
            let (done, rest) = l.split_at_mut(i * n);
            let li = &mut rest[..n];
            let lj = if j == i { &li[..j] } else { &done[j * n..j * n + j] };
            let s = a[i * n + j] - li[..j].iter().zip(lj).map(|(x, y)| x * y).sum::<f64>();
            if i == j {
                let floor = 1e-18 * a[i * n + i].abs().max(1e-30);
                li[i] = s.max(floor).sqrt();
            } else {
                li[j] = s / done[j * n + j];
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
    /// Cholesky factors (row-major lower), and the prior's transposed (its columns contiguous, so
    /// that x = m⁻ + L⁻ξ is a sum of axpys the compiler vectorises).
    chol: Vec<f64>,
    prior_chol: Vec<f64>,
    prior_chol_t: Vec<f64>,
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
    /// The measurement being fused, absent components zero, and the misfit's weight per component
    /// (1/r² where present, 0 where not): a misfit without a branch per component.
    zmeas: Vec<f64>,
    weight: Vec<f64>,
    /// The measurement Jacobian H = ∂h/∂x (nz × n) at the prior (or, to state the covariance of
    /// [`Seed::Prior`], at the estimate), its whitened G = R^{-1/2}·H·L⁻, and the posterior's
    /// information matrix I + GᵀG.
    hjac: Vec<f64>,
    g: Vec<f64>,
    /// The search region and the mutation per whitened coordinate.
    scale: Vec<f64>,
    /// The mode of the cost linearised at the prior, whitened ([`Seed::Linearised`]).
    seed_xi: Vec<f64>,
    mutation: Vec<f64>,
    info: Vec<f64>,
    info_chol: Vec<f64>,
    inflation: f64,
    health: HealthMonitor,
    rng: ChaCha8Rng,
    /// The GA's draws within one update, seeded from `rng` at its start (so a snapshot between
    /// updates need not hold it). Why not `rng` itself: an update draws about ten thousand numbers
    /// and ChaCha8 cost a quarter of the update (measured); xoshiro256++ passes the same
    /// statistical batteries at a fraction of the cost, and a stream of a thousandth of a second
    /// needs no cryptographic strength.
    ga: Xoshiro256PlusPlus,
    /// Whether a prediction waits for its measurement (the prior is set).
    predicted: bool,
}

impl<M: Model + Send> GeneticFilter<M> {
    /// A filter at x0 with standard deviation std0 (stepped at period `h` for the health window),
    /// every draw from `seed`.
    pub fn new(model: M, cfg: GeneticConfig, x0: &[f64], std0: &[f64], h: f64, seed: u64) -> Self {
        let n = x0.len();
        let nz = model.meas_dim();
        let min = if cfg.regeneration == Regeneration::Symmetric && cfg.seed == Seed::Prior {
            2 * n + 1
        } else {
            3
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
            prior_chol_t: vec![0.0; n * n],
            states: vec![0.0; np.max(2 * n) * n],
            xi: vec![0.0; np * n],
            next: vec![0.0; np * n],
            cost: vec![0.0; np],
            order: (0..np).collect(),
            child: vec![0.0; n],
            xbuf: vec![0.0; n],
            zbuf: vec![0.0; nz],
            zplus: vec![0.0; nz],
            zmeas: vec![0.0; nz],
            weight: vec![0.0; nz],
            hjac: vec![0.0; nz * n],
            g: vec![0.0; nz * n],
            scale: vec![0.0; n],
            seed_xi: vec![0.0; n],
            mutation: vec![0.0; n],
            info: vec![0.0; n * n],
            info_chol: vec![0.0; n * n],
            inflation: 1.0,
            health: HealthMonitor::new(h),
            rng: ChaCha8Rng::seed_from_u64(seed),
            ga: Xoshiro256PlusPlus::seed_from_u64(seed),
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

    /// x = m⁻ + L⁻ξ into `x` (`lt` = L⁻ᵀ row-major: row c is column c of L⁻).
    fn to_state(prior: &[f64], lt: &[f64], xi: &[f64], x: &mut [f64]) {
        let n = prior.len();
        x.copy_from_slice(prior);
        for (c, (v, col)) in xi.iter().zip(lt.chunks_exact(n)).enumerate() {
            for (xr, l) in x[c..].iter_mut().zip(&col[c..]) {
                *xr += l * v;
            }
        }
    }

    /// The cost of the whitened individual `xi` (|ξ|² + measurement misfit), its state in `xbuf`.
    #[allow(clippy::too_many_arguments)]
    fn cost_of(
        model: &M,
        prior: &[f64],
        lt: &[f64],
        xi: &[f64],
        zmeas: &[f64],
        weight: &[f64],
        xbuf: &mut [f64],
        zbuf: &mut [f64],
    ) -> f64 {
        Self::to_state(prior, lt, xi, xbuf);
        model.measure(xbuf, zbuf);
        let misfit: f64 = zbuf
            .iter()
            .zip(zmeas)
            .zip(weight)
            .map(|((h, z), w)| w * (z - h) * (z - h))
            .sum();
        xi.iter().map(|v| v * v).sum::<f64>() + misfit
    }

    /// The measurement and its weights for the misfit (an absent component weighs nothing, and
    /// its value, possibly stale or NaN, is never read).
    fn set_measurement(&mut self, meas: &Meas<'_>) {
        let rs = self.model.r_std();
        for i in 0..self.zmeas.len() {
            let present = meas.present[i];
            self.zmeas[i] = if present { meas.z[i] } else { 0.0 };
            self.weight[i] = if present { 1.0 / (rs[i] * rs[i]) } else { 0.0 };
        }
    }

    /// The costs of every individual of the generation in `xi`.
    fn evaluate(&mut self) {
        let n = self.dim();
        for (c, xi) in self.cost.iter_mut().zip(self.xi.chunks_exact(n)) {
            *c = Self::cost_of(
                &self.model,
                &self.prior,
                &self.prior_chol_t,
                xi,
                &self.zmeas,
                &self.weight,
                &mut self.xbuf,
                &mut self.zbuf,
            );
        }
    }

    fn select(&mut self) -> usize {
        let np = self.cfg.population;
        let mut best = self.ga.random_range(0..np);
        for _ in 1..self.cfg.tournament {
            let c = self.ga.random_range(0..np);
            if self.cost[c] < self.cost[best] {
                best = c;
            }
        }
        best
    }

    /// The innovations of the prior, normalised, into the health monitor and the inflation; H at
    /// the prior left in `hjac` for generation 0.
    fn watch_innovations(&mut self, meas: &Meas<'_>) {
        let n = self.dim();
        self.jacobian(false);
        self.model.measure(&self.prior, &mut self.zbuf);
        // Innovation variance per component: (H P⁻ Hᵀ)_ii + r_i².
        let rs = self.model.r_std();
        for i in (0..self.zbuf.len()).filter(|i| meas.present[*i]) {
            let h = &self.hjac[i * n..(i + 1) * n];
            let mut s = 0.0;
            for (a, ha) in h.iter().enumerate() {
                let row = &self.prior_cov[a * n..(a + 1) * n];
                s += ha * row.iter().zip(h).map(|(p, hb)| p * hb).sum::<f64>();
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

    /// H = ∂h/∂x by central differences at `prior` (at_mean: false) or at `mean`, into `hjac`.
    fn jacobian(&mut self, at_mean: bool) {
        let n = self.dim();
        let nz = self.zbuf.len();
        let at = if at_mean { &self.mean } else { &self.prior };
        self.xbuf.copy_from_slice(at);
        for c in 0..n {
            let d = 1e-6 * at[c].abs().max(1.0);
            self.xbuf[c] = at[c] + d;
            self.model.measure(&self.xbuf, &mut self.zplus);
            self.xbuf[c] = at[c] - d;
            self.model.measure(&self.xbuf, &mut self.zbuf);
            self.xbuf[c] = at[c];
            for r in 0..nz {
                self.hjac[r * n + c] = (self.zplus[r] - self.zbuf[r]) / (2.0 * d);
            }
        }
    }

    /// G = R^{-1/2}·H·L⁻ from `hjac` into `g`: row r of G is Σ_k H_rk·(row k of L⁻) / r_r (the
    /// rows of L⁻ contiguous, zero past the diagonal).
    fn whiten(&mut self) {
        let n = self.dim();
        let rs = self.model.r_std();
        for (r, (grow, hrow)) in self
            .g
            .chunks_exact_mut(n)
            .zip(self.hjac.chunks_exact(n))
            .enumerate()
        {
            grow.fill(0.0);
            for (k, hk) in hrow.iter().enumerate() {
                if *hk == 0.0 {
                    continue;
                }
                let lrow = &self.prior_chol[k * n..k * n + k + 1];
                for (gc, l) in grow.iter_mut().zip(lrow) {
                    *gc += hk * l;
                }
            }
            for gc in grow.iter_mut() {
                *gc /= rs[r];
            }
        }
    }

    /// I + GᵀG over the present components into `info`, and its Cholesky factor C into
    /// `info_chol`.
    fn information(&mut self, meas: &Meas<'_>) {
        let n = self.dim();
        self.info.fill(0.0);
        for a in 0..n {
            self.info[a * n + a] = 1.0;
        }
        for (grow, _) in self.g.chunks_exact(n).zip(meas.present).filter(|(_, p)| **p) {
            for a in 0..n {
                let ga = grow[a];
                if ga == 0.0 {
                    continue;
                }
                for (i, gb) in self.info[a * n..a * n + a + 1].iter_mut().zip(grow) {
                    *i += ga * gb;
                }
            }
        }
        for a in 0..n {
            for b in 0..a {
                self.info[b * n + a] = self.info[a * n + b];
            }
        }
        cholesky(n, &self.info, &mut self.info_chol);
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

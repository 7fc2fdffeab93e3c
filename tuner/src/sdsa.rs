//! The Stochastic Dual Simplex Algorithm (paper eqs. 30–35, Algorithm 1, Table 1).
//!
//! Readings of the paper (it leaves most of the algorithm open):
//!
//! - **Two simplexes** of n + 1 vertices each, drawn uniformly inside the bounds around the start point
//!   (or the whole box when there is none).
//! - **Coefficients drawn every iteration**, for each simplex: α ~ U(0, α_max], γ ~ U(1, γ_max],
//!   β ~ U(0, β_max] (Table 1: 9.7323, 9.9185, 0.4679).
//! - **Operators** (eqs. 30–32) as in Nelder–Mead: reflect the worst vertex x_h through the centroid x̄0
//!   of the others; expand if the reflection beats the best vertex; accept the reflection if it beats
//!   the second worst; otherwise contract towards x̄0 and accept the contraction if it beats x_h.
//! - **The stochastic move** (eqs. 33–35), every iteration, after the operators (Algorithm 1's
//!   "x_h ← x*_h; update simplexes"): each simplex's worst vertex is challenged by a normal draw around
//!   the *joint* centroid (eq. 34 read as the mean, not the sum, of the simplex centroids, since a sum
//!   moves with the number of simplexes) with the per-coordinate spread of all vertices of both
//!   simplexes (eq. 35's Σ, read as diagonal) divided by √n (so the draw's length does not grow with
//!   the dimension), scaled by a ~ U(0, a_max] (a_max = 10.5907). It replaces the worst vertex only if
//!   it is better, so it explores and re-inflates collapsed simplexes without undoing progress. Used
//!   only as a fallback when contraction fails, it left SDSA far slower than Nelder–Mead (the 4-D
//!   sphere: 1e-2 after 20 000 evaluations instead of 1e-6 after about 550).
//! - **Two deviations from Algorithm 1, measured** (`pida bench tuners`, 20 seeds, 20 000
//!   evaluations, success = f < 1e-6): its inner `while` loop ("the algorithm carries out the
//!   reflection operation with the new worst point again") is collapsed to **one operator pass per
//!   iteration**, and the stochastic move's joint centroid is **the one that pass reflected through**
//!   (taken before the operators moved a vertex). The literal reading is [`InnerLoop::Literal`]
//!   (`pida tune --sdsa-inner literal`): passes repeat while they improve (at most n + 1) and the
//!   centroid is recomputed after them. One pass is the default because it was better on all but
//!   one row: sphere 4-D solved 100 % in a median 597 evaluations vs 1 201; sphere 20-D 100 % vs 0 %
//!   (best 6e-3); Rosenbrock 4-D 90 % vs 60 %; Ackley 4-D 50 % vs 40 %; only Rastrigin 4-D favoured
//!   the literal loop (15 % vs 5 %).
//! - **Shrink**: when the contraction fails, the simplex shrinks half way towards its best vertex, as
//!   in Nelder–Mead.
//! - **Bounds** by projection onto the box: no point outside the bounds is ever evaluated.
//! - **Stopping**: an iteration limit (i_max = 979 by default), an evaluation limit, a target value.
//! - **Parallelism and determinism**: each stage of an iteration (reflections, then expansions or
//!   contractions, then shrinks, then stochastic moves) evaluates both simplexes' candidates as one
//!   batch; every
//!   candidate gets an id from a counter in a fixed order, the objective is given (run seed, id), and
//!   every random draw of the algorithm comes from one seeded RNG on the calling thread, so the result is
//!   bit-identical whatever the number of threads.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A function to minimise on a box. `seed` identifies the evaluation (an episode's noise); a
/// deterministic function ignores it.
pub trait Objective: Sync {
    /// Number of variables.
    fn dim(&self) -> usize;
    /// Lower and upper bound of each variable.
    fn bounds(&self) -> (Vec<f64>, Vec<f64>);
    /// The value at `x` (inside the bounds). Must be finite; return a large penalty instead of NaN.
    fn eval(&self, x: &[f64], seed: u64) -> f64;
    /// The values of a batch of (point, seed) jobs, in order. The default runs [`Objective::eval`] on
    /// the rayon pool; an objective may spread the batch elsewhere (other processes, machines), as
    /// long as each value is `eval(x, seed)`: SDSA's result then does not depend on who computed it.
    fn eval_batch(&self, jobs: &[(&[f64], u64)]) -> Vec<f64> {
        jobs.par_iter().map(|(x, seed)| self.eval(x, *seed)).collect()
    }
}

/// SDSA settings (Table 1 by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SdsaConfig {
    /// a_max: scale of the stochastic move.
    pub a_max: f64,
    /// α_max: reflection coefficient bound.
    pub alpha_max: f64,
    /// γ_max: expansion coefficient bound.
    pub gamma_max: f64,
    /// β_max: contraction coefficient bound.
    pub beta_max: f64,
    /// i_max: iterations.
    pub max_iterations: usize,
    /// Evaluation budget (stops early when reached).
    pub max_evaluations: usize,
    /// Stop when the best value is at or below this.
    pub target: Option<f64>,
    /// Initial simplex size as a fraction of each bound's width, around the start point.
    pub initial_size: f64,
    /// Algorithm 1's inner while-loop: one operator pass per iteration (ours, the default) or the
    /// literal loop. Absent in checkpoints written before it existed: the default.
    #[serde(default)]
    pub inner: InnerLoop,
}

/// How many operator passes (reflection, expansion, contraction) an iteration makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InnerLoop {
    /// One pass on each simplex's worst vertex, then the stochastic move, whose joint centroid is
    /// the one the pass reflected through (taken before the operators moved a vertex).
    #[default]
    Single,
    /// Algorithm 1 read literally: "while the reflection output is at least better than the
    /// worst, the algorithm carries out the reflection operation with the new worst point again",
    /// each pass with the centroid of the simplex as it now is, at most n + 1 passes (then every
    /// vertex may have been renewed; the paper's loop has no bound); the stochastic move uses the
    /// joint centroid after the operators.
    Literal,
}

impl std::str::FromStr for InnerLoop {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "single" => Ok(Self::Single),
            "literal" => Ok(Self::Literal),
            other => Err(format!("`{other}`: single or literal")),
        }
    }
}

impl InnerLoop {
    /// `single` or `literal`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Single => "single",
            Self::Literal => "literal",
        }
    }
}

impl Default for SdsaConfig {
    fn default() -> Self {
        Self {
            a_max: 10.5907,
            alpha_max: 9.7323,
            gamma_max: 9.9185,
            beta_max: 0.4679,
            max_iterations: 979,
            max_evaluations: usize::MAX,
            target: None,
            initial_size: 0.2,
            inner: InnerLoop::Single,
        }
    }
}

/// The whole optimiser state: what a checkpoint stores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sdsa {
    cfg: SdsaConfig,
    seed: u64,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Two simplexes, each a list of (vertex, value).
    simplexes: Vec<Vec<(Vec<f64>, f64)>>,
    rng: ChaCha8Rng,
    /// Evaluations so far (also the next candidate id).
    pub evaluations: u64,
    /// Iterations so far.
    pub iteration: usize,
    /// Best value after each iteration.
    pub history_iteration: Vec<f64>,
    /// Best value after each evaluation.
    pub history_evaluation: Vec<f64>,
    best: (Vec<f64>, f64),
}

fn project(x: &mut [f64], lo: &[f64], hi: &[f64]) {
    for ((v, l), h) in x.iter_mut().zip(lo).zip(hi) {
        *v = v.clamp(*l, *h);
    }
}

impl Sdsa {
    /// Sets up both simplexes around `start` (or anywhere in the box) and evaluates them.
    pub fn new(obj: &dyn Objective, cfg: SdsaConfig, start: Option<&[f64]>, seed: u64) -> Self {
        let (lo, hi) = obj.bounds();
        let n = obj.dim();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut simplexes = Vec::new();
        let mut s = Self {
            cfg,
            seed,
            lo: lo.clone(),
            hi: hi.clone(),
            simplexes: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(0),
            evaluations: 0,
            iteration: 0,
            history_iteration: Vec::new(),
            history_evaluation: Vec::new(),
            best: (vec![0.0; n], f64::INFINITY),
        };
        let mut points = Vec::new();
        for _ in 0..2 {
            for v in 0..=n {
                let mut x: Vec<f64> = match start {
                    Some(x0) if v == 0 && simplexes.is_empty() && points.is_empty() => x0.to_vec(),
                    Some(x0) => (0..n)
                        .map(|j| {
                            x0[j] + cfg.initial_size * (hi[j] - lo[j]) * (rng.random::<f64>() - 0.5) * 2.0
                        })
                        .collect(),
                    None => (0..n)
                        .map(|j| lo[j] + (hi[j] - lo[j]) * rng.random::<f64>())
                        .collect(),
                };
                project(&mut x, &lo, &hi);
                points.push(x);
            }
            simplexes.push(Vec::new());
        }
        let values = s.evaluate(obj, &points);
        let mut it = points.into_iter().zip(values);
        for simplex in simplexes.iter_mut() {
            for _ in 0..=n {
                if let Some(p) = it.next() {
                    simplex.push(p);
                }
            }
        }
        s.simplexes = simplexes;
        s.rng = rng;
        s
    }

    /// Evaluates a batch in parallel; ids (and so seeds) follow the batch order.
    fn evaluate(&mut self, obj: &dyn Objective, points: &[Vec<f64>]) -> Vec<f64> {
        let base = self.evaluations;
        let seed = self.seed;
        let jobs: Vec<(&[f64], u64)> = points
            .iter()
            .enumerate()
            .map(|(i, x)| {
                (
                    x.as_slice(),
                    seed ^ (base + i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                )
            })
            .collect();
        let values: Vec<f64> = obj
            .eval_batch(&jobs)
            .into_iter()
            .map(|v| if v.is_finite() { v } else { f64::MAX })
            .collect();
        for (x, v) in points.iter().zip(&values) {
            self.evaluations += 1;
            if *v < self.best.1 {
                self.best = (x.clone(), *v);
            }
            self.history_evaluation.push(self.best.1);
        }
        values
    }

    /// Changes the iteration limit (a resumed run may be given more iterations than it started with).
    pub fn set_max_iterations(&mut self, n: usize) {
        self.cfg.max_iterations = n;
    }

    /// The best point and value so far.
    pub fn best(&self) -> (&[f64], f64) {
        (&self.best.0, self.best.1)
    }

    /// True when a stopping rule holds.
    pub fn done(&self) -> bool {
        self.iteration >= self.cfg.max_iterations
            || self.evaluations as usize >= self.cfg.max_evaluations
            || self.cfg.target.is_some_and(|t| self.best.1 <= t)
    }

    /// The centroid of the n best vertices of a sorted simplex.
    fn centroid(s: &[(Vec<f64>, f64)], n: usize) -> Vec<f64> {
        let mut c = vec![0.0; n];
        for (x, _) in &s[..n] {
            for j in 0..n {
                c[j] += x[j] / n as f64;
            }
        }
        c
    }

    /// One operator pass (reflection, then expansion or contraction) on the simplexes in `active`,
    /// sorted first. Returns, for each active simplex in order, whether its worst vertex was
    /// replaced, and the centroids the pass reflected through.
    fn operators(&mut self, obj: &dyn Objective, active: &[usize]) -> (Vec<bool>, Vec<Vec<f64>>) {
        let n = self.lo.len();
        for &k in active {
            self.simplexes[k].sort_by(|a, b| a.1.total_cmp(&b.1));
        }
        let cents: Vec<Vec<f64>> = active
            .iter()
            .map(|&k| Self::centroid(&self.simplexes[k], n))
            .collect();
        let coeffs: Vec<(f64, f64, f64)> = active
            .iter()
            .map(|_| {
                let alpha = self.cfg.alpha_max * (1.0 - self.rng.random::<f64>());
                let gamma = 1.0 + (self.cfg.gamma_max - 1.0) * (1.0 - self.rng.random::<f64>());
                let beta = self.cfg.beta_max * (1.0 - self.rng.random::<f64>());
                (alpha, gamma, beta)
            })
            .collect();
        // Stage 1: reflections.
        let refl: Vec<Vec<f64>> = active
            .iter()
            .zip(&cents)
            .zip(&coeffs)
            .map(|((&k, c), (alpha, _, _))| {
                let xh = &self.simplexes[k][n].0;
                let mut x: Vec<f64> = (0..n).map(|j| (1.0 + alpha) * c[j] - alpha * xh[j]).collect();
                project(&mut x, &self.lo, &self.hi);
                x
            })
            .collect();
        let f_refl = self.evaluate(obj, &refl);
        // Stage 2: expansion or contraction where the reflection asks for it.
        enum Next {
            Accept,
            Expand(Vec<f64>),
            Contract(Vec<f64>),
        }
        let plans: Vec<Next> = (0..active.len())
            .map(|i| {
                let s = &self.simplexes[active[i]];
                let (c, (_, gamma, beta)) = (&cents[i], coeffs[i]);
                if f_refl[i] < s[0].1 {
                    let mut x: Vec<f64> = (0..n)
                        .map(|j| gamma * refl[i][j] + (1.0 - gamma) * c[j])
                        .collect();
                    project(&mut x, &self.lo, &self.hi);
                    Next::Expand(x)
                } else if f_refl[i] < s[n - 1].1 {
                    Next::Accept
                } else {
                    let xh = &s[n].0;
                    let mut x: Vec<f64> = (0..n).map(|j| beta * xh[j] + (1.0 - beta) * c[j]).collect();
                    project(&mut x, &self.lo, &self.hi);
                    Next::Contract(x)
                }
            })
            .collect();
        let second: Vec<Vec<f64>> = plans
            .iter()
            .filter_map(|p| match p {
                Next::Expand(x) | Next::Contract(x) => Some(x.clone()),
                Next::Accept => None,
            })
            .collect();
        let f_second = self.evaluate(obj, &second);
        let mut it = f_second.into_iter();
        let mut replaced = Vec::with_capacity(active.len());
        for (i, plan) in plans.into_iter().enumerate() {
            let s = &mut self.simplexes[active[i]];
            match plan {
                Next::Accept => {
                    s[n] = (refl[i].clone(), f_refl[i]);
                    replaced.push(true);
                }
                Next::Expand(x) => {
                    let fe = it.next().unwrap_or(f64::MAX);
                    s[n] = if fe < f_refl[i] {
                        (x, fe)
                    } else {
                        (refl[i].clone(), f_refl[i])
                    };
                    replaced.push(true);
                }
                Next::Contract(x) => {
                    let fc = it.next().unwrap_or(f64::MAX);
                    if fc < s[n].1 {
                        s[n] = (x, fc);
                        replaced.push(true);
                    } else {
                        replaced.push(false);
                    }
                }
            }
        }
        (replaced, cents)
    }

    /// One iteration of both simplexes.
    pub fn step(&mut self, obj: &dyn Objective) {
        let n = self.lo.len();
        let all: Vec<usize> = (0..self.simplexes.len()).collect();
        let (replaced, first_cents) = self.operators(obj, &all);
        let mut failed: Vec<usize> = all.iter().copied().filter(|&k| !replaced[k]).collect();
        if self.cfg.inner == InnerLoop::Literal {
            // Reflect the new worst point again while the operators keep improving it.
            let mut active: Vec<usize> = all.iter().copied().filter(|&k| replaced[k]).collect();
            for _ in 1..=n {
                if active.is_empty() {
                    break;
                }
                let (again, _) = self.operators(obj, &active);
                active = active
                    .into_iter()
                    .zip(again)
                    .filter_map(|(k, ok)| ok.then_some(k))
                    .collect();
            }
            // A simplex whose later pass failed is not shrunk: its earlier passes improved it.
            failed.clear();
            failed.extend(all.iter().copied().filter(|&k| !replaced[k]));
        }
        // Nelder–Mead's last resort where the operators failed: shrink half way towards the best vertex.
        if !failed.is_empty() {
            let mut pts = Vec::new();
            for &k in &failed {
                let best = self.simplexes[k][0].0.clone();
                for v in 1..=n {
                    pts.push(
                        (0..n)
                            .map(|j| best[j] + 0.5 * (self.simplexes[k][v].0[j] - best[j]))
                            .collect::<Vec<f64>>(),
                    );
                }
            }
            let f = self.evaluate(obj, &pts);
            let mut it = pts.into_iter().zip(f);
            for &k in &failed {
                for v in 1..=n {
                    if let Some(p) = it.next() {
                        self.simplexes[k][v] = p;
                    }
                }
            }
        }
        // The stochastic move (eqs. 33-35), every iteration (Algorithm 1's "x_h <- x*_h"): each simplex's
        // worst vertex is challenged by a normal draw around the joint centroid.
        for s in self.simplexes.iter_mut() {
            s.sort_by(|a, b| a.1.total_cmp(&b.1));
        }
        let cents = match self.cfg.inner {
            InnerLoop::Single => first_cents,
            InnerLoop::Literal => self.simplexes.iter().map(|s| Self::centroid(s, n)).collect(),
        };
        let joint: Vec<f64> = (0..n)
            .map(|j| cents.iter().map(|c| c[j]).sum::<f64>() / cents.len() as f64)
            .collect();
        let all: Vec<&Vec<f64>> = self
            .simplexes
            .iter()
            .flat_map(|s| s.iter().map(|(x, _)| x))
            .collect();
        let sigma: Vec<f64> = (0..n)
            .map(|j| {
                let m = all.iter().map(|x| x[j]).sum::<f64>() / all.len() as f64;
                (all.iter().map(|x| (x[j] - m).powi(2)).sum::<f64>() / all.len() as f64).sqrt()
            })
            .collect();
        let moves: Vec<Vec<f64>> = (0..self.simplexes.len())
            .map(|_| {
                let a = self.cfg.a_max * (1.0 - self.rng.random::<f64>());
                let mut x: Vec<f64> = (0..n)
                    .map(|j| {
                        let g: f64 = self.rng.sample(StandardNormal);
                        joint[j] + a * sigma[j] * g / (n as f64).sqrt()
                    })
                    .collect();
                project(&mut x, &self.lo, &self.hi);
                x
            })
            .collect();
        let f_moves = self.evaluate(obj, &moves);
        for (k, (x, f)) in moves.into_iter().zip(f_moves).enumerate() {
            if f < self.simplexes[k][n].1 {
                self.simplexes[k][n] = (x, f);
            }
        }
        self.iteration += 1;
        self.history_iteration.push(self.best.1);
    }

    /// Runs until a stopping rule holds, calling `progress` after every iteration; `stop` is polled
    /// too (Ctrl-C), and a stopped run can be resumed from `self`.
    pub fn run(&mut self, obj: &dyn Objective, mut progress: impl FnMut(&Sdsa), stop: impl Fn() -> bool) {
        while !self.done() && !stop() {
            self.step(obj);
            progress(self);
        }
    }
}

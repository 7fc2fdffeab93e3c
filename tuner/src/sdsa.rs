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

    /// One iteration of both simplexes.
    pub fn step(&mut self, obj: &dyn Objective) {
        let n = self.lo.len();
        for s in self.simplexes.iter_mut() {
            s.sort_by(|a, b| a.1.total_cmp(&b.1));
        }
        let centroid = |s: &[(Vec<f64>, f64)]| -> Vec<f64> {
            let mut c = vec![0.0; n];
            for (x, _) in &s[..n] {
                for j in 0..n {
                    c[j] += x[j] / n as f64;
                }
            }
            c
        };
        let cents: Vec<Vec<f64>> = self.simplexes.iter().map(|s| centroid(s)).collect();
        let coeffs: Vec<(f64, f64, f64)> = (0..self.simplexes.len())
            .map(|_| {
                let alpha = self.cfg.alpha_max * (1.0 - self.rng.random::<f64>());
                let gamma = 1.0 + (self.cfg.gamma_max - 1.0) * (1.0 - self.rng.random::<f64>());
                let beta = self.cfg.beta_max * (1.0 - self.rng.random::<f64>());
                (alpha, gamma, beta)
            })
            .collect();
        // Stage 1: reflections.
        let refl: Vec<Vec<f64>> = self
            .simplexes
            .iter()
            .zip(&cents)
            .zip(&coeffs)
            .map(|((s, c), (alpha, _, _))| {
                let xh = &s[n].0;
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
        let plans: Vec<Next> = (0..self.simplexes.len())
            .map(|k| {
                let s = &self.simplexes[k];
                let (c, (_, gamma, beta)) = (&cents[k], coeffs[k]);
                if f_refl[k] < s[0].1 {
                    let mut x: Vec<f64> = (0..n)
                        .map(|j| gamma * refl[k][j] + (1.0 - gamma) * c[j])
                        .collect();
                    project(&mut x, &self.lo, &self.hi);
                    Next::Expand(x)
                } else if f_refl[k] < s[n - 1].1 {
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
        let mut failed = Vec::new();
        for (k, plan) in plans.into_iter().enumerate() {
            let s = &mut self.simplexes[k];
            match plan {
                Next::Accept => s[n] = (refl[k].clone(), f_refl[k]),
                Next::Expand(x) => {
                    let fe = it.next().unwrap_or(f64::MAX);
                    s[n] = if fe < f_refl[k] {
                        (x, fe)
                    } else {
                        (refl[k].clone(), f_refl[k])
                    };
                }
                Next::Contract(x) => {
                    let fc = it.next().unwrap_or(f64::MAX);
                    if fc < s[n].1 {
                        s[n] = (x, fc);
                    } else {
                        failed.push(k);
                    }
                }
            }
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

//! The optimisers SDSA is compared with, on the same box and the same evaluation budget: Nelder–Mead
//! (argmin's), CMA-ES (the `cmaes` crate) and uniform random search. Points outside the box are
//! projected onto it before evaluation, as SDSA does.

use std::sync::Mutex;

use argmin::core::{CostFunction, Error, Executor};
use argmin::solver::neldermead::NelderMead;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::sdsa::{Objective, Sdsa, SdsaConfig};

/// Which optimiser.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Optimiser {
    /// Ours, one operator pass per iteration (the default).
    Sdsa,
    /// Ours with Algorithm 1's inner loop read literally (`InnerLoop::Literal`).
    SdsaLiteral,
    /// argmin's Nelder–Mead.
    NelderMead,
    /// CMA-ES.
    CmaEs,
    /// Uniform random search.
    Random,
}

impl Optimiser {
    /// All of them.
    pub const ALL: [Optimiser; 5] = [
        Self::Sdsa,
        Self::SdsaLiteral,
        Self::NelderMead,
        Self::CmaEs,
        Self::Random,
    ];
    /// Name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Sdsa => "sdsa",
            Self::SdsaLiteral => "sdsa-literal",
            Self::NelderMead => "nelder-mead",
            Self::CmaEs => "cma-es",
            Self::Random => "random",
        }
    }
}

/// What a run achieved within its budget.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Best value within the budget.
    pub best: f64,
    /// Evaluations until the best value first fell below the target, if it did.
    pub evaluations_to_target: Option<u64>,
}

/// Counts evaluations, projects onto the box, and remembers the best within the budget.
struct Tracker<'a> {
    obj: &'a dyn Objective,
    lo: Vec<f64>,
    hi: Vec<f64>,
    budget: u64,
    target: f64,
    state: Mutex<(u64, f64, Option<u64>)>,
}

impl Tracker<'_> {
    fn eval(&self, x: &[f64]) -> f64 {
        let p: Vec<f64> = x
            .iter()
            .zip(&self.lo)
            .zip(&self.hi)
            .map(|((v, l), h)| v.clamp(*l, *h))
            .collect();
        let f = self.obj.eval(&p, 0);
        if let Ok(mut s) = self.state.lock()
            && s.0 < self.budget
        {
            s.0 += 1;
            if f < s.1 {
                s.1 = f;
            }
            if s.2.is_none() && f <= self.target {
                s.2 = Some(s.0);
            }
        }
        f
    }
    fn outcome(&self) -> Outcome {
        let s = self.state.lock().map(|s| *s).unwrap_or((0, f64::INFINITY, None));
        Outcome {
            best: s.1,
            evaluations_to_target: s.2,
        }
    }
}

struct ArgminProblem<'a>(&'a Tracker<'a>);

impl CostFunction for ArgminProblem<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Self::Param) -> Result<f64, Error> {
        Ok(self.0.eval(p))
    }
}

/// Runs `opt` on `obj` with `budget` evaluations from a random start drawn from `seed`.
pub fn run(opt: Optimiser, obj: &dyn Objective, budget: u64, target: f64, seed: u64) -> Outcome {
    let (lo, hi) = obj.bounds();
    let n = obj.dim();
    let t = Tracker {
        obj,
        lo: lo.clone(),
        hi: hi.clone(),
        budget,
        target,
        state: Mutex::new((0, f64::INFINITY, None)),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let random_point = |rng: &mut ChaCha8Rng| -> Vec<f64> {
        (0..n)
            .map(|j| lo[j] + (hi[j] - lo[j]) * rng.random::<f64>())
            .collect()
    };
    match opt {
        Optimiser::Sdsa | Optimiser::SdsaLiteral => {
            let cfg = SdsaConfig {
                max_iterations: usize::MAX,
                max_evaluations: budget as usize,
                target: Some(target),
                inner: if opt == Optimiser::SdsaLiteral {
                    crate::sdsa::InnerLoop::Literal
                } else {
                    crate::sdsa::InnerLoop::Single
                },
                ..SdsaConfig::default()
            };
            struct Wrapped<'a>(&'a Tracker<'a>, usize);
            impl Objective for Wrapped<'_> {
                fn dim(&self) -> usize {
                    self.1
                }
                fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
                    (self.0.lo.clone(), self.0.hi.clone())
                }
                fn eval(&self, x: &[f64], _seed: u64) -> f64 {
                    self.0.eval(x)
                }
            }
            let w = Wrapped(&t, n);
            let mut s = Sdsa::new(&w, cfg, None, seed);
            s.run(&w, |_| {}, || false);
        }
        Optimiser::NelderMead => {
            // Restart from a fresh random simplex while budget remains (plain NM stalls for good).
            while t.outcome().evaluations_to_target.is_none()
                && t.state.lock().map(|s| s.0).unwrap_or(budget) < budget
            {
                let x0 = random_point(&mut rng);
                let simplex: Vec<Vec<f64>> = std::iter::once(x0.clone())
                    .chain((0..n).map(|j| {
                        let mut v = x0.clone();
                        v[j] += 0.1 * (hi[j] - lo[j]);
                        v
                    }))
                    .collect();
                let Ok(nm) = NelderMead::new(simplex).with_sd_tolerance(1e-12) else {
                    break;
                };
                let left = budget.saturating_sub(t.state.lock().map(|s| s.0).unwrap_or(budget));
                let res = Executor::new(ArgminProblem(&t), nm)
                    .configure(|s| s.max_iters(left))
                    .run();
                if res.is_err() {
                    break;
                }
            }
        }
        Optimiser::CmaEs => {
            let x0 = random_point(&mut rng);
            let sigma = 0.3 * (0..n).map(|j| hi[j] - lo[j]).fold(0.0, f64::max);
            let built = cmaes::CMAESOptions::new(x0, sigma)
                .max_function_evals(budget as usize)
                .fun_target(target)
                .seed(seed)
                .build(|x: &cmaes::DVector<f64>| t.eval(x.as_slice()));
            if let Ok(mut c) = built {
                let _ = c.run();
            }
        }
        Optimiser::Random => {
            for _ in 0..budget {
                let x = random_point(&mut rng);
                t.eval(&x);
            }
        }
    }
    t.outcome()
}

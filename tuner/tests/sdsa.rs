//! SDSA on test functions: convergence, bounds, determinism, thread independence.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::sync::Mutex;

use tuner::benchmarks::{Kind, TestFunction};
use tuner::{Objective, Sdsa, SdsaConfig};

fn solve(kind: Kind, n: usize, seed: u64, budget: usize) -> Sdsa {
    let f = TestFunction { kind, n };
    let cfg = SdsaConfig {
        max_iterations: usize::MAX,
        max_evaluations: budget,
        target: Some(1e-6),
        ..SdsaConfig::default()
    };
    let mut s = Sdsa::new(&f, cfg, None, seed);
    s.run(&f, |_| {}, || false);
    s
}

#[test]
fn sdsa_reaches_1e_6_on_sphere_and_rosenbrock_in_4_dimensions() {
    for kind in [Kind::Sphere, Kind::Rosenbrock] {
        let mut solved = 0;
        for seed in 0..10 {
            let s = solve(kind, 4, seed, 20_000);
            if s.best().1 <= 1e-6 {
                solved += 1;
            }
        }
        assert!(
            solved >= 9,
            "{}: solved {solved}/10 within 20 000 evaluations",
            kind.name()
        );
    }
}

/// Records every point it is asked about.
struct Recording {
    inner: TestFunction,
    seen: Mutex<Vec<Vec<f64>>>,
}

impl Objective for Recording {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.inner.bounds()
    }
    fn eval(&self, x: &[f64], seed: u64) -> f64 {
        self.seen.lock().unwrap().push(x.to_vec());
        self.inner.eval(x, seed)
    }
}

#[test]
fn sdsa_never_evaluates_outside_the_bounds() {
    // Rastrigin's optimum is inside, but SDSA's large coefficients (α up to 9.7) throw points far out.
    let f = Recording {
        inner: TestFunction {
            kind: Kind::Rastrigin,
            n: 6,
        },
        seen: Mutex::new(Vec::new()),
    };
    let mut s = Sdsa::new(
        &f,
        SdsaConfig {
            max_iterations: 300,
            ..SdsaConfig::default()
        },
        None,
        3,
    );
    s.run(&f, |_| {}, || false);
    let (lo, hi) = f.bounds();
    let seen = f.seen.lock().unwrap();
    assert!(seen.len() > 600);
    for x in seen.iter() {
        for j in 0..x.len() {
            assert!(x[j] >= lo[j] && x[j] <= hi[j], "evaluated outside the box: {x:?}");
        }
    }
    assert_eq!(seen.len() as u64, s.evaluations);
}

#[test]
fn sdsa_is_deterministic_for_a_seed_and_independent_of_the_thread_count() {
    let run = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let s = solve(Kind::Ackley, 5, seed, 3000);
            (s.best().0.to_vec(), s.best().1, s.history_evaluation.clone())
        })
    };
    let one = run(1, 7);
    assert_eq!(one, run(2, 7));
    assert_eq!(one, run(4, 7));
    assert_ne!(one.0, run(1, 8).0);
    // The history is monotone and ends at the best value.
    assert!(one.2.windows(2).all(|w| w[1] <= w[0]));
    assert_eq!(*one.2.last().unwrap(), one.1);
}

#[test]
fn a_checkpointed_run_resumes_to_the_same_result() {
    let f = TestFunction {
        kind: Kind::Rosenbrock,
        n: 4,
    };
    let cfg = SdsaConfig {
        max_iterations: 400,
        ..SdsaConfig::default()
    };
    let mut whole = Sdsa::new(&f, cfg, None, 11);
    whole.run(&f, |_| {}, || false);
    // Stop after 150 iterations, serialise, resume.
    let mut part = Sdsa::new(&f, cfg, None, 11);
    while part.iteration < 150 {
        part.step(&f);
    }
    let json = serde_json::to_string(&part).unwrap();
    let mut resumed: Sdsa = serde_json::from_str(&json).unwrap();
    resumed.run(&f, |_| {}, || false);
    assert_eq!(resumed.best().1.to_bits(), whole.best().1.to_bits());
    assert_eq!(resumed.history_iteration, whole.history_iteration);
}

#[test]
fn the_literal_inner_loop_reflects_again_while_it_improves_and_still_converges() {
    use tuner::sdsa::InnerLoop;
    let f = TestFunction {
        kind: Kind::Sphere,
        n: 4,
    };
    let run = |inner: InnerLoop, iterations: usize, seed: u64| {
        let cfg = SdsaConfig {
            max_iterations: iterations,
            inner,
            ..SdsaConfig::default()
        };
        let mut s = Sdsa::new(&f, cfg, None, seed);
        let start = s.evaluations;
        s.run(&f, |_| {}, || false);
        (s.evaluations - start, s.best().1)
    };
    // One pass costs 2 simplexes x (reflection + at most one expansion or contraction) + 2 stochastic
    // moves, and shrinks of 4 points; the literal loop repeats passes while they improve, so early
    // on (when reflections succeed often) it evaluates more per iteration.
    let (single, _) = run(InnerLoop::Single, 20, 3);
    let (literal, _) = run(InnerLoop::Literal, 20, 3);
    assert!(literal > single, "literal {literal} evaluations, single {single}");
    // Passes are bounded: at most n + 1 = 5 per simplex per iteration, plus shrink and move.
    assert!(
        literal <= 20 * (2 * 5 * 2 + 2 * 4 + 2),
        "{literal} evaluations in 20 iterations"
    );
    // And it still minimises.
    let solved = (0..5)
        .filter(|s| run(InnerLoop::Literal, 4_000, *s).1 <= 1e-6)
        .count();
    assert!(solved >= 4, "literal SDSA solved the 4-D sphere {solved}/5 times");
    // A checkpoint written before the option existed reads as the default (one pass).
    let old = serde_json::json!({
        "a_max": 1.0, "alpha_max": 1.0, "gamma_max": 2.0, "beta_max": 0.5,
        "max_iterations": 1, "max_evaluations": 10, "target": null, "initial_size": 0.2
    });
    let cfg: SdsaConfig = serde_json::from_value(old).unwrap();
    assert_eq!(cfg.inner, InnerLoop::Single);
}

//! The filters on problems with known answers.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use estimator::bench::{Kind, ungm_rmse};
use estimator::model::{Linear, Meas, Model};
use estimator::{Estimator, Genetic, GfConfig, Kalman, Particle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const Q: f64 = 0.5;
const R: f64 = 2.0;

fn random_walk() -> Linear {
    Linear {
        f: vec![1.0],
        h: vec![1.0],
        q: vec![Q.sqrt()],
        r: vec![R.sqrt()],
    }
}

/// Runs a filter on the scalar random walk; returns the RMSE.
fn run(f: &mut dyn Estimator, seed: u64, steps: u64) -> f64 {
    let m = random_walk();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = [0.0];
    let mut se = 0.0;
    for _ in 0..steps {
        let w: f64 = StandardNormal.sample(&mut rng);
        x[0] += Q.sqrt() * w;
        let v: f64 = StandardNormal.sample(&mut rng);
        let z = [x[0] + R.sqrt() * v];
        f.predict(&[]);
        f.update(Some(Meas {
            z: &z,
            present: &[true],
        }));
        se += (f.estimate()[0] - x[0]).powi(2);
    }
    let _ = m.state_dim();
    (se / steps as f64).sqrt()
}

#[test]
fn the_kalman_filter_reaches_the_analytic_steady_state_covariance() {
    let mut kf = Kalman::new(random_walk(), "kf", &[0.0], &[10.0]);
    run(&mut kf, 1, 200);
    // Steady state of P = P − P²/(P + R) + Q for the prior; the posterior is P R / (P + R).
    let prior = (Q + (Q * Q + 4.0 * Q * R).sqrt()) / 2.0;
    let posterior = prior * R / (prior + R);
    let p = kf.covariance()[(0, 0)];
    assert!((p - posterior).abs() < 1e-12, "P = {p}, analytic {posterior}");
}

#[test]
fn the_genetic_filter_is_within_a_stated_factor_of_the_optimal_kalman_filter() {
    let (mut kf_se, mut gf_se) = (0.0, 0.0);
    for seed in 0..20 {
        let mut kf = Kalman::new(random_walk(), "kf", &[0.0], &[1.0]);
        let mut gf = Genetic::new(
            random_walk(),
            GfConfig {
                population: 100,
                ..GfConfig::default()
            },
            &[0.0],
            &[1.0],
            seed + 100,
        );
        kf_se += run(&mut kf, seed, 300).powi(2);
        gf_se += run(&mut gf, seed, 300).powi(2);
    }
    let ratio = (gf_se / kf_se).sqrt();
    // The KF is optimal here; the GF is allowed 30 % more RMSE.
    assert!((1.0..1.3).contains(&ratio), "GF/KF RMSE ratio {ratio}");
}

#[test]
fn on_ungm_the_gf_and_the_pf_beat_the_ekf_and_the_pf_lands_in_the_literature_band() {
    let mean = |k: Kind| (0..50).map(|s| ungm_rmse(k, s)).sum::<f64>() / 50.0;
    let (ekf, pf, gf) = (mean(Kind::Ekf), mean(Kind::Pf), mean(Kind::Gf));
    assert!(gf < ekf && pf < ekf, "EKF {ekf}, PF {pf}, GF {gf}");
    assert!(
        (4.0..6.0).contains(&pf),
        "PF with 1000 particles: mean RMSE {pf}, literature 4–6"
    );
}

#[test]
fn without_measurements_the_estimate_propagates_and_its_spread_grows() {
    // A constant-velocity model: position moves with velocity while nothing is measured.
    let model = Linear {
        f: vec![1.0, 0.1, 0.0, 1.0],
        h: vec![1.0, 0.0],
        q: vec![0.01, 0.05],
        r: vec![0.1],
    };
    let x0 = [0.0, 1.0];
    let s0 = [0.1, 0.1];
    let filters: Vec<Box<dyn Estimator>> = vec![
        Box::new(Kalman::new(model.clone(), "kf", &x0, &s0)),
        Box::new(Particle::new(model.clone(), 500, &x0, &s0, 3)),
        Box::new(Genetic::new(model.clone(), GfConfig::default(), &x0, &s0, 3)),
    ];
    for mut f in filters {
        let s_start = f.spread()[0];
        for _ in 0..50 {
            f.predict(&[]);
            f.update(None);
        }
        assert!(
            (f.estimate()[0] - 5.0).abs() < 0.5,
            "{}: position {} after 50 steps at 1 /s·0.1",
            f.name(),
            f.estimate()[0]
        );
        assert!(
            f.spread()[0] > 3.0 * s_start,
            "{}: spread {} -> {}",
            f.name(),
            s_start,
            f.spread()[0]
        );
    }
}

#[test]
fn a_measurement_with_every_component_missing_is_predict_only() {
    // The same as no measurement at all, bit for bit, for every filter: in particular the GF runs no
    // generations on its prior term alone (which would shrink its spread for no information).
    let model = Linear {
        f: vec![1.0, 0.1, 0.0, 1.0],
        h: vec![1.0, 0.0],
        q: vec![0.01, 0.05],
        r: vec![0.1],
    };
    let (x0, s0) = ([0.0, 1.0], [0.1, 0.1]);
    let make = |k: usize| -> Box<dyn Estimator> {
        match k {
            0 => Box::new(Kalman::new(model.clone(), "kf", &x0, &s0)),
            1 => Box::new(Particle::new(model.clone(), 200, &x0, &s0, 5)),
            _ => Box::new(Genetic::new(model.clone(), GfConfig::default(), &x0, &s0, 5)),
        }
    };
    for k in 0..3 {
        let (mut none, mut empty) = (make(k), make(k));
        for step in 0..30 {
            none.predict(&[]);
            empty.predict(&[]);
            none.update(None);
            empty.update(Some(Meas {
                z: &[123.0],
                present: &[false],
            }));
            let bits = |f: &dyn Estimator| {
                let mut v: Vec<u64> = f.estimate().iter().map(|x| x.to_bits()).collect();
                v.extend(f.spread().iter().map(|x| x.to_bits()));
                v
            };
            assert_eq!(bits(&*none), bits(&*empty), "{} step {step}", none.name());
        }
    }
}

#[test]
fn the_same_seed_gives_bit_identical_estimates_and_another_seed_does_not() {
    let go = |seed: u64| {
        let mut gf = Genetic::new(random_walk(), GfConfig::default(), &[0.0], &[1.0], seed);
        let mut pf = Particle::new(random_walk(), 200, &[0.0], &[1.0], seed);
        let mut out = Vec::new();
        for k in 0..100 {
            let z = [(k as f64 * 0.1).sin()];
            for f in [&mut gf as &mut dyn Estimator, &mut pf] {
                f.predict(&[]);
                f.update(Some(Meas {
                    z: &z,
                    present: &[true],
                }));
                out.push(f.estimate()[0]);
            }
        }
        out
    };
    assert_eq!(go(5), go(5));
    assert_ne!(go(5), go(6));
}

//! The estimators against analytic answers: a partially observed linear system where the Kalman
//! filter is optimal, the delayed EKF against the no-latency filter brought forward by hand, and
//! the refusals of bad stamps.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use estimator::ekf::ANCHOR_EVERY;
use estimator::model::{Linear, Meas, Model};
use estimator::{DelayedEkf, EkfConfig, Estimator, GeneticConfig, GeneticFilter, Kalman, SampleError};
use plant::{Measurement, Params, Plant, State, hover_trim};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Constant velocity in 2-D (x, vx, y, vy), 1 ms, position measured with 1 cm noise, a white
/// acceleration of 0.1 m/s²/√Hz: velocity is seen only through the positions' correlation with it.
fn constant_velocity() -> Linear {
    let h: f64 = 1e-3;
    let f = vec![
        1.0, h, 0.0, 0.0, //
        0.0, 1.0, 0.0, 0.0, //
        0.0, 0.0, 1.0, h, //
        0.0, 0.0, 0.0, 1.0,
    ];
    let hm = vec![
        1.0, 0.0, 0.0, 0.0, //
        0.0, 0.0, 1.0, 0.0,
    ];
    let qa = 0.1 * h.sqrt();
    Linear {
        f,
        h: hm,
        q: vec![1e-9, qa, 1e-9, qa],
        r: vec![0.01, 0.01],
    }
}

#[test]
fn the_gf_estimates_an_unmeasured_velocity_within_1_5_times_the_kalman_filter() {
    // The default GF (seeded at the linearised mode) and issue 28's (seeded at the prior).
    for cfg in [GeneticConfig::default(), GeneticConfig::prior_seeded()] {
        unmeasured_velocity(cfg);
    }
}

fn unmeasured_velocity(cfg: GeneticConfig) {
    let m = constant_velocity();
    let (x0, std0) = ([0.0, 1.0, 0.0, -0.5], [0.05, 0.3, 0.05, 0.3]);
    let mut truth = [0.0, 1.2, 0.0, -0.3];
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut kf = Kalman::new(m.clone(), "kf", &x0, &std0);
    let mut gf = GeneticFilter::new(m.clone(), cfg, &x0, &std0, 1e-3, 11);
    let (mut kf_v, mut gf_v, mut n) = (0.0, 0.0, 0.0);
    let mut nees = 0.0;
    for k in 0..6000 {
        if k > 0 {
            let old = truth;
            truth[0] = old[0] + 1e-3 * old[1];
            truth[2] = old[2] + 1e-3 * old[3];
            truth[1] += m.q[1] * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, &mut rng);
            truth[3] += m.q[3] * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, &mut rng);
            kf.predict(&[]);
            gf.predict(&[]);
        }
        let noise =
            |rng: &mut ChaCha8Rng| 0.01 * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng);
        let z = [truth[0] + noise(&mut rng), truth[2] + noise(&mut rng)];
        let present = [true, true];
        kf.update(Some(Meas {
            z: &z,
            present: &present,
        }));
        gf.update(Some(Meas {
            z: &z,
            present: &present,
        }));
        if k >= 1000 {
            for i in [1, 3] {
                kf_v += (kf.estimate()[i] - truth[i]).powi(2);
                gf_v += (gf.estimate()[i] - truth[i]).powi(2);
            }
            let s = gf.spread();
            nees += (0..4)
                .map(|i| ((gf.estimate()[i] - truth[i]) / s[i]).powi(2))
                .sum::<f64>();
            n += 1.0;
        }
    }
    let (kf_v, gf_v) = ((kf_v / (2.0 * n)).sqrt(), (gf_v / (2.0 * n)).sqrt());
    assert!(
        gf_v <= 1.5 * kf_v,
        "{:?}: GF velocity RMSE {gf_v:.4e} m/s, KF {kf_v:.4e} m/s",
        cfg.seed
    );
    // Its stated σ are honest: the diagonal NEES of 4 states near 4.
    let nees = nees / n;
    assert!((1.0..10.0).contains(&nees), "{:?}: GF NEES {nees}", cfg.seed);
}

/// Where the measurement is linear, the cost's mode is the Kalman update's and nothing beats it:
/// one update of the default GF from a correlated 12-D prior is the Kalman filter's, estimate and
/// covariance, to rounding (the prior from the symmetric points is exact for linear dynamics).
#[test]
fn on_a_linear_system_one_update_of_the_gf_is_the_kalman_update() {
    let n = 12;
    let mut f = vec![0.0; n * n];
    for i in 0..n {
        f[i * n + i] = 1.0;
        if i + 1 < n {
            f[i * n + i + 1] = 0.01 * (i as f64 + 1.0);
        }
    }
    // Nine of the twelve states measured (what the quadcopter's sensors see), unequal noise.
    let nz = 9;
    let mut h = vec![0.0; nz * n];
    for r in 0..nz {
        h[r * n + r + (r / 3)] = 1.0;
    }
    let m = Linear {
        f,
        h,
        q: (0..n).map(|i| 1e-3 * (1.0 + i as f64)).collect(),
        r: (0..nz).map(|r| 0.02 * (1.0 + r as f64)).collect(),
    };
    let x0: Vec<f64> = (0..n).map(|i| 0.1 * i as f64).collect();
    let std0: Vec<f64> = (0..n).map(|i| 0.05 + 0.01 * i as f64).collect();
    let mut kf = Kalman::new(m.clone(), "kf", &x0, &std0);
    let mut gf = GeneticFilter::new(m, GeneticConfig::default(), &x0, &std0, 1e-3, 5);
    let z: Vec<f64> = (0..nz).map(|r| 0.3 - 0.07 * r as f64).collect();
    let present = vec![true; nz];
    for f in [&mut kf as &mut dyn Estimator, &mut gf] {
        f.predict(&[]);
        f.update(Some(Meas {
            z: &z,
            present: &present,
        }));
    }
    let (kx, gx, ks, gs) = (kf.estimate(), gf.estimate(), kf.spread(), gf.spread());
    for i in 0..n {
        // The Kalman correction is of order 0.1; rounding, of 1e-15 per operation.
        assert!(
            (kx[i] - gx[i]).abs() < 1e-9,
            "state {i}: GF {} KF {}",
            gx[i],
            kx[i]
        );
        assert!(
            (ks[i] - gs[i]).abs() < 1e-9 * ks[i],
            "state {i}: GF σ {} KF σ {}",
            gs[i],
            ks[i]
        );
    }
}

/// z = x²/20 (UNGM's measurement), prior N(5, 1), z = 1.8 with σ 0.05: the cost linearised at the
/// prior puts the mode at 6.089, the true one (a fine grid) is at 5.993, one posterior σ (0.083)
/// away. Where h is not linear the GA searches on the true cost: the default GF's estimate is
/// within a third of the linearisation's error of the true mode (measured 0.023 against 0.096
/// RMS over 100 seeds), and issue 28's GF (80 individuals around the prior) closer still.
#[test]
fn where_the_measurement_is_nonlinear_the_ga_corrects_the_linearised_mode() {
    #[derive(Debug, Clone)]
    struct Square;
    impl Model for Square {
        fn state_dim(&self) -> usize {
            1
        }
        fn meas_dim(&self) -> usize {
            1
        }
        fn propagate(&self, _k: u64, _x: &mut [f64], _u: &[f64]) {}
        fn measure(&self, x: &[f64], z: &mut [f64]) {
            z[0] = x[0] * x[0] / 20.0;
        }
        fn q_std(&self) -> &[f64] {
            &[1e-9]
        }
        fn r_std(&self) -> &[f64] {
            &[0.05]
        }
    }
    let (m, s, z, r) = (5.0_f64, 1.0_f64, 1.8_f64, 0.05_f64);
    let cost = |x: f64| ((x - m) / s).powi(2) + ((z - x * x / 20.0) / r).powi(2);
    let mode = (0..400_000)
        .map(|i| 5.5 + i as f64 * 2.5e-6)
        .min_by(|a, b| cost(*a).total_cmp(&cost(*b)))
        .unwrap();
    let (slope, at) = (m / 10.0, m * m / 20.0);
    let linearised = m + s * s * slope * (z - at) / (slope * slope * s * s + r * r);
    let lin_err = (linearised - mode).abs();
    assert!(lin_err > 0.09, "the example's linearisation is {lin_err} off");
    for (cfg, within) in [
        (GeneticConfig::default(), 1.0 / 3.0),
        (GeneticConfig::prior_seeded(), 0.05),
    ] {
        let mut se = 0.0;
        for seed in 0..100 {
            let mut f = GeneticFilter::new(Square, cfg, &[m], &[s], 1e-3, seed);
            f.update(Some(Meas {
                z: &[z],
                present: &[true],
            }));
            se += (f.estimate()[0] - mode).powi(2);
        }
        let rms = (se / 100.0).sqrt();
        assert!(
            rms < within * lin_err,
            "{:?}: {rms} from the mode, the linearisation {lin_err}",
            cfg.seed
        );
    }
}

/// A hovering plant with noise and its samples, every step.
fn hover_samples(n: usize) -> (Params, Vec<(Measurement, [f64; 4])>) {
    let params = Params::default();
    let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, 50.0, 0.0), 3).unwrap();
    let trim = hover_trim(&params);
    let mut out = Vec::new();
    for k in 0..n {
        let m = plant.measure();
        // A gentle roll command so the states move.
        let d = 0.05 * ((k as f64) * 1e-3 * 3.0).sin();
        let u = [trim[0] + d, trim[1] - d, trim[2] + d, trim[3] - d];
        out.push((m, plant.applied_thrust()));
        plant.step(u, 1e-3).unwrap();
    }
    (params, out)
}

/// With the present re-anchored every step (`re_propagate`), the late filter's estimate is the
/// no-latency filter at the sample's stamp brought forward by the plant's RK4, bit for bit.
#[test]
fn a_delayed_filter_is_the_undelayed_one_brought_forward_bit_for_bit() {
    let (params, samples) = hover_samples(600);
    let x0 = State::hover(0.0, 0.0, 50.0, 0.0);
    let std0 = [
        0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.005, 0.005, 0.005, 0.01, 0.01, 0.01,
    ];
    for lag in [1usize, 20, 50] {
        let cfg = EkfConfig {
            parameters: true,
            re_propagate: true,
            ..EkfConfig::default()
        };
        let mut now = DelayedEkf::new(&params, 1e-3, x0.x.as_slice(), &std0, cfg);
        let mut late = DelayedEkf::new(&params, 1e-3, x0.x.as_slice(), &std0, cfg);
        for k in 0..samples.len() {
            let applied = samples[k].1;
            now.step(k as u64, &samples[k].0, &applied).unwrap();
            // The late filter gets, at step k, the sample taken at k − lag (nothing before).
            let m = if k >= lag {
                samples[k - lag].0
            } else {
                Measurement::from_flat(&[0.0; 10], [false; 4])
            };
            late.step(k as u64, &m, &applied).unwrap();
            if k >= lag {
                // The no-latency filter at k − lag, brought forward through the thrusts applied
                // since, by the plant's own RK4: the late filter's estimate, bit for bit.
                let j = k - lag;
                let mut reference = DelayedEkf::new(&params, 1e-3, x0.x.as_slice(), &std0, cfg);
                if k == lag || k % 97 == 0 {
                    for (i, (m, u)) in samples.iter().enumerate().take(j + 1) {
                        reference.step(i as u64, m, u).unwrap();
                    }
                    let mut x = plant::StateVector::from_column_slice(&reference.estimate());
                    let mut p = params.clone();
                    let [mass, bias] = reference.parameters().unwrap().0;
                    p.mass = mass;
                    for (_, u) in &samples[j + 1..=k] {
                        x = plant::rk4_step(&p, &x, u, bias, 1e-3);
                    }
                    assert_eq!(
                        late.estimate(),
                        <[f64; 12]>::try_from(x.as_slice()).unwrap(),
                        "lag {lag}, step {k}"
                    );
                }
            }
        }
        // And with the no-latency filter's own trajectory: the late one's horizon is the same filter.
        let _ = now;
    }
}

/// The default filter carries its present and corrects it to first order between anchors. Against
/// the same filter re-anchored every step (the exact re-propagation, held bit for bit to the
/// no-latency filter above; the horizons of the two are the same filter, so any difference is the
/// carried present's), on a flight at 1, 20, 50 and 100 ms of latency:
/// - its present is the same bits at least once every max(ANCHOR_EVERY, latency) steps;
/// - between anchors, within a tenth of its σ on every state, and its σ within a tenth (what
///   is left is second order in the corrections since the anchor, largest at 100 ms: 0.088 σ on
///   the yaw rate measured);
/// - against the truth, its diagonal NEES within 1 % of the exact filter's: the approximation is
///   invisible to the consistency it is held to elsewhere.
#[test]
fn the_carried_present_stays_within_a_tenth_of_sigma_of_the_re_propagation() {
    let flight = estimator::bench::attitude_held_flight(6_000);
    let (params, samples, truth) = (&flight.params, &flight.samples, &flight.truth);
    let x0 = State::hover(0.0, 0.0, 50.0, 0.0);
    let std0 = [
        0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.005, 0.005, 0.005, 0.01, 0.01, 0.01,
    ];
    for lag in [1usize, 20, 50, 100] {
        let cfg = EkfConfig {
            parameters: true,
            ..EkfConfig::default()
        };
        let exact_cfg = EkfConfig {
            re_propagate: true,
            ..cfg
        };
        let mut carried = DelayedEkf::new(params, 1e-3, x0.x.as_slice(), &std0, cfg);
        let mut exact = DelayedEkf::new(params, 1e-3, x0.x.as_slice(), &std0, exact_cfg);
        let (mut worst_x, mut worst_sigma) = (0.0f64, 0.0f64);
        let (mut since_equal, mut equal) = (0usize, 0);
        let (mut nees, mut nees_exact, mut n) = (0.0, 0.0, 0.0);
        for k in 0..samples.len() {
            let applied = samples[k].1;
            let m = flight.late_sample(k, lag);
            carried.step(k as u64, &m, &applied).unwrap();
            exact.step(k as u64, &m, &applied).unwrap();
            let (a, b) = (carried.estimate(), exact.estimate());
            let (sa, sb) = (carried.sigma(), exact.sigma());
            if a == b {
                since_equal = 0;
                equal += 1;
            } else {
                since_equal += 1;
            }
            assert!(
                since_equal <= ANCHOR_EVERY.max(lag),
                "lag {lag}, step {k}: {since_equal} steps without an anchor"
            );
            for i in 0..12 {
                worst_x = worst_x.max((a[i] - b[i]).abs() / sb[i]);
                worst_sigma = worst_sigma.max((sa[i] / sb[i] - 1.0).abs());
            }
            // Past the convergence from the prior.
            if k >= lag + 1_000 {
                let t = &truth[k];
                nees += (0..12).map(|i| ((a[i] - t[i]) / sa[i]).powi(2)).sum::<f64>();
                nees_exact += (0..12).map(|i| ((b[i] - t[i]) / sb[i]).powi(2)).sum::<f64>();
                n += 1.0;
            }
        }
        let (nees, nees_exact) = (nees / n, nees_exact / n);
        eprintln!(
            "lag {lag}: worst |Δx|/σ {worst_x:.2e}, |Δσ|/σ {worst_sigma:.2e}, {equal} steps equal; NEES {nees:.3} (exact {nees_exact:.3})"
        );
        assert!(worst_x < 0.1, "lag {lag}: |Δx|/σ {worst_x}");
        assert!(worst_sigma < 0.1, "lag {lag}: |Δσ|/σ {worst_sigma}");
        assert!(
            (nees / nees_exact - 1.0).abs() < 0.01,
            "lag {lag}: NEES {nees} against {nees_exact}"
        );
    }
}

#[test]
fn bad_stamps_are_refused_with_their_reason_and_the_filter_goes_on() {
    let (params, samples) = hover_samples(30);
    let x0 = State::hover(0.0, 0.0, 50.0, 0.0);
    let std0 = [0.05; 12];
    let mut f = DelayedEkf::new(&params, 1e-3, x0.x.as_slice(), &std0, EkfConfig::default());
    for (k, (m, u)) in samples.iter().enumerate().take(10) {
        f.step(k as u64, m, u).unwrap();
    }
    let (m, u) = samples[10];
    // Taken after now.
    let future = m.taken_at(Some(0.5));
    assert!(matches!(f.step(10, &future, &u), Err(SampleError::Future { .. })));
    // Taken before the last one fused.
    let back = samples[11].0.taken_at(Some(0.002));
    assert!(matches!(
        f.step(11, &back, &samples[11].1),
        Err(SampleError::Backwards { .. })
    ));
    let nan = samples[12].0.taken_at(Some(f64::NAN));
    assert!(matches!(
        f.step(12, &nan, &samples[12].1),
        Err(SampleError::NotFinite(_))
    ));
    // Steps out of order.
    assert!(matches!(
        f.step(20, &samples[13].0, &samples[13].1),
        Err(SampleError::OutOfOrder { .. })
    ));
    assert_eq!(f.rejected(), 3);
    // It goes on: the next good samples are fused and the estimate stays finite and near the truth.
    for (k, (m, u)) in samples.iter().enumerate().skip(13) {
        f.step(k as u64, m, u).unwrap();
    }
    assert!(f.estimate().iter().all(|v| v.is_finite()));
    assert!((f.estimate()[2] + 50.0).abs() < 0.05, "{:?}", f.estimate());
}

/// Why the default EKF states σ larger than its errors on the channels the plant drives with no
/// noise (yaw rate, pitch rate, x, u: (error/σ)² 0.45–0.5 in the loop, NEES 8.5 rather than 12):
/// a Kalman filter designed with process noise Q on a state whose truth has none reports a
/// covariance about twice its error's. Scalar random walk model (x⁺ = x + w, z = x + v, R = 1):
/// the steady prior P⁻ = (Q + √(Q² + 4QR))/2, the gain K = P⁻/(P⁻ + R), the stated posterior
/// P⁺ = K·R; on a constant truth the error e⁺ = (1 − K)e⁻ − K·v has variance K·R/(2 − K), so the
/// time-averaged (e/σ)² is 1/(2 − K), → 1/2 for a small K. On a truth that does have the noise Q
/// the same filter reads 1 (the control: the statistic can tell the two apart). A filter made
/// consistent on our exact model by Q → 0 loses its margin for the model errors a real airframe
/// has (measured, the EKF with every white noise at 1e-6: NEES 10–12 on step and spiral, but the
/// pitch rate's (error/σ)² 6.5 at 100 ms of latency); ours keeps the margin and says so.
#[test]
fn a_filter_with_process_noise_on_a_noiseless_truth_states_twice_its_error() {
    let (q, r): (f64, f64) = (1e-3, 1.0);
    let model = Linear {
        f: vec![1.0],
        h: vec![1.0],
        q: vec![q.sqrt()],
        r: vec![r.sqrt()],
    };
    let p_prior = (q + (q * q + 4.0 * q * r).sqrt()) / 2.0;
    let k = p_prior / (p_prior + r);
    let analytic = 1.0 / (2.0 - k);
    for (truth_noise, expected) in [(0.0, analytic), (q.sqrt(), 1.0)] {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut normal = || <StandardNormal as Distribution<f64>>::sample(&StandardNormal, &mut rng);
        let mut kf = Kalman::new(model.clone(), "kf", &[0.0], &[1.0]);
        let mut truth = 0.3;
        let (mut sum, mut n) = (0.0, 0.0);
        for step in 0..300_000 {
            if step > 0 {
                truth += truth_noise * normal();
                kf.predict(&[]);
            }
            let z = [truth + r.sqrt() * normal()];
            kf.update(Some(Meas {
                z: &z,
                present: &[true],
            }));
            // From well past the filter's time constant 1/K (32 steps).
            if step >= 2_000 {
                let e = kf.estimate()[0] - truth;
                sum += e * e / kf.spread()[0].powi(2);
                n += 1.0;
            }
        }
        let measured = sum / n;
        eprintln!("truth noise {truth_noise}: (e/σ)² {measured:.4}, expected {expected:.4} (K = {k:.4})");
        assert!(
            (measured / expected - 1.0).abs() < 0.05,
            "truth noise {truth_noise}: (e/σ)² {measured}, expected {expected}"
        );
    }
}

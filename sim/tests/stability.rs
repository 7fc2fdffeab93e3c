//! The linear analysis: the Lyapunov solver, the single-axis verdicts the paper's gains imply, and the
//! full closed loop checked against nonlinear simulation.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use controller::{ChannelGains, DerivativeOn, PidaGains};
use nalgebra::DMatrix;
use plant::{Params, State};
use rand::{Rng, SeedableRng};
use scenario::{Control, Reference, Scenario};
use sim::Episode;
use sim::stability::{NoCertificate, analyse, lyapunov, poles, single_axis};

#[test]
fn lyapunov_solver_matches_analytic_2x2_cases() {
    let q = DMatrix::identity(2, 2);
    let a = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, -2.0]);
    let (p, c) = lyapunov(&a, &q).unwrap();
    assert!(
        (p.clone() - DMatrix::from_row_slice(2, 2, &[0.5, 0.0, 0.0, 0.25])).norm() < 1e-14,
        "{p}"
    );
    assert!(c.positive_definite && c.relative_residual <= 1e-9);
    // A = [[0, 1], [-2, -3]]: by hand P = [[5/4, 1/4], [1/4, 1/4]].
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -2.0, -3.0]);
    let (p, c) = lyapunov(&a, &q).unwrap();
    assert!((p - DMatrix::from_row_slice(2, 2, &[1.25, 0.25, 0.25, 0.25])).norm() < 1e-14);
    assert!(c.positive_definite && c.relative_residual <= 1e-9);
    // An unstable matrix has a solution, but not a positive definite one.
    let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, -2.0]);
    let (_, c) = lyapunov(&a, &q).unwrap();
    assert!(!c.positive_definite);
    // All-zero eigenvalues: singular.
    assert_eq!(
        lyapunov(&DMatrix::zeros(2, 2), &q).err(),
        Some(NoCertificate::Singular)
    );
}

#[test]
fn lyapunov_solver_on_random_stable_matrices_has_tiny_residuals() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    for n in [3, 8, 20] {
        for _ in 0..5 {
            let m = DMatrix::from_fn(n, n, |_, _| rng.random::<f64>() * 2.0 - 1.0);
            // Shift the spectrum left of the imaginary axis.
            let shift = poles(&m).first().unwrap().re + 0.5;
            let a = m - DMatrix::identity(n, n) * shift;
            assert!(poles(&a).iter().all(|p| p.re < 0.0));
            let q = DMatrix::identity(n, n);
            let (p, c) = lyapunov(&a, &q).unwrap();
            let plain = (a.transpose() * &p + &p * &a + &q).norm() / q.norm();
            assert!(plain <= 1e-9, "n = {n}: relative residual {plain}");
            assert!(c.positive_definite, "n = {n}");
        }
    }
}

#[test]
fn roll_alone_with_the_papers_gains_is_stable_at_kp_2_and_not_at_kp_0() {
    let p = Params::default();
    let roll = PidaGains::paper().roll;
    let stable = poles(&single_axis(
        p.ixx,
        ChannelGains { kp: 2.0, ..roll },
        DerivativeOn::Error,
    ));
    assert!(stable.iter().all(|q| q.re < 0.0), "{stable:?}");
    let unstable = poles(&single_axis(
        p.ixx,
        ChannelGains { kp: 0.0, ..roll },
        DerivativeOn::Error,
    ));
    let right = unstable.first().unwrap();
    assert!(
        right.re > 0.0 && right.re < 0.01,
        "kp = 0 should put a pole just right of the axis: {right:?}"
    );
}

fn perturbed_hover(gains: &PidaGains, seconds: f64) -> (f64, f64) {
    let mut s = Scenario::load("hover").unwrap();
    s.control = Control::Pida;
    // Level at 50 m from t = 0, while the vehicle starts off it.
    s.reference = Reference::Step {
        delay: 0.0,
        roll_deg: 0.0,
        pitch_deg: 0.0,
        yaw_deg: 0.0,
        altitude: 50.0,
    };
    s.duration = seconds;
    // A small perturbation of attitude, rates and altitude.
    s.initial.attitude_deg = [1.0, -1.0, 2.0];
    s.initial.body_rates = [0.02, -0.02, 0.01];
    s.initial.altitude = 50.0 + 0.2;
    let mut ep = Episode::new(&s, gains, 1).unwrap();
    let mut first = None;
    let mut last = 0.0;
    let _ = ep.run(|smp| {
        let e = smp.truth.euler();
        let dev = (e[0].powi(2) + e[1].powi(2) + e[2].powi(2) + (smp.truth.altitude() - 50.0).powi(2)).sqrt();
        first.get_or_insert(dev);
        last = dev;
    });
    (first.unwrap(), last)
}

#[test]
fn the_shipped_gains_are_stable_by_eigenvalues_and_the_nonlinear_loop_agrees() {
    let g = PidaGains::paper();
    let r = analyse(&Params::default(), &g, &State::hover(0.0, 0.0, 50.0, 0.0)).unwrap();
    assert!(r.closed_loop_stable, "{:?}", r.closed_loop_poles.first());
    assert!(r.equilibrium_residual < 1e-9);
    let c = r.certificate.clone().unwrap();
    assert!(c.positive_definite && c.relative_residual < 1e-9, "{c:?}");
    assert!(
        r.open_loop_poles
            .iter()
            .all(|p| p.re.abs() < 1e-9 && p.im.abs() < 1e-9),
        "the open loop is all zeros"
    );
    assert_eq!(r.open_loop_certificate, Err(NoCertificate::Singular));
    let (start, end) = perturbed_hover(&g, 20.0);
    assert!(
        end < 0.1 * start,
        "the perturbation did not decay: {start} -> {end}"
    );
}

#[test]
fn a_destabilising_gain_set_is_reported_unstable_and_its_nonlinear_loop_grows() {
    // Roll with no derivative or acceleration action: J s³ + kp s + ki has no s² term, so a root sits
    // in the right half-plane.
    let mut g = PidaGains::paper();
    g.roll.kd = 0.0;
    g.roll.ka = 0.0;
    let r = analyse(&Params::default(), &g, &State::hover(0.0, 0.0, 50.0, 0.0)).unwrap();
    assert!(!r.closed_loop_stable);
    assert!(
        r.certificate
            .clone()
            .map(|c| !c.positive_definite)
            .unwrap_or(true)
    );
    let (start, end) = perturbed_hover(&g, 10.0);
    assert!(
        end > 3.0 * start,
        "the unstable loop did not grow: {start} -> {end}"
    );
}

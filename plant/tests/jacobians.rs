//! The exact Jacobians against central differences of the dynamics themselves (the two are each
//! other's check: a wrong term of the hand derivation shows far above the differences' O(δ²) error),
//! at hover, at a tilted spinning state, and at many random states and thrusts, with and without the
//! gyroscopic term; and the same refusals of points where the dynamics are not differentiable.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use plant::{Params, State, derivatives, exact_jacobians, hover_trim};
use rand::{Rng, SeedableRng};

/// Central differences with a step chosen for each column (δ = 1e-5·max(1, |x|)), independent of the
/// library's own.
fn numeric(params: &Params, s: &State, f: &[f64; 4]) -> (Vec<[f64; 12]>, Vec<[f64; 12]>) {
    let col = |plus: nalgebra::SVector<f64, 12>, minus: nalgebra::SVector<f64, 12>, d: f64| {
        std::array::from_fn(|i| (plus[i] - minus[i]) / (2.0 * d))
    };
    let mut a = Vec::new();
    for j in 0..12 {
        let d = 1e-5 * s.x[j].abs().max(1.0);
        let (mut xp, mut xm) = (s.x, s.x);
        xp[j] += d;
        xm[j] -= d;
        a.push(col(
            derivatives(params, &xp, f, 0.0),
            derivatives(params, &xm, f, 0.0),
            d,
        ));
    }
    let mut b = Vec::new();
    for j in 0..4 {
        let d = 1e-5 * f[j].abs().max(1.0);
        let (mut fp, mut fm) = (*f, *f);
        fp[j] += d;
        fm[j] -= d;
        b.push(col(
            derivatives(params, &s.x, &fp, 0.0),
            derivatives(params, &s.x, &fm, 0.0),
            d,
        ));
    }
    (a, b)
}

/// Every entry within 1e-6 of the differences, relative to the larger of 1 and the column's scale.
fn agree(params: &Params, s: &State, f: &[f64; 4], what: &str) {
    let (a, b) = exact_jacobians(params, s, f).unwrap();
    let (na, nb) = numeric(params, s, f);
    let check = |name: &str, cols: &[[f64; 12]], got: &dyn Fn(usize, usize) -> f64| {
        for (j, col) in cols.iter().enumerate() {
            let scale = col.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for (i, want) in col.iter().enumerate() {
                let got = got(i, j);
                assert!(
                    (got - want).abs() <= 1e-6 * scale,
                    "{what}: {name}[{i},{j}] = {got}, differences {want}"
                );
            }
        }
    };
    check("A", &na, &|i, j| a[(i, j)]);
    check("B", &nb, &|i, j| b[(i, j)]);
}

fn tilted_spinning() -> State {
    let mut s = State::hover(3.0, -2.0, 40.0, 0.7);
    let x = [3.0, -2.0, -40.0, 1.5, -0.8, 0.4, 0.35, -0.25, 0.7, 0.9, -0.6, 1.4];
    s.x.copy_from_slice(&x);
    s
}

#[test]
fn exact_jacobians_equal_central_differences_at_hover_and_a_tilted_spinning_state() {
    for gyroscopic in [true, false] {
        let params = Params {
            gyroscopic,
            ..Params::default()
        };
        let trim = hover_trim(&params);
        agree(&params, &State::hover(0.0, 0.0, 50.0, 0.0), &trim, "hover");
        let f = [trim[0] * 1.1, trim[1] * 0.9, trim[2] * 1.05, trim[3] * 0.97];
        agree(
            &params,
            &tilted_spinning(),
            &f,
            &format!("tilted, gyroscopic {gyroscopic}"),
        );
    }
}

#[test]
fn exact_jacobians_equal_central_differences_at_random_points() {
    let params = Params::default();
    let trim = hover_trim(&params);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    for n in 0..200 {
        let mut s = State::hover(0.0, 0.0, 10.0, 0.0);
        for i in 0..12 {
            s.x[i] = rng.random_range(-2.0..2.0);
        }
        s.x[7] = rng.random_range(-1.2..1.2); // θ away from ±90°
        let f = trim.map(|t| t * rng.random_range(0.3..1.7));
        agree(&params, &s, &f, &format!("random point {n}"));
    }
}

#[test]
fn the_exact_jacobians_refuse_what_the_differences_refuse() {
    let params = Params::default();
    let trim = hover_trim(&params);
    let mut s = State::hover(0.0, 0.0, 10.0, 0.0);
    s.x[7] = std::f64::consts::FRAC_PI_2;
    assert!(exact_jacobians(&params, &s, &trim).is_err());
    let hover = State::hover(0.0, 0.0, 10.0, 0.0);
    assert!(exact_jacobians(&params, &hover, &[0.0, trim[1], trim[2], trim[3]]).is_err());
    assert!(exact_jacobians(&params, &hover, &[f64::NAN, trim[1], trim[2], trim[3]]).is_err());
}

/// Through the saturation, as a plant applies the commands: a rotor commanded above F_max and one
/// below 0 have zero input columns (the differences of the saturated dynamics say so too), the
/// others and the state Jacobian equal the differences of `derivatives(saturate(F))`; a command on
/// a corner of the saturation is refused.
#[test]
fn saturated_jacobians_follow_the_saturation() {
    let params = Params::default();
    let trim = hover_trim(&params);
    let command = [params.max_thrust * 1.2, -0.3, trim[2] * 1.1, trim[3] * 0.8];
    let s = tilted_spinning();
    let (a, b) = plant::saturated_jacobians(&params, &s, &command).unwrap();
    let sat = |f: &[f64; 4]| plant::saturate(&params, f);
    for j in 0..4 {
        let d = 1e-5 * command[j].abs().max(1.0);
        let (mut fp, mut fm) = (command, command);
        fp[j] += d;
        fm[j] -= d;
        let plus = derivatives(&params, &s.x, &sat(&fp), 0.0);
        let minus = derivatives(&params, &s.x, &sat(&fm), 0.0);
        for i in 0..12 {
            let want = (plus[i] - minus[i]) / (2.0 * d);
            assert!(
                (b[(i, j)] - want).abs() <= 1e-6 * want.abs().max(1.0),
                "B[{i},{j}] = {} vs {want}",
                b[(i, j)]
            );
        }
        if j < 2 {
            assert!(
                (0..12).all(|i| b[(i, j)] == 0.0),
                "saturated rotor {j} has a nonzero column"
            );
        }
    }
    let (na, _) = numeric(&params, &s, &sat(&command));
    for (j, col) in na.iter().enumerate() {
        for (i, want) in col.iter().enumerate() {
            assert!(
                (a[(i, j)] - want).abs() <= 1e-6 * want.abs().max(1.0),
                "A[{i},{j}]"
            );
        }
    }
    for corner in [0.0, params.max_thrust] {
        let c = [corner, trim[1], trim[2], trim[3]];
        assert!(plant::saturated_jacobians(&params, &s, &c).is_err());
    }
}

//! The plant's linearisation: the exact Jacobians against hand-derived matrices at hover and at a
//! tilted spinning state, and the points where it refuses to linearise.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use plant::state::{P, PHI, PSI, Q, R, THETA, U, V, W, X, Y, Z};
use plant::{Params, PlantError, State, hover_trim, jacobians};

fn rel_close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a - b).abs() <= abs + rel * a.abs().max(b.abs())
}

/// The rotor thrusts of the manoeuvre the physics tests fly (physics.rs), N.
const MANOEUVRE_THRUST: [f64; 4] = [1.8, 2.2, 2.1, 1.9];

fn check_close_matrix<const R_: usize, const C: usize>(
    got: &nalgebra::SMatrix<f64, R_, C>,
    want: &nalgebra::SMatrix<f64, R_, C>,
    what: &str,
) {
    for i in 0..R_ {
        for j in 0..C {
            assert!(
                rel_close(got[(i, j)], want[(i, j)], 1e-6, 1e-8),
                "{what}[{i}][{j}]: numeric {} vs hand-derived {}",
                got[(i, j)],
                want[(i, j)]
            );
        }
    }
}

#[test]
fn jacobians_at_hover_match_the_hand_derived_matrices() {
    let p = Params::noise_free();
    let trim = hover_trim(&p);
    let (a, b) = jacobians(&p, &State::hover(0.0, 0.0, 50.0, 0.0), &trim).unwrap();
    let mut ea = nalgebra::SMatrix::<f64, 12, 12>::zeros();
    ea[(X, U)] = 1.0;
    ea[(Y, V)] = 1.0;
    ea[(Z, W)] = 1.0;
    ea[(U, THETA)] = -p.gravity;
    ea[(V, PHI)] = p.gravity;
    ea[(PHI, P)] = 1.0;
    ea[(THETA, Q)] = 1.0;
    ea[(PSI, R)] = 1.0;
    check_close_matrix(&a, &ea, "A");
    let mut eb = nalgebra::SMatrix::<f64, 12, 4>::zeros();
    let (l, c) = (p.arm_length, p.yaw_coefficient);
    for i in 0..4 {
        eb[(W, i)] = -1.0 / p.mass;
    }
    eb[(P, 1)] = l / p.ixx;
    eb[(P, 3)] = -l / p.ixx;
    eb[(Q, 0)] = -l / p.iyy;
    eb[(Q, 2)] = l / p.iyy;
    for (i, s) in [-1.0, 1.0, -1.0, 1.0].iter().enumerate() {
        eb[(R, i)] = s * c / p.izz;
    }
    // The gyroscopic term: dp/dF_i = q Im dOmega_r/dF_i / Ixx, zero at q = 0.
    check_close_matrix(&b, &eb, "B");
}

#[test]
fn jacobians_at_a_tilted_spinning_state_match_hand_derived_entries() {
    let p = Params::noise_free();
    let mut s = State::hover(1.0, 2.0, 40.0, 1.0);
    let (phi, theta, psi) = (0.3, -0.2, 1.0);
    let (u, v, w, pr, q, r) = (1.0, -0.5, 0.3, 0.4, -0.3, 0.2);
    s.x[PHI] = phi;
    s.x[THETA] = theta;
    s.x[PSI] = psi;
    s.x[U] = u;
    s.x[V] = v;
    s.x[W] = w;
    s.x[P] = pr;
    s.x[Q] = q;
    s.x[R] = r;
    let f = MANOEUVRE_THRUST;
    let (a, b) = jacobians(&p, &s, &f).unwrap();
    let g = p.gravity;
    let om: Vec<f64> = f.iter().map(|fi| (fi / p.thrust_coefficient).sqrt()).collect();
    let omega_r = -om[0] + om[1] - om[2] + om[3];
    let d_omega = |i: usize| 1.0 / (2.0 * (p.thrust_coefficient * f[i]).sqrt());
    let entries: Vec<((usize, usize), f64, &str)> = vec![
        ((U, THETA), -g * theta.cos(), "du/dtheta"),
        ((U, V), r, "du/dv"),
        ((U, W), -q, "du/dw"),
        ((U, Q), -w, "du/dq"),
        ((U, R), v, "du/dr"),
        ((V, PHI), g * phi.cos() * theta.cos(), "dv/dphi"),
        ((V, THETA), -g * phi.sin() * theta.sin(), "dv/dtheta"),
        ((V, P), w, "dv/dp"),
        ((W, PHI), -g * theta.cos() * phi.sin(), "dw/dphi"),
        ((W, THETA), -g * theta.sin() * phi.cos(), "dw/dtheta"),
        (
            (P, Q),
            ((p.iyy - p.izz) * r + p.rotor_inertia * omega_r) / p.ixx,
            "dp/dq",
        ),
        ((P, R), (p.iyy - p.izz) * q / p.ixx, "dp/dr"),
        (
            (Q, P),
            ((p.izz - p.ixx) * r - p.rotor_inertia * omega_r) / p.iyy,
            "dq/dp",
        ),
        ((R, P), (p.ixx - p.iyy) * q / p.izz, "dr/dp"),
        ((THETA, PHI), -phi.sin() * q - phi.cos() * r, "dtheta/dphi"),
        (
            (PSI, THETA),
            (phi.sin() * q + phi.cos() * r) * theta.sin() / theta.cos().powi(2),
            "dpsi/dtheta",
        ),
        ((PHI, Q), phi.sin() * theta.tan(), "dphi/dq"),
        ((X, U), theta.cos() * psi.cos(), "dx/du"),
        ((Z, U), -theta.sin(), "dz/du"),
    ];
    for ((i, j), want, name) in entries {
        assert!(
            rel_close(a[(i, j)], want, 1e-6, 1e-8),
            "{name}: numeric {} vs {want}",
            a[(i, j)]
        );
    }
    let l = p.arm_length;
    let im = p.rotor_inertia;
    let input_entries = [
        ((W, 0), -1.0 / p.mass, "dw/dF1"),
        ((P, 1), (l + q * im * d_omega(1)) / p.ixx, "dp/dF2"),
        ((P, 0), (-q * im * d_omega(0)) / p.ixx, "dp/dF1"),
        ((Q, 2), (l + pr * im * d_omega(2)) / p.iyy, "dq/dF3"),
        ((R, 3), p.yaw_coefficient / p.izz, "dr/dF4"),
    ];
    for ((i, j), want, name) in input_entries {
        assert!(
            rel_close(b[(i, j)], want, 1e-6, 1e-8),
            "{name}: numeric {} vs {want}",
            b[(i, j)]
        );
    }
}

#[test]
fn linearisation_refuses_points_outside_the_differentiable_region() {
    let p = Params::noise_free();
    let s = State::hover(0.0, 0.0, 50.0, 0.0);
    assert!(matches!(
        jacobians(&p, &s, &[0.0, 2.0, 2.0, 2.0]),
        Err(PlantError::LinearisationPoint { .. })
    ));
    assert!(matches!(
        jacobians(&p, &s, &[2.0, p.max_thrust, 2.0, 2.0]),
        Err(PlantError::LinearisationPoint { .. })
    ));
}

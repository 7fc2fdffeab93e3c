//! Linearisation ΔẊ = J_X ΔX + J_U ΔU (paper eq. 17) about any state and input: by central
//! differences ([`jacobians`], what the stability analysis uses), and exactly ([`exact_jacobians`],
//! differentiated by hand term by term, for what needs derivatives without truncation error, such
//! as an FMU's directional derivatives).
//!
//! The two are each other's check: a derivation error in the exact one shows as a disagreement far
//! above the central differences' O(δ²) error (tests/jacobians.rs, at hover, tilted and spinning
//! states, with and without the gyroscopic term).

use nalgebra::{Matrix3, SMatrix, Vector3};

use crate::PlantError;
use crate::dynamics::derivatives;
use crate::params::Params;
use crate::state::{N_INPUTS, N_STATES, P, PHI, PSI, Q, R, State, THETA, U, V, W};

/// State Jacobian ∂ẋ/∂x.
pub type StateJacobian = SMatrix<f64, N_STATES, N_STATES>;
/// Input Jacobian ∂ẋ/∂F (rotor thrusts).
pub type InputJacobian = SMatrix<f64, N_STATES, N_INPUTS>;

/// Relative step of the central differences: about the cube root of machine epsilon, which balances
/// truncation (O(δ²)) against rounding (O(ε/δ)).
const REL_STEP: f64 = 6e-6;

/// Jacobians of the unsaturated, disturbance-free dynamics at `state` and rotor thrusts `thrust`.
///
/// Every thrust must lie strictly inside (0, F_max): the saturation has no derivative at its corners,
/// and the rotor speed sqrt(F/k_f) of the gyroscopic term has an infinite one at F = 0.
pub fn jacobians(
    params: &Params,
    state: &State,
    thrust: &[f64; N_INPUTS],
) -> Result<(StateJacobian, InputJacobian), PlantError> {
    check_point(params, state, thrust)?;
    let x0 = state.x;
    let mut jx = StateJacobian::zeros();
    for j in 0..N_STATES {
        let d = REL_STEP * x0[j].abs().max(1.0);
        let (mut xp, mut xm) = (x0, x0);
        xp[j] += d;
        xm[j] -= d;
        let col = (derivatives(params, &xp, thrust, 0.0) - derivatives(params, &xm, thrust, 0.0)) / (2.0 * d);
        jx.set_column(j, &col);
    }
    let mut ju = InputJacobian::zeros();
    for j in 0..N_INPUTS {
        let d = REL_STEP * thrust[j].abs().max(1.0);
        let (mut fp, mut fm) = (*thrust, *thrust);
        fp[j] += d;
        fm[j] -= d;
        let col = (derivatives(params, &x0, &fp, 0.0) - derivatives(params, &x0, &fm, 0.0)) / (2.0 * d);
        ju.set_column(j, &col);
    }
    Ok((jx, ju))
}

/// Where the dynamics are differentiable: valid parameters, a finite state away from θ = ±90°, every
/// thrust strictly inside (0, F_max).
fn check_point(params: &Params, state: &State, thrust: &[f64; N_INPUTS]) -> Result<(), PlantError> {
    params.validate()?;

    if !state.is_finite() || state.x[THETA].cos().abs() < 1e-3 {
        return Err(PlantError::LinearisationPoint {
            reason: "the state is not finite or too close to θ = ±90°".into(),
        });
    }
    for (i, f) in thrust.iter().enumerate() {
        let margin = REL_STEP * f.abs().max(1.0);
        if !(f.is_finite() && *f > margin && *f < params.max_thrust - margin) {
            return Err(PlantError::LinearisationPoint {
                reason: format!("rotor {} thrust {f} N is not strictly inside (0, F_max)", i + 1),
            });
        }
    }
    Ok(())
}

/// The Jacobians of [`jacobians`] (unsaturated, disturbance-free dynamics), exact: each entry is the
/// derivative of one term of [`crate::dynamics::derivatives`], written out.
pub fn exact_jacobians(
    params: &Params,
    state: &State,
    thrust: &[f64; N_INPUTS],
) -> Result<(StateJacobian, InputJacobian), PlantError> {
    check_point(params, state, thrust)?;
    Ok(exact_at(params, state, thrust, [true; N_INPUTS]))
}

/// The Jacobians of the dynamics as a plant applies them, through the saturation of the commands:
/// the derivatives [`crate::Plant::derivative`] has at `state` and rotor commands `command` with
/// the disturbance held. A rotor commanded outside [0, F_max] is saturated, so its column of ∂ẋ/∂F
/// is zero; one commanded exactly at 0 or F_max sits on a corner of the saturation, where the
/// derivative does not exist, and is refused, as are non-finite commands and states at θ = ±90°.
pub fn saturated_jacobians(
    params: &Params,
    state: &State,
    command: &[f64; N_INPUTS],
) -> Result<(StateJacobian, InputJacobian), PlantError> {
    params.validate()?;
    if !state.is_finite() || state.x[THETA].cos().abs() < 1e-3 {
        return Err(PlantError::LinearisationPoint {
            reason: "the state is not finite or too close to θ = ±90°".into(),
        });
    }
    let mut inside = [true; N_INPUTS];
    for (i, f) in command.iter().enumerate() {
        if !f.is_finite() || *f == 0.0 || *f == params.max_thrust {
            return Err(PlantError::LinearisationPoint {
                reason: format!(
                    "rotor {} command {f} N is not finite or on a corner of the saturation [0, F_max]",
                    i + 1
                ),
            });
        }
        inside[i] = *f > 0.0 && *f < params.max_thrust;
    }
    let applied = crate::dynamics::saturate(params, command);
    Ok(exact_at(params, state, &applied, inside))
}

/// The exact state Jacobian ∂ẋ/∂x at `x` with the thrusts `applied` held (already saturated, each in
/// [0, F_max]), without any check: what a filter linearises its prediction with at every step, where
/// a refusal would leave it with no covariance and the input columns are not needed (so a rotor at
/// F = 0, whose speed derivative is infinite, is harmless here).
pub fn state_jacobian(
    params: &Params,
    x: &crate::state::StateVector,
    applied: &[f64; N_INPUTS],
) -> StateJacobian {
    exact_at(params, &State { x: *x }, applied, [false; N_INPUTS]).0
}

/// The exact Jacobians at applied thrusts `thrust` (each in [0, F_max]); the column of ∂ẋ/∂F of a
/// rotor with `columns[j]` false is left zero (a saturated rotor, whose speed derivative may be
/// infinite at F = 0).
fn exact_at(
    params: &Params,
    state: &State,
    thrust: &[f64; N_INPUTS],
    columns: [bool; N_INPUTS],
) -> (StateJacobian, InputJacobian) {
    let x = &state.x;
    let (u, v, w) = (x[U], x[V], x[W]);
    let (p, q, r) = (x[P], x[Q], x[R]);
    let g = params.gravity;
    let (sf, cf) = x[PHI].sin_cos();
    let (st, ct) = x[THETA].sin_cos();
    let (sp, cp) = x[PSI].sin_cos();
    let vel = Vector3::new(u, v, w);
    let mut a = StateJacobian::zeros();

    // Position rates R(φ, θ, ψ)·(u, v, w): the rotation's columns, and its angle derivatives times
    // the velocity.
    let rot = crate::dynamics::rotation((sf, cf), (st, ct), (sp, cp));
    let d_phi = Matrix3::new(
        0.0,
        cf * st * cp + sf * sp,
        -sf * st * cp + cf * sp,
        0.0,
        cf * st * sp - sf * cp,
        -sf * st * sp - cf * cp,
        0.0,
        cf * ct,
        -sf * ct,
    );
    let d_theta = Matrix3::new(
        -st * cp,
        sf * ct * cp,
        cf * ct * cp,
        -st * sp,
        sf * ct * sp,
        cf * ct * sp,
        -ct,
        -sf * st,
        -cf * st,
    );
    let d_psi = Matrix3::new(
        -ct * sp,
        -sf * st * sp - cf * cp,
        -cf * st * sp + sf * cp,
        ct * cp,
        sf * st * cp - cf * sp,
        cf * st * cp + sf * sp,
        0.0,
        0.0,
        0.0,
    );
    for i in 0..3 {
        for j in 0..3 {
            a[(i, U + j)] = rot[(i, j)];
        }
    }
    for (col, m) in [(PHI, d_phi), (THETA, d_theta), (PSI, d_psi)] {
        let d = m * vel;
        for i in 0..3 {
            a[(i, col)] = d[i];
        }
    }

    // Body velocities (eqs. 8–10).
    a[(U, V)] = r;
    a[(U, W)] = -q;
    a[(U, THETA)] = -g * ct;
    a[(U, Q)] = -w;
    a[(U, R)] = v;
    a[(V, U)] = -r;
    a[(V, W)] = p;
    a[(V, PHI)] = g * cf * ct;
    a[(V, THETA)] = -g * sf * st;
    a[(V, P)] = w;
    a[(V, R)] = -u;
    a[(W, U)] = q;
    a[(W, V)] = -p;
    a[(W, PHI)] = -g * ct * sf;
    a[(W, THETA)] = -g * st * cf;
    a[(W, P)] = -v;
    a[(W, Q)] = u;

    // Euler-angle rates (the inverse of eq. 1).
    let s = sf * q + cf * r;
    let s_phi = cf * q - sf * r;
    let tan = st / ct;
    a[(PHI, P)] = 1.0;
    a[(PHI, Q)] = sf * tan;
    a[(PHI, R)] = cf * tan;
    a[(PHI, PHI)] = s_phi * tan;
    a[(PHI, THETA)] = s / (ct * ct);
    a[(THETA, Q)] = cf;
    a[(THETA, R)] = -sf;
    a[(THETA, PHI)] = -sf * q - cf * r;
    a[(PSI, Q)] = sf / ct;
    a[(PSI, R)] = cf / ct;
    a[(PSI, PHI)] = s_phi / ct;
    a[(PSI, THETA)] = s * st / (ct * ct);

    // Body rates (eqs. 11–14), the gyroscopic term with the residual rotor speed Ω_r(F).
    let (ixx, iyy, izz, jr) = (params.ixx, params.iyy, params.izz, params.rotor_inertia);
    let (omega_r, d_omega) = if params.gyroscopic {
        let speeds = crate::dynamics::rotor_speeds(params, thrust);
        let sign = [-1.0, 1.0, -1.0, 1.0];
        (
            crate::dynamics::residual_rotor_speed(params, thrust),
            std::array::from_fn::<f64, N_INPUTS, _>(|j| {
                sign[j] / (2.0 * params.thrust_coefficient * speeds[j])
            }),
        )
    } else {
        (0.0, [0.0; N_INPUTS])
    };
    a[(P, Q)] = ((iyy - izz) * r + jr * omega_r) / ixx;
    a[(P, R)] = (iyy - izz) * q / ixx;
    a[(Q, P)] = ((izz - ixx) * r - jr * omega_r) / iyy;
    a[(Q, R)] = (izz - ixx) * p / iyy;
    a[(R, P)] = (ixx - iyy) * q / izz;
    a[(R, Q)] = (ixx - iyy) * p / izz;

    // Inputs: the wrench of eq. (7) is linear in F (its columns are the mix of unit thrusts).
    let mut b = InputJacobian::zeros();
    for j in (0..N_INPUTS).filter(|j| columns[*j]) {
        let mut e = [0.0; N_INPUTS];
        e[j] = 1.0;
        let m = crate::dynamics::mix(params, &e);
        b[(W, j)] = -m.thrust / params.mass;
        b[(P, j)] = (m.roll + q * jr * d_omega[j]) / ixx;
        b[(Q, j)] = (m.pitch - p * jr * d_omega[j]) / iyy;
        b[(R, j)] = m.yaw / izz;
    }
    (a, b)
}

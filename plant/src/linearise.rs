//! Linearisation ΔẊ = J_X ΔX + J_U ΔU (paper eq. 17) about any state and input, by central differences.
//!
//! Central differences rather than hand-derived formulas: the model has a dozen coupled trigonometric
//! terms, and one derivation error would silently corrupt every stability result built on it. The
//! tests check the numeric Jacobians against hand-derived entries instead.

use nalgebra::SMatrix;

use crate::PlantError;
use crate::dynamics::derivatives;
use crate::params::Params;
use crate::state::{N_INPUTS, N_STATES, State, THETA};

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

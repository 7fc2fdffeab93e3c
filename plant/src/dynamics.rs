//! The equations of motion: the paper's eqs. (1)–(14), as a pure function of state and input.

use nalgebra::{Matrix3, Vector3};

use crate::params::Params;
use crate::state::{N_INPUTS, P, PHI, PSI, Q, R, StateVector, THETA, U, V, W};

/// The generalised forces of eq. (7): roll, pitch and yaw torques (N·m) and total thrust (N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    /// u_φ = l (F2 − F4), N·m (eq. 2).
    pub roll: f64,
    /// u_θ = l (F3 − F1), N·m (eq. 3).
    pub pitch: f64,
    /// u_ψ = c (F2 − F1 + F4 − F3), N·m (eq. 4).
    pub yaw: f64,
    /// u_T = F1 + F2 + F3 + F4, N.
    pub thrust: f64,
}

/// Eq. (7): rotor thrusts to generalised forces.
pub fn mix(params: &Params, f: &[f64; N_INPUTS]) -> Wrench {
    let l = params.arm_length;
    let c = params.yaw_coefficient;
    Wrench {
        roll: l * (f[1] - f[3]),
        pitch: l * (f[2] - f[0]),
        yaw: c * (f[1] - f[0] + f[3] - f[2]),
        thrust: f[0] + f[1] + f[2] + f[3],
    }
}

/// Rotor thrusts clamped to the actuator range [0, F_max].
pub fn saturate(params: &Params, f: &[f64; N_INPUTS]) -> [f64; N_INPUTS] {
    f.map(|fi| fi.clamp(0.0, params.max_thrust))
}

/// Rotor speeds Ω_i = sqrt(F_i / k_f), rad/s, for thrusts already in [0, F_max].
pub fn rotor_speeds(params: &Params, f: &[f64; N_INPUTS]) -> [f64; N_INPUTS] {
    f.map(|fi| (fi.max(0.0) / params.thrust_coefficient).sqrt())
}

/// Residual rotor speed Ω_r = Σ (−1)^i Ω_i of eq. (14) (rotors 2 and 4 counted positive), rad/s.
pub fn residual_rotor_speed(params: &Params, f: &[f64; N_INPUTS]) -> f64 {
    let w = rotor_speeds(params, f);
    -w[0] + w[1] - w[2] + w[3]
}

/// Body-to-earth rotation R = Rz(ψ)·Ry(θ)·Rx(φ) (ZYX Euler angles).
pub fn body_to_earth(phi: f64, theta: f64, psi: f64) -> Matrix3<f64> {
    rotation(phi.sin_cos(), theta.sin_cos(), psi.sin_cos())
}

/// The rotation from the sines and cosines, which the derivative function has already.
pub(crate) fn rotation((sf, cf): (f64, f64), (st, ct): (f64, f64), (sp, cp): (f64, f64)) -> Matrix3<f64> {
    Matrix3::new(
        ct * cp,
        sf * st * cp - cf * sp,
        cf * st * cp + sf * sp,
        ct * sp,
        sf * st * sp + cf * cp,
        cf * st * sp - sf * cp,
        -st,
        sf * ct,
        cf * ct,
    )
}

/// State derivative for thrusts `f` (used as given: saturate first, see [`saturate`]) and a roll
/// disturbance `roll_disturbance` expressed as an angular acceleration (rad/s²).
///
/// Translational: eqs. (8)–(10) in the body frame, position rates by the body-to-earth rotation.
/// Rotational: eqs. (11)–(13) with the torques of eq. (7) and the gyroscopic term of eq. (14).
/// Euler-angle rates: the inverse of eq. (1), singular at θ = ±90° (the caller checks).
pub fn derivatives(
    params: &Params,
    x: &StateVector,
    f: &[f64; N_INPUTS],
    roll_disturbance: f64,
) -> StateVector {
    derivatives_with(params, x, &Actuation::new(params, f), roll_disturbance)
}

/// What the rotor thrusts do, computed once per step: the integrator holds the thrusts constant over
/// a step, and the four square roots of the rotor speeds are the costliest part of the derivative.
#[derive(Debug, Clone, Copy)]
pub struct Actuation {
    wrench: Wrench,
    omega_r: f64,
    /// Drag's inputs, when drag acts (`None` keeps the paper's equations, bit for bit).
    air: Option<Air>,
}

/// What drag needs besides the state: the rotor speeds (as the sums the drag model uses) and the
/// wind.
#[derive(Debug, Clone, Copy)]
pub struct Air {
    /// The air's velocity, NED, m/s.
    pub wind: [f64; 3],
    /// Σ Ω_i, rad/s.
    sum: f64,
    /// Σ Ω_i r_i (body x, y; the hubs lie in z = 0), m·rad/s.
    moment_arm: [f64; 2],
    /// Ω1 + Ω3 (the rotors on the x axis) and Ω2 + Ω4 (on the y axis), rad/s.
    pairs: [f64; 2],
}

impl Air {
    /// The drag inputs of rotors at `omega` in `wind`.
    pub fn new(params: &Params, omega: [f64; N_INPUTS], wind: [f64; 3]) -> Self {
        let l = params.arm_length;
        Self {
            wind,
            sum: omega[0] + omega[1] + omega[2] + omega[3],
            // Hubs: 1 rear (−l, 0), 2 left (0, −l), 3 front (l, 0), 4 right (0, l).
            moment_arm: [l * (omega[2] - omega[0]), l * (omega[3] - omega[1])],
            pairs: [omega[0] + omega[2], omega[1] + omega[3]],
        }
    }
}

impl Actuation {
    /// The wrench of eq. (7) and the residual rotor speed of eq. (14) for thrusts `f`.
    pub fn new(params: &Params, f: &[f64; N_INPUTS]) -> Self {
        let omega_r = if params.gyroscopic {
            residual_rotor_speed(params, f)
        } else {
            0.0
        };
        Self {
            wrench: mix(params, f),
            omega_r,
            air: None,
        }
    }

    /// The actuation of rotors turning at `omega` (their thrusts `f` = k_f Ω², already limited),
    /// in `wind` (NED, m/s): the gyroscopic term from these speeds, drag when the airframe has any.
    pub fn with_rotors(params: &Params, f: &[f64; N_INPUTS], omega: [f64; N_INPUTS], wind: [f64; 3]) -> Self {
        let omega_r = if params.gyroscopic {
            -omega[0] + omega[1] - omega[2] + omega[3]
        } else {
            0.0
        };
        Self {
            wrench: mix(params, f),
            omega_r,
            air: params.has_drag().then(|| Air::new(params, omega, wind)),
        }
    }
}

/// Drag's force (body frame, N) and moment (body frame, N·m): the frame's parasitic drag
/// −|v_a| diag(c) v_a and each rotor's H_i = −Ω_i K v_i at its hub, K = diag(k_d, k_d, k_z),
/// v_i = v_a + ω × r_i, with its moment r_i × H_i (the model of [`Params::rotor_drag`]).
///
/// The four rotors are summed in closed form (exactly, not approximately): with S = Σ Ω_i and
/// c = Σ Ω_i r_i, Σ H_i = −K (S v_a + ω × c), and for hubs on the body axes at distance l,
/// Σ r_i × H_i = −c × (K v_a) − l² (k_z p (Ω2 + Ω4), k_z q (Ω1 + Ω3), k_d r S). That is a third
/// of the work of the sum over hubs, on every derivative evaluation.
#[inline]
pub fn drag(params: &Params, rot: &Matrix3<f64>, x: &StateVector, air: &Air) -> (Vector3<f64>, Vector3<f64>) {
    let wind_body = rot.tr_mul(&Vector3::from(air.wind));
    let va = Vector3::new(x[U] - wind_body.x, x[V] - wind_body.y, x[W] - wind_body.z);
    let speed = va.norm();
    let (kd, kz) = (params.rotor_drag, params.rotor_inflow);
    let (p, q, r) = (x[P], x[Q], x[R]);
    let [cx, cy] = air.moment_arm;
    // ω × c with c = (cx, cy, 0).
    let wc = Vector3::new(-r * cy, r * cx, p * cy - q * cx);
    let force = Vector3::new(
        -speed * params.drag_x * va.x - kd * (air.sum * va.x + wc.x),
        -speed * params.drag_y * va.y - kd * (air.sum * va.y + wc.y),
        -speed * params.drag_z * va.z - kz * (air.sum * va.z + wc.z),
    );
    // c × (K v_a) with c = (cx, cy, 0).
    let (kvx, kvy, kvz) = (kd * va.x, kd * va.y, kz * va.z);
    let l2 = params.arm_length * params.arm_length;
    let moment = Vector3::new(
        -(cy * kvz) - l2 * kz * p * air.pairs[1],
        -(-cx * kvz) - l2 * kz * q * air.pairs[0],
        -(cx * kvy - cy * kvx) - l2 * kd * r * air.sum,
    );
    (force, moment)
}

/// [`derivatives`] with the actuation precomputed.
pub fn derivatives_with(
    params: &Params,
    x: &StateVector,
    act: &Actuation,
    roll_disturbance: f64,
) -> StateVector {
    let (u, v, w) = (x[U], x[V], x[W]);
    let (p, q, r) = (x[P], x[Q], x[R]);
    let g = params.gravity;
    let (sf, cf) = x[PHI].sin_cos();
    let (st, ct) = x[THETA].sin_cos();
    let wrench = act.wrench;
    let (d_phi, d_theta) = (
        q * params.rotor_inertia * act.omega_r,
        -p * params.rotor_inertia * act.omega_r,
    );

    let mut dx = StateVector::zeros();
    let rot = rotation((sf, cf), (st, ct), x[PSI].sin_cos());
    let pos_rate = rot * Vector3::new(u, v, w);
    dx[0] = pos_rate[0];
    dx[1] = pos_rate[1];
    dx[2] = pos_rate[2];
    dx[U] = r * v - q * w - g * st;
    dx[V] = p * w - r * u + g * sf * ct;
    dx[W] = q * u - p * v + g * ct * cf - wrench.thrust / params.mass;
    dx[PHI] = p + (sf * q + cf * r) * st / ct;
    dx[THETA] = cf * q - sf * r;
    dx[PSI] = (sf * q + cf * r) / ct;
    dx[P] = ((params.iyy - params.izz) * q * r + wrench.roll + d_phi) / params.ixx + roll_disturbance;
    dx[Q] = ((params.izz - params.ixx) * p * r + wrench.pitch + d_theta) / params.iyy;
    dx[R] = ((params.ixx - params.iyy) * p * q + wrench.yaw) / params.izz;
    if let Some(air) = &act.air {
        let (force, moment) = drag(params, &rot, x, air);
        dx[U] += force.x / params.mass;
        dx[V] += force.y / params.mass;
        dx[W] += force.z / params.mass;
        dx[P] += moment.x / params.ixx;
        dx[Q] += moment.y / params.iyy;
        dx[R] += moment.z / params.izz;
    }
    dx
}

/// One classical RK4 step of length `h` whose actuation changes within it: `acts` at its start,
/// middle and end (rotors with lag, a gust), the roll disturbance held.
pub fn rk4_step_varying(
    params: &Params,
    x: &StateVector,
    acts: &[Actuation; 3],
    roll_disturbance: f64,
    h: f64,
) -> StateVector {
    let k1 = derivatives_with(params, x, &acts[0], roll_disturbance);
    let k2 = derivatives_with(params, &(x + k1 * (h / 2.0)), &acts[1], roll_disturbance);
    let k3 = derivatives_with(params, &(x + k2 * (h / 2.0)), &acts[1], roll_disturbance);
    let k4 = derivatives_with(params, &(x + k3 * h), &acts[2], roll_disturbance);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// One classical RK4 step of length `h` with the input held constant.
pub fn rk4_step(
    params: &Params,
    x: &StateVector,
    f: &[f64; N_INPUTS],
    roll_disturbance: f64,
    h: f64,
) -> StateVector {
    rk4_step_with(params, x, &Actuation::new(params, f), roll_disturbance, h)
}

/// [`rk4_step`] with the actuation precomputed.
pub fn rk4_step_with(
    params: &Params,
    x: &StateVector,
    act: &Actuation,
    roll_disturbance: f64,
    h: f64,
) -> StateVector {
    let k1 = derivatives_with(params, x, act, roll_disturbance);
    let k2 = derivatives_with(params, &(x + k1 * (h / 2.0)), act, roll_disturbance);
    let k3 = derivatives_with(params, &(x + k2 * (h / 2.0)), act, roll_disturbance);
    let k4 = derivatives_with(params, &(x + k3 * h), act, roll_disturbance);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// Hover trim: the rotor thrusts that hold a level, resting quadcopter in equilibrium at any yaw
/// (all four equal to m·g/4; yaw only rotates the frame).
pub fn hover_trim(params: &Params) -> [f64; N_INPUTS] {
    [params.hover_thrust_per_rotor(); N_INPUTS]
}

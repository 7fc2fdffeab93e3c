//! The quadcopter as a filtering model: the plant's RK4 as the process model, its sensors as the
//! measurement model, and the adapters between `plant::Measurement` and the filters' vectors.

use plant::state::{N_STATES, P, PHI, PSI, Q, R, THETA, X, Y, Z};
use plant::{Measurement, Params, State, rk4_step};

use crate::model::Model;

/// Measurement layout: φ, θ, ψ, p, q, r, h, x, y, z.
pub const MEAS_DIM: usize = 10;

/// The plant as a model for the filters.
#[derive(Debug, Clone)]
pub struct QuadModel {
    params: Params,
    h: f64,
    q: [f64; N_STATES],
    r: [f64; MEAS_DIM],
    /// A constant roll angular acceleration the model adds (an estimated bias), rad/s².
    roll_bias: f64,
}

impl QuadModel {
    /// The model of `params`' plant stepped at period `h`. The process noise is our choice (see the
    /// body), at least the roll disturbance's per-step effect on p (σ·h); the measurement noise is the
    /// plant's sensor noise (floored so that a noise-free sensor does not give an infinite weight).
    pub fn new(params: &Params, h: f64) -> Self {
        let dist = (params.disturbance_std * h).max(1e-5);
        // Per-step process noise, our choice, tuned on the noisy step experiment (attitude RMSE and
        // jitter with the GF): position 1e-3 m, velocity 1e-3 m/s, attitude 3e-5 rad, rates 1e-3 rad/s
        // (with 1e-4 m on position the GF's position estimate drifted 0.76 m RMS on the spiral).
        // Smaller values let a 40-individual population collapse onto a drifting prior (attitude RMSE
        // then exceeds the raw sensor's); larger ones pass the noise through.
        let (qp, qv, qa, qr) = (1e-3, 1e-3, 3e-5, 1e-3);
        let mut q = [qp; N_STATES];
        q[plant::state::U] = qv;
        q[plant::state::V] = qv;
        q[plant::state::W] = qv;
        q[PHI] = qa;
        q[THETA] = qa;
        q[PSI] = qa;
        q[P] = dist.max(qr);
        q[Q] = qr;
        q[R] = qr;
        let r = measurement_noise(params);
        Self {
            params: params.clone(),
            h,
            q,
            r,
            roll_bias: 0.0,
        }
    }

    /// Propagates with `mass` and a constant roll angular acceleration `roll_bias` from now on (a
    /// parameter estimator's latest estimates); a mass that is not finite and positive, or a bias
    /// that is not finite, is ignored.
    pub fn set_parameters(&mut self, mass: f64, roll_bias: f64) {
        if mass.is_finite() && mass > 0.0 {
            self.params.mass = mass;
        }
        if roll_bias.is_finite() {
            self.roll_bias = roll_bias;
        }
    }

    /// The same model with the process noise of the body velocities (u, v, w) set to `std` per
    /// step: what a filter whose model may be wrong (a mass it is still estimating) needs to
    /// follow an acceleration its model does not predict.
    pub fn with_velocity_noise(mut self, std: f64) -> Self {
        for i in [plant::state::U, plant::state::V, plant::state::W] {
            self.q[i] = std;
        }
        self
    }

    /// The same model with the process noise of a consistent filter: the delayed EKF's shape
    /// (white accelerations on velocities and rates, the roll disturbance on p, none on position)
    /// with white accelerations of `accel` m/s² per √Hz on the body velocities.
    pub fn with_consistent_noise(mut self, accel: f64) -> Self {
        let cfg = crate::EkfConfig {
            accel_noise: accel,
            ..crate::EkfConfig::default()
        };
        let qd = crate::ekf::process_noise(&self.params, self.h, &cfg);
        for (q, v) in self.q.iter_mut().zip(qd) {
            *q = v.sqrt();
        }
        self
    }

    /// The model's parameters (mass as last set).
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The period the model steps, s.
    pub fn period(&self) -> f64 {
        self.h
    }
}

impl Model for QuadModel {
    fn state_dim(&self) -> usize {
        N_STATES
    }
    fn meas_dim(&self) -> usize {
        MEAS_DIM
    }
    fn propagate(&self, _k: u64, x: &mut [f64], u: &[f64]) {
        let mut s = plant::StateVector::from_column_slice(x);
        let f = [u[0], u[1], u[2], u[3]];
        let n = (self.h / self.params.max_internal_step).ceil().max(1.0);
        for _ in 0..n as usize {
            s = rk4_step(&self.params, &s, &f, self.roll_bias, self.h / n);
        }
        x.copy_from_slice(s.as_slice());
    }
    fn measure(&self, x: &[f64], z: &mut [f64]) {
        z.copy_from_slice(&[
            x[PHI], x[THETA], x[PSI], x[P], x[Q], x[R], -x[Z], x[X], x[Y], x[Z],
        ]);
    }
    fn q_std(&self) -> &[f64] {
        &self.q
    }
    fn r_std(&self) -> &[f64] {
        &self.r
    }
    // The mass and roll bias a parameter estimator sets (`set_parameters`).
    fn save(&self, w: &mut crate::snapshot::Writer) {
        w.f64s(&[self.params.mass, self.roll_bias]);
    }
    fn load(&mut self, r: &mut crate::snapshot::Reader<'_>) -> Result<(), crate::snapshot::SnapshotError> {
        let mut v = [0.0; 2];
        r.f64s("model parameters", &mut v)?;
        self.params.mass = v[0];
        self.roll_bias = v[1];
        Ok(())
    }
}

/// The sensors' standard deviations in the measurement layout (φ, θ, ψ, p, q, r, h, x, y, z),
/// floored so that a noise-free sensor does not get an infinite weight.
pub fn measurement_noise(params: &Params) -> [f64; MEAS_DIM] {
    let (a, g, hn, pn) = (
        params.noise_attitude,
        params.noise_rates,
        params.noise_altitude,
        params.noise_position,
    );
    [a, a, a, g, g, g, hn, pn, pn, pn].map(|s: f64| s.max(1e-6))
}

/// Writes a measurement into the filters' vector and presence mask.
pub fn to_vector(m: &Measurement, z: &mut [f64; MEAS_DIM], present: &mut [bool; MEAS_DIM]) {
    let put =
        |z: &mut [f64; MEAS_DIM], p: &mut [bool; MEAS_DIM], at: usize, v: Option<&[f64]>, len: usize| {
            for k in 0..len {
                p[at + k] = v.is_some();
                if let Some(v) = v {
                    z[at + k] = v[k];
                }
            }
        };
    put(z, present, 0, m.attitude.as_ref().map(|a| &a[..]), 3);
    put(z, present, 3, m.rates.as_ref().map(|a| &a[..]), 3);
    put(z, present, 6, m.altitude.as_ref().map(std::slice::from_ref), 1);
    put(z, present, 7, m.position.as_ref().map(|a| &a[..]), 3);
}

/// A state from the filters' vector.
pub fn to_state(x: &[f64]) -> State {
    State {
        x: plant::StateVector::from_column_slice(x),
    }
}

/// The altitude channel alone as a linear model: state (h, ḣ), input the vertical acceleration,
/// measurement h. The linear Kalman filter of the paper's "height and vertical velocity".
#[derive(Debug, Clone)]
pub struct AltitudeModel {
    h: f64,
    q: [f64; 2],
    r: [f64; 1],
}

impl AltitudeModel {
    /// At period `h` with the plant's altitude noise.
    pub fn new(params: &Params, h: f64) -> Self {
        Self {
            h,
            q: [1e-6, 1e-3],
            r: [params.noise_altitude.max(1e-6)],
        }
    }
}

impl Model for AltitudeModel {
    fn state_dim(&self) -> usize {
        2
    }
    fn meas_dim(&self) -> usize {
        1
    }
    fn propagate(&self, _k: u64, x: &mut [f64], u: &[f64]) {
        let a = u[0];
        x[0] += self.h * x[1] + 0.5 * self.h * self.h * a;
        x[1] += self.h * a;
    }
    fn measure(&self, x: &[f64], z: &mut [f64]) {
        z[0] = x[0];
    }
    fn q_std(&self) -> &[f64] {
        &self.q
    }
    fn r_std(&self) -> &[f64] {
        &self.r
    }
}

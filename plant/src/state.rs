//! The 12-element state vector and its layout.

use nalgebra::{SVector, Vector3};
use serde::{Deserialize, Serialize};

/// Number of states.
pub const N_STATES: usize = 12;
/// Number of inputs (rotor thrusts).
pub const N_INPUTS: usize = 4;

/// Index of x, north position in the earth frame (NED), m.
pub const X: usize = 0;
/// Index of y, east position, m.
pub const Y: usize = 1;
/// Index of z, down position, m (altitude h = −z).
pub const Z: usize = 2;
/// Index of u, body-frame velocity along x_B, m/s.
pub const U: usize = 3;
/// Index of v, body-frame velocity along y_B, m/s.
pub const V: usize = 4;
/// Index of w, body-frame velocity along z_B (down when level), m/s.
pub const W: usize = 5;
/// Index of φ, roll angle, rad.
pub const PHI: usize = 6;
/// Index of θ, pitch angle, rad.
pub const THETA: usize = 7;
/// Index of ψ, yaw angle, rad (not wrapped: it is continuous across ±π).
pub const PSI: usize = 8;
/// Index of p, body roll rate, rad/s.
pub const P: usize = 9;
/// Index of q, body pitch rate, rad/s.
pub const Q: usize = 10;
/// Index of r, body yaw rate, rad/s.
pub const R: usize = 11;

/// Names with units, in state order, for headers and reports.
pub const STATE_NAMES: [&str; N_STATES] = [
    "x [m]",
    "y [m]",
    "z [m]",
    "u [m/s]",
    "v [m/s]",
    "w [m/s]",
    "phi [rad]",
    "theta [rad]",
    "psi [rad]",
    "p [rad/s]",
    "q [rad/s]",
    "r [rad/s]",
];

/// The state as a plain vector: the integrator and the Jacobians work on the vector, users on the
/// named accessors.
pub type StateVector = SVector<f64, N_STATES>;

/// Rigid-body state: NED position, body velocity, ZYX Euler angles, body rates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// The components, laid out as the index constants of this module say.
    pub x: StateVector,
}

impl State {
    /// Level hover at rest: position (north, east), altitude h (m, up), yaw ψ (rad).
    pub fn hover(north: f64, east: f64, altitude: f64, yaw: f64) -> Self {
        let mut x = StateVector::zeros();
        x[X] = north;
        x[Y] = east;
        x[Z] = -altitude;
        x[PSI] = yaw;
        Self { x }
    }

    /// The state in the order of the FMU's initial-condition parameters (`initial.*`): north, east,
    /// altitude (up), φ, θ, ψ, u, v, w, p, q, r. One place for that layout, for the FMU and any host
    /// that sets it.
    pub fn initial_condition(&self) -> [f64; 12] {
        let x = &self.x;
        [
            x[X], x[Y], -x[Z], x[PHI], x[THETA], x[PSI], x[U], x[V], x[W], x[P], x[Q], x[R],
        ]
    }

    /// The state from the initial-condition order of [`State::initial_condition`].
    pub fn from_initial_condition(i: &[f64; 12]) -> Self {
        let mut s = Self::hover(i[0], i[1], i[2], i[5]);
        s.x[PHI] = i[3];
        s.x[THETA] = i[4];
        for k in 0..3 {
            s.x[U + k] = i[6 + k];
            s.x[P + k] = i[9 + k];
        }
        s
    }

    /// Position in the earth frame (NED), m.
    pub fn position(&self) -> Vector3<f64> {
        Vector3::new(self.x[X], self.x[Y], self.x[Z])
    }

    /// Altitude above the origin, m (h = −z).
    pub fn altitude(&self) -> f64 {
        -self.x[Z]
    }

    /// Body-frame velocity (u, v, w), m/s.
    pub fn body_velocity(&self) -> Vector3<f64> {
        Vector3::new(self.x[U], self.x[V], self.x[W])
    }

    /// Euler angles (φ, θ, ψ), rad.
    pub fn euler(&self) -> Vector3<f64> {
        Vector3::new(self.x[PHI], self.x[THETA], self.x[PSI])
    }

    /// Body rates (p, q, r), rad/s.
    pub fn rates(&self) -> Vector3<f64> {
        Vector3::new(self.x[P], self.x[Q], self.x[R])
    }

    /// True if every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x.iter().all(|v| v.is_finite())
    }
}

impl Default for State {
    fn default() -> Self {
        Self::hover(0.0, 0.0, 0.0, 0.0)
    }
}

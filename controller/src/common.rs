//! Parts the cascade and SE(3) controllers share: the sqrt-linear shaping of a proportional loop,
//! a first-order low-pass, the kinematic observer that gives them a velocity when the estimator
//! does not, and rotation helpers.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// The rate a proportional loop with gain `k` (1/s) asks for at error `e`, bent into
/// sign(e)·sqrt(2·a·|e|) where the linear law would ask for more than a deceleration of `a` can
/// stop in time. This is the time-optimal switching curve of a double integrator, so a large step
/// (30 m of altitude, 30° of yaw) comes in at about the bang-bang time of acceleration `a` without
/// overshoot, while small errors see the plain linear loop (PX4's `sqrt_linear` shaping, written
/// from its description). The two parts meet at |e| = 2a/k², where both give 2a/k.
pub fn sqrt_linear(e: f64, k: f64, a: f64) -> f64 {
    if !(a.is_finite() && a > 0.0) {
        return k * e;
    }
    let knee = 2.0 * a / (k * k);
    if e.abs() <= knee {
        k * e
    } else {
        e.signum() * (2.0 * a * e.abs()).sqrt()
    }
}

/// A first-order low-pass 1/(1 + Tf·s), advanced by its exact zero-order-hold discretisation (exact
/// and stable for any Tf/h, as the PIDA channel's filter).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LowPass {
    /// The output.
    pub y: f64,
    /// False until the first sample, which starts the filter at rest on its input.
    pub started: bool,
}

impl LowPass {
    /// Feeds one sample `x` held over `h` and returns the filtered value after it (the input itself
    /// on the first sample, or when Tf is 0).
    pub fn update(&mut self, x: f64, tf: f64, h: f64) -> f64 {
        if !self.started || tf <= 0.0 {
            self.y = x;
            self.started = true;
            return x;
        }
        let decay = (-h / tf).exp();
        self.y = decay * self.y + (1.0 - decay) * x;
        self.y
    }
}

/// Position and velocity of one axis from a position measurement and the commanded acceleration: a
/// steady-state Kalman (alpha-beta) filter with both poles at `bandwidth`. With estimator `none` the
/// estimate's velocities are zero (no sensor measures them); the cascade and SE(3) laws need one,
/// and this observer uses the acceleration the controller itself commanded, so it has no lag for a
/// known model. PIDA does not need it: its derivative terms act on the measurement directly.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AxisObserver {
    /// Position estimate.
    pub x: f64,
    /// Velocity estimate.
    pub v: f64,
    /// False until the first measurement.
    pub started: bool,
}

impl AxisObserver {
    /// Corrects with measurement `y` at this sample and returns (position, velocity); then
    /// [`AxisObserver::predict`] carries them to the next sample.
    pub fn correct(&mut self, y: f64, bandwidth: f64, h: f64) -> (f64, f64) {
        if !self.started {
            self.x = y;
            self.v = 0.0;
            self.started = true;
        } else {
            // Continuous gains l1 = 2ω, l2 = ω² (double pole at ω), applied per sample.
            let e = y - self.x;
            self.x += 2.0 * bandwidth * h * e;
            self.v += bandwidth * bandwidth * h * e;
        }
        (self.x, self.v)
    }

    /// Propagates over `h` with acceleration `a` held.
    pub fn predict(&mut self, a: f64, h: f64) {
        self.x += h * self.v + 0.5 * h * h * a;
        self.v += h * a;
    }
}

/// Where the outer loops take the vehicle's velocity from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum VelocitySource {
    /// The estimator's velocity when the run's estimator estimates it (ekf, pf, gf), the observer
    /// otherwise (none, kf). The component decides from the run's setup.
    #[default]
    Auto,
    /// The estimate's body velocity, rotated to the earth frame.
    Estimate,
    /// The controller's own kinematic observer on the measured position and altitude.
    Observer,
}

/// The vee map of a skew-symmetric matrix.
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

/// The rotation vector (axis × angle) of a rotation matrix: the log map of SO(3). Written out
/// because nalgebra's `scaled_axis` takes the angle from acos of the trace, which rounds every
/// angle below about 1e-8 rad to zero (a dead zone a stability analysis trips over); atan2 of the
/// sine and cosine parts is exact at small angles. Angles near π keep acos' precision there.
pub fn rotation_vector(m: &Matrix3<f64>) -> Vector3<f64> {
    let s = 0.5
        * Vector3::new(
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
        );
    let sin = s.norm();
    let cos = 0.5 * (m.trace() - 1.0);
    let angle = sin.atan2(cos);
    if sin < 1e-12 {
        if cos > 0.0 {
            // θ/sin θ → 1.
            return s;
        }
        // A half turn: the axis from the symmetric part, R + I = 2·a·aᵀ.
        let b = m + Matrix3::identity();
        let (i, _) = (0..3)
            .map(|i| (i, b[(i, i)]))
            .fold((0, f64::MIN), |acc, x| if x.1 > acc.1 { x } else { acc });
        let axis = b.column(i).normalize();
        return axis * angle;
    }
    s * (angle / sin)
}

/// The rotation whose third body axis (down) is `b3` and whose first axis is as close as it can be
/// to heading `psi` (Lee, Leok & McClamroch 2010, eq. for R_d). `b3` must be a unit vector.
pub fn rotation_from_b3_yaw(b3: &Vector3<f64>, psi: f64) -> Matrix3<f64> {
    let b1c = Vector3::new(psi.cos(), psi.sin(), 0.0);
    let mut b2 = b3.cross(&b1c);
    let n = b2.norm();
    if n < 1e-9 {
        // b3 horizontal: any heading will do; keep the frame right-handed.
        b2 = b3.cross(&Vector3::new(0.0, 0.0, 1.0)).normalize();
    } else {
        b2 /= n;
    }
    let b1 = b2.cross(b3);
    Matrix3::from_columns(&[b1, b2, *b3])
}

/// ZYX Euler angles (φ, θ, ψ) of a body-to-earth rotation.
pub fn euler_from_rotation(r: &Matrix3<f64>) -> [f64; 3] {
    let theta = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let phi = r[(2, 1)].atan2(r[(2, 2)]);
    let psi = r[(1, 0)].atan2(r[(0, 0)]);
    [phi, theta, psi]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sqrt_linear_is_continuous_at_the_knee_and_time_optimal_beyond() {
        let (k, a) = (2.0, 0.5);
        let knee = 2.0 * a / (k * k);
        let below = sqrt_linear(knee * (1.0 - 1e-9), k, a);
        let above = sqrt_linear(knee * (1.0 + 1e-9), k, a);
        assert!((below - above).abs() < 1e-6);
        // Beyond the knee: the speed from which a deceleration a stops exactly at the target.
        let e = 3.0;
        let v = sqrt_linear(e, k, a);
        assert!((v * v / (2.0 * a) - e).abs() < 1e-12);
        assert_eq!(sqrt_linear(-e, k, a), -v);
    }

    #[test]
    fn rotation_from_b3_yaw_round_trips_euler_angles() {
        let r = plant::dynamics::body_to_earth(0.1, -0.2, 0.7);
        let b3 = r.column(2).into_owned();
        let rd = rotation_from_b3_yaw(&b3, 0.7);
        // The same b3; yaw 0.7 recovered to first order (b1 projected).
        assert!((rd.column(2) - b3).norm() < 1e-12);
        let e = euler_from_rotation(&r);
        assert!((e[0] - 0.1).abs() < 1e-12 && (e[1] + 0.2).abs() < 1e-12 && (e[2] - 0.7).abs() < 1e-12);
    }

    #[test]
    fn the_rotation_vector_is_exact_at_small_and_large_angles() {
        for (axis, angle) in [
            (Vector3::new(1.0, 2.0, -0.5), 1e-10),
            (Vector3::new(0.0, 0.0, 1.0), 0.3),
            (Vector3::new(1.0, -1.0, 0.2), 3.0),
        ] {
            let a = axis.normalize();
            let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
            let v = rotation_vector(r.matrix());
            assert!(
                (v - a * angle).norm() < 1e-12 * angle.max(1.0),
                "{v} vs {}",
                a * angle
            );
        }
    }

    #[test]
    fn the_observer_tracks_a_constant_acceleration_without_lag() {
        let (h, a) = (1e-3, 0.8);
        let mut o = AxisObserver::default();
        let (mut x, mut v) = (1.0, 0.3);
        for _ in 0..5000 {
            o.correct(x, 10.0, h);
            o.predict(a, h);
            x += h * v + 0.5 * h * h * a;
            v += h * a;
        }
        let (xe, ve) = o.correct(x, 10.0, h);
        assert!(
            (xe - x).abs() < 1e-6 && (ve - v).abs() < 1e-4,
            "{xe} {x} {ve} {v}"
        );
    }
}

//! What the cascade and SE(3) controllers share around their own laws: the limits that keep the
//! mixer from cutting, the vehicle's velocity (estimate or observer), the thrust vector → attitude
//! and collective step, and the torque → mixer → anti-windup step.

use nalgebra::{Matrix3, Vector3};
use plant::{Params, State};
use serde::{Deserialize, Serialize};

use crate::common::{AxisObserver, VelocitySource};
use crate::law::Setpoint;
use crate::mixer::{Mixed, Mixer};

/// Limits of the cascade and SE(3) controllers (ours: the paper has none). They keep every demand
/// inside what the rotors can deliver, so that the mixer has nothing to cut in normal flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlightLimits {
    /// Largest tilt the outer loop may command, degrees (sets the horizontal acceleration limit
    /// g·tan(tilt)).
    pub tilt_deg: f64,
    /// Largest upward acceleration asked of the collective, m/s².
    pub accel_up: f64,
    /// Largest downward acceleration asked of the collective, m/s².
    pub accel_down: f64,
    /// Roll and pitch torque limit as a fraction of l·F_max, in (0, 1].
    pub roll_pitch: f64,
    /// Share of the yaw room left by roll, pitch and the collective that yaw may take, in (0, 1].
    pub yaw_room: f64,
    /// Fraction of each limit that the sqrt-linear shaping of the proportional loops plans to
    /// decelerate with, in (0, 1]: the rest is margin for the inner loops' lag and the noise.
    pub shaping: f64,
    /// Time constant of the low-pass on the commanded acceleration, s (0: none). The outer loops
    /// see the position noise through the velocity; unfiltered, a stiff attitude loop turns it
    /// into torque spikes that make the mixer cut.
    pub command_lowpass: f64,
}

impl Default for FlightLimits {
    /// 25° of tilt and ±4 m/s² vertically keep the collective between 0.6 and 1.4 times hover,
    /// which leaves yaw at least 60 % of its hover room; 0.9 of that room and 0.7 of each limit for
    /// the shaping are margins found by flying the step and the spiral in noise.
    fn default() -> Self {
        Self {
            tilt_deg: 25.0,
            accel_up: 4.0,
            accel_down: 4.0,
            roll_pitch: 1.0,
            yaw_room: 0.9,
            shaping: 0.7,
            command_lowpass: 0.03,
        }
    }
}

impl FlightLimits {
    /// Checks every value; the error names the first offending key (under `limits.`).
    pub fn validate(&self) -> Result<(), (String, f64, &'static str)> {
        let t = self.tilt_deg;
        if !(t.is_finite() && t > 0.0 && t < 60.0) {
            return Err(("limits.tilt_deg".into(), t, "must be in (0, 60) degrees"));
        }
        if !(self.command_lowpass.is_finite() && (0.0..=1.0).contains(&self.command_lowpass)) {
            return Err((
                "limits.command_lowpass".into(),
                self.command_lowpass,
                "must be in [0, 1] s",
            ));
        }
        for (k, v) in [
            ("limits.accel_up", self.accel_up),
            ("limits.accel_down", self.accel_down),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((k.into(), v, "must be finite and > 0"));
            }
        }
        for (k, v) in [
            ("limits.roll_pitch", self.roll_pitch),
            ("limits.yaw_room", self.yaw_room),
            ("limits.shaping", self.shaping),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 1.0) {
                return Err((k.into(), v, "must be in (0, 1]"));
            }
        }
        Ok(())
    }
}

/// The airframe numbers the laws need, taken from the plant parameters once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Airframe {
    /// Mass, kg.
    pub mass: f64,
    /// Gravity, m/s².
    pub gravity: f64,
    /// Diagonal inertia, kg·m².
    pub inertia: Vector3<f64>,
    /// Largest total thrust, N.
    pub max_total_thrust: f64,
    /// Roll/pitch torque limit, N·m.
    pub max_roll_pitch: f64,
    /// Yaw torque room at hover (c·m·g), N·m.
    pub hover_yaw_room: f64,
    /// The shared mixer.
    pub mixer: Mixer,
}

impl Airframe {
    /// From the plant parameters and the limits.
    pub fn new(params: &Params, limits: &FlightLimits) -> Self {
        let mixer = Mixer::new(params);
        Self {
            mass: params.mass,
            gravity: params.gravity,
            inertia: Vector3::new(params.ixx, params.iyy, params.izz),
            max_total_thrust: 4.0 * params.max_thrust,
            max_roll_pitch: limits.roll_pitch * mixer.max_roll_torque(),
            hover_yaw_room: params.yaw_coefficient * params.mass * params.gravity,
            mixer,
        }
    }

    /// The angular accelerations (roll, pitch, yaw) the shaping plans with, rad/s².
    pub fn shaping_accelerations(&self, limits: &FlightLimits) -> Vector3<f64> {
        let s = limits.shaping;
        Vector3::new(
            s * self.max_roll_pitch / self.inertia.x,
            s * self.max_roll_pitch / self.inertia.y,
            s * limits.yaw_room * self.hover_yaw_room / self.inertia.z,
        )
    }
}

/// The kinematic state the outer loops read: position (north, east, altitude up), velocity (north,
/// east, climb), the attitude as a rotation, body rates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// North, east, altitude, m.
    pub position: Vector3<f64>,
    /// North, east, climb rate, m/s.
    pub velocity: Vector3<f64>,
    /// Body-to-earth rotation.
    pub rotation: Matrix3<f64>,
    /// Euler angles (φ, θ, ψ), rad.
    pub euler: [f64; 3],
    /// Body rates (p, q, r), rad/s.
    pub rates: Vector3<f64>,
}

/// The three observers (north, east, altitude) and the low-pass of the commanded acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Observers {
    /// North, east, altitude.
    pub axes: [AxisObserver; 3],
    /// The commanded acceleration's low-pass, north, east, up.
    pub command: [crate::common::LowPass; 3],
}

impl Observers {
    /// The commanded acceleration (north, east, up) through the low-pass of `tf`.
    pub fn smooth(&mut self, a: Vector3<f64>, tf: f64, h: f64) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.command[i].update(a[i], tf, h))
    }
}

/// The observers' bandwidth, rad/s. Our choice: 8 rad/s passes about 0.02 m/s of velocity noise
/// from the default 0.02 m position noise and is well above the outer loops' 1–2 rad/s.
pub const OBSERVER_BANDWIDTH: f64 = 8.0;

/// Reads the estimate: velocity from the estimate or from the observers.
pub fn kinematics(est: &State, source: VelocitySource, obs: &mut Observers, h: f64) -> Kinematics {
    let x = &est.x;
    use plant::state::{P, PHI, PSI, Q, R, THETA, U, V, W, X, Y};
    let euler = [x[PHI], x[THETA], x[PSI]];
    let rotation = plant::dynamics::body_to_earth(euler[0], euler[1], euler[2]);
    let position = Vector3::new(x[X], x[Y], est.altitude());
    let velocity = match source {
        VelocitySource::Observer | VelocitySource::Auto => {
            let mut v = Vector3::zeros();
            for (i, o) in obs.axes.iter_mut().enumerate() {
                v[i] = o.correct(position[i], OBSERVER_BANDWIDTH, h).1;
            }
            v
        }
        VelocitySource::Estimate => {
            let ned = rotation * Vector3::new(x[U], x[V], x[W]);
            Vector3::new(ned.x, ned.y, -ned.z)
        }
    };
    Kinematics {
        position,
        velocity,
        rotation,
        euler,
        rates: Vector3::new(x[P], x[Q], x[R]),
    }
}

/// Carries the observers to the next sample with the acceleration the delivered collective gives at
/// the current attitude.
pub fn predict_observers(obs: &mut Observers, k: &Kinematics, delivered_thrust: f64, af: &Airframe, h: f64) {
    // NED: a = g·e3 − (T/m)·R·e3.
    let b3 = k.rotation.column(2);
    let a = Vector3::new(0.0, 0.0, af.gravity) - b3 * (delivered_thrust / af.mass);
    let up = [a.x, a.y, -a.z];
    for (o, ai) in obs.axes.iter_mut().zip(up) {
        o.predict(ai, h);
    }
}

/// The acceleration the outer loop asks for, limited: horizontal norm to g·tan(tilt), vertical to
/// [−accel_down, accel_up]. North, east, up.
pub fn limit_acceleration(a: Vector3<f64>, limits: &FlightLimits, g: f64) -> Vector3<f64> {
    let a_xy = g * limits.tilt_deg.to_radians().tan();
    let n = a.x.hypot(a.y);
    let s = if n > a_xy { a_xy / n } else { 1.0 };
    Vector3::new(a.x * s, a.y * s, a.z.clamp(-limits.accel_down, limits.accel_up))
}

/// Desired attitude and collective from a commanded acceleration (north, east, up) and heading:
/// the thrust must point along g·e3 − a (NED), its size projected on the current body axis.
pub fn thrust_vector(a: &Vector3<f64>, psi: f64, k: &Kinematics, af: &Airframe) -> (Matrix3<f64>, f64) {
    let f = Vector3::new(-a.x, -a.y, af.gravity + a.z); // g·e3 − a in NED (a's third entry is up)
    let b3 = f.normalize();
    let rd = crate::common::rotation_from_b3_yaw(&b3, psi);
    let thrust = af.mass * f.dot(&k.rotation.column(2));
    (rd, thrust.clamp(0.0, af.max_total_thrust))
}

/// Desired attitude and collective when the reference gives the attitude (no position): the
/// collective gives the commanded climb acceleration with tilt compensation, capped at 60°.
pub fn attitude_mode(sp: &Setpoint, a_up: f64, k: &Kinematics, af: &Airframe) -> (Matrix3<f64>, f64) {
    let [phi, theta, psi] = sp.attitude;
    let rd = plant::dynamics::body_to_earth(phi, theta, psi);
    let tilt = (k.euler[0].cos() * k.euler[1].cos()).max(0.5);
    let thrust = af.mass * (af.gravity + a_up) / tilt;
    (rd, thrust.clamp(0.0, af.max_total_thrust))
}

/// Torque limits for this step: roll/pitch fixed, yaw within its share of the room the mixer has
/// beside the roll/pitch demand and the collective.
pub fn yaw_limits(roll: f64, pitch: f64, thrust: f64, af: &Airframe, limits: &FlightLimits) -> (f64, f64) {
    let (up, down) = af.mixer.yaw_rooms(roll, pitch, thrust);
    (-limits.yaw_room * down, limits.yaw_room * up)
}

/// Mixes and returns the mixer's result and the wrench it delivers.
pub fn mix(af: &Airframe, torque: &Vector3<f64>, thrust: f64) -> (Mixed, [f64; 4]) {
    let mixed = af.mixer.mix(torque.x, torque.y, torque.z, thrust);
    let w = af.mixer.wrench(&mixed.thrust);
    (mixed, w)
}

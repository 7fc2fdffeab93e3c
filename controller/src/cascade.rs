//! The PX4 multicopter cascade (written from PX4's published controller diagrams, not its code):
//! position P → velocity PID → thrust vector (tilt compensated) → attitude P on the rotation error
//! → body-rate PID with a filtered derivative → the shared mixer. Every proportional stage is
//! sqrt-linear shaped ([`crate::common::sqrt_linear`]) so large steps come in at the planned
//! deceleration without overshoot; every limit keeps the demand inside what the rotors deliver.

use nalgebra::Vector3;
use plant::{Params, State};
use serde::{Deserialize, Serialize};

use crate::channel::{AntiWindup, ChannelGains, ChannelOutput, ChannelState, DerivativeOn, Pida};
use crate::common::{LowPass, VelocitySource, euler_from_rotation, sqrt_linear};
use crate::law::{Command, Setpoint, wrap_angle};
use crate::outer::{self, Airframe, FlightLimits, Observers};

/// A PID stage's gains: kp, ki, kd and the derivative filter Tf.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pid {
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain, per second.
    pub ki: f64,
    /// Derivative gain, seconds.
    pub kd: f64,
    /// Derivative filter time constant, s (> 0).
    pub tf: f64,
}

impl Pid {
    fn channel(&self, scale: f64) -> ChannelGains {
        ChannelGains {
            kp: self.kp * scale,
            ki: self.ki * scale,
            kd: self.kd * scale,
            ka: 0.0,
            tf: self.tf,
        }
    }
}

/// One body-rate loop: a PID on the low-passed gyro rate, in angular-acceleration units (the law
/// multiplies by the axis inertia), so the same numbers suit another airframe's inertia.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateGains {
    /// (rad/s²)/(rad/s).
    pub kp: f64,
    /// (rad/s²)/rad.
    pub ki: f64,
    /// (rad/s²)/(rad/s²).
    pub kd: f64,
    /// Derivative filter time constant, s.
    pub tf: f64,
    /// Gyro low-pass time constant, s (0: none). Yaw needs one: with the paper's c the whole yaw
    /// authority is 2.4e-4 N·m, which the raw 3e-3 rad/s gyro noise times any useful gain fills.
    pub lowpass: f64,
}

/// Gains of the cascade (`gains/cascade.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CascadeGains {
    /// Where the velocity comes from.
    #[serde(default)]
    pub velocity_source: VelocitySource,
    /// Horizontal position P gain, 1/s.
    pub position_kp: f64,
    /// Altitude P gain, 1/s.
    pub altitude_kp: f64,
    /// Horizontal velocity PID, (m/s²)/(m/s).
    pub velocity: Pid,
    /// Climb-rate PID, (m/s²)/(m/s).
    pub climb: Pid,
    /// Roll and pitch attitude P gain, 1/s.
    pub attitude_kp: f64,
    /// Yaw attitude P gain, 1/s.
    pub yaw_kp: f64,
    /// Roll and pitch rate loops.
    pub rate: RateGains,
    /// Yaw rate loop.
    pub yaw_rate: RateGains,
    /// Limits.
    #[serde(default)]
    pub limits: FlightLimits,
}

/// The cascade's memory.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CascadeState {
    /// Velocity north, east, climb, and rate roll, pitch, yaw channels.
    pub channels: [ChannelState; 6],
    /// Gyro low-passes.
    pub gyro: [LowPass; 3],
    /// The kinematic observers.
    pub observers: Observers,
}

/// The cascade controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Cascade {
    gains: CascadeGains,
    source: VelocitySource,
    af: Airframe,
    vel: [Pida; 3],
    rate: [Pida; 3],
    gyro: [LowPass; 3],
    observers: Observers,
    shaping: Vector3<f64>,
}

impl Cascade {
    /// The mass the thrust is computed with (an estimator's estimate); ignored unless finite and
    /// positive.
    pub fn adapt_mass(&mut self, mass: f64) {
        if mass.is_finite() && mass > 0.0 {
            self.af.mass = mass;
        }
    }

    /// A cascade for `params`' airframe, taking velocities from `source` (resolved: not `Auto`).
    pub fn new(gains: &CascadeGains, params: &Params, source: VelocitySource) -> Self {
        let af = Airframe::new(params, &gains.limits);
        let aw = AntiWindup::Conditional;
        let mk = |g: ChannelGains| Pida::new(g, DerivativeOn::Measurement, aw);
        let vel = [
            mk(gains.velocity.channel(1.0)),
            mk(gains.velocity.channel(1.0)),
            mk(gains.climb.channel(1.0)),
        ];
        let r = |g: &RateGains, j: f64| {
            mk(ChannelGains {
                kp: g.kp * j,
                ki: g.ki * j,
                kd: g.kd * j,
                ka: 0.0,
                tf: g.tf,
            })
        };
        let mut rate = [
            r(&gains.rate, af.inertia.x),
            r(&gains.rate, af.inertia.y),
            r(&gains.yaw_rate, af.inertia.z),
        ];
        rate[0].set_limits(-af.max_roll_pitch, af.max_roll_pitch);
        rate[1].set_limits(-af.max_roll_pitch, af.max_roll_pitch);
        Self {
            shaping: af.shaping_accelerations(&gains.limits),
            gains: gains.clone(),
            source,
            af,
            vel,
            rate,
            gyro: [LowPass::default(); 3],
            observers: Observers::default(),
        }
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.restore(&CascadeState::default());
    }

    /// The whole memory.
    pub fn snapshot(&self) -> CascadeState {
        let mut channels = [ChannelState::default(); 6];
        for (c, p) in channels.iter_mut().zip(self.vel.iter().chain(self.rate.iter())) {
            *c = p.snapshot();
        }
        CascadeState {
            channels,
            gyro: self.gyro,
            observers: self.observers,
        }
    }

    /// Restores a memory taken by [`Cascade::snapshot`].
    pub fn restore(&mut self, s: &CascadeState) {
        for (p, c) in self
            .vel
            .iter_mut()
            .chain(self.rate.iter_mut())
            .zip(s.channels.iter())
        {
            p.restore(*c);
        }
        self.gyro = s.gyro;
        self.observers = s.observers;
    }

    /// One control period.
    pub fn step(&mut self, sp: &Setpoint, est: &State, h: f64) -> Command {
        let g = &self.gains;
        let lim = &g.limits;
        let k = outer::kinematics(est, self.source, &mut self.observers, h);
        let v_ff = sp.velocity.map_or(Vector3::zeros(), Vector3::from);
        // Vertical: altitude P (shaped) → climb-rate PID.
        let a_plan = lim.shaping * lim.accel_up.min(lim.accel_down);
        let climb_sp = v_ff.z + sqrt_linear(sp.altitude - k.position.z, g.altitude_kp, a_plan);
        self.vel[2].set_limits(-lim.accel_down, lim.accel_up);
        let a_up = self.vel[2].update(climb_sp, k.velocity.z, h).u;
        let (rd, thrust) = match sp.position {
            Some([n, e]) => {
                let a_xy = self.af.gravity * lim.tilt_deg.to_radians().tan();
                let a_ff = sp.acceleration.unwrap_or([0.0; 2]);
                let mut a = Vector3::new(0.0, 0.0, a_up);
                for (i, r) in [n, e].into_iter().enumerate() {
                    let v_sp = v_ff[i] + sqrt_linear(r - k.position[i], g.position_kp, lim.shaping * a_xy);
                    self.vel[i].set_limits(-a_xy, a_xy);
                    a[i] = a_ff[i] + self.vel[i].update(v_sp, k.velocity[i], h).u;
                }
                let a = outer::limit_acceleration(a, lim, self.af.gravity);
                let a = self.observers.smooth(a, lim.command_lowpass, h);
                outer::thrust_vector(&a, sp.attitude[2], &k, &self.af)
            }
            None => outer::attitude_mode(sp, a_up, &k, &self.af),
        };
        // Tilt first, yaw apart (PX4's reduced attitude): the tilt error is the rotation from the
        // current attitude to the desired tilt at the current heading, so a slow yaw (the paper's c
        // gives it 2.4e-4 N·m) never bends the roll and pitch response; the yaw error becomes a
        // heading rate, mapped to body rates by the inverse of eq. (1).
        let [phi, theta, psi] = k.euler;
        let rd_tilt = match sp.position {
            Some(_) => crate::common::rotation_from_b3_yaw(&rd.column(2).into_owned(), psi),
            // The reference's roll and pitch are Euler angles: hold them at the current heading.
            None => plant::dynamics::body_to_earth(sp.attitude[0], sp.attitude[1], psi),
        };
        // The rotation from the current to the desired attitude, in body axes (closed form: nalgebra's
        // UnitQuaternion::from_matrix iterates, and cost 3 µs a step).
        let err = crate::common::rotation_vector(&(k.rotation.transpose() * rd_tilt));
        let psi_rate = sqrt_linear(wrap_angle(sp.attitude[2] - psi), g.yaw_kp, self.shaping.z);
        let yaw_axis = Vector3::new(-theta.sin(), phi.sin() * theta.cos(), phi.cos() * theta.cos());
        let rate_sp = Vector3::new(
            sqrt_linear(err.x, g.attitude_kp, self.shaping.x),
            sqrt_linear(err.y, g.attitude_kp, self.shaping.y),
            0.0,
        ) + yaw_axis * psi_rate;
        let (command, w3) = self.rate_loop(&rate_sp, &k.rates, thrust, h);
        if self.source == VelocitySource::Observer {
            outer::predict_observers(&mut self.observers, &k, w3, &self.af, h);
        }
        let e = euler_from_rotation(&rd);
        Command {
            attitude_ref: [e[0], e[1], sp.attitude[2]],
            ..command
        }
    }

    /// The innermost loop alone: body-rate setpoints (rad/s) and collective (N) in, rotor thrusts
    /// out, for one period. [`Cascade::step`] calls it; it is public so that the rate loop can be
    /// measured on its own (its bandwidth is a design number: `rate.kp` in rad/s).
    pub fn rate_step(&mut self, rate_sp: [f64; 3], est: &State, thrust: f64, h: f64) -> Command {
        let rates = Vector3::new(
            est.x[plant::state::P],
            est.x[plant::state::Q],
            est.x[plant::state::R],
        );
        self.rate_loop(&Vector3::from(rate_sp), &rates, thrust, h).0
    }

    /// Body-rate PID on the low-passed gyro, the shared mixer and the anti-windup on what it
    /// delivered; returns the command and the delivered collective.
    fn rate_loop(
        &mut self,
        rate_sp: &Vector3<f64>,
        gyro: &Vector3<f64>,
        thrust: f64,
        h: f64,
    ) -> (Command, f64) {
        let g = &self.gains;
        let tfs = [g.rate.lowpass, g.rate.lowpass, g.yaw_rate.lowpass];
        let rates = Vector3::from_fn(|i, _| self.gyro[i].update(gyro[i], tfs[i], h));
        let roll = self.rate[0].update(rate_sp.x, rates.x, h);
        let pitch = self.rate[1].update(rate_sp.y, rates.y, h);
        let (lo, hi) = outer::yaw_limits(roll.u, pitch.u, thrust, &self.af, &g.limits);
        self.rate[2].set_limits(lo, hi);
        let yaw = self.rate[2].update(rate_sp.z, rates.z, h);
        let torque = Vector3::new(roll.u, pitch.u, yaw.u);
        let (mixed, w) = outer::mix(&self.af, &torque, thrust);
        if mixed.saturated {
            for (i, c) in self.rate.iter_mut().enumerate() {
                c.delivered(w[i], h);
            }
        }
        let alt = ChannelOutput {
            u: thrust,
            unlimited: thrust,
            ..ChannelOutput::default()
        };
        let command = Command {
            thrust: mixed.thrust,
            wrench: [roll.u, pitch.u, yaw.u, thrust],
            attitude_ref: [0.0; 3],
            channels: [roll, pitch, yaw, alt],
            mixed,
        };
        (command, w[3])
    }
}

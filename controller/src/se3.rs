//! The geometric tracking controller on SE(3) of Lee, Leok & McClamroch (2010), written from the
//! paper's equations: with e_x = x − x_d and e_v = v − v_d (NED, body axis b3 down),
//! the thrust vector m(g·e3 − ẍ_d + k_x e_x + k_v e_v) sets b3_d and, projected on b3, the
//! collective; R_d = [b2_d × b3_d, b2_d, b3_d] with b2_d ∥ b3_d × b1_c(ψ_d);
//! e_R = ½(R_dᵀR − RᵀR_d)^∨, e_Ω = Ω − RᵀR_dΩ_d, M = −k_R e_R − k_Ω e_Ω + Ω × JΩ (Ω_d = 0: the
//! scenarios hold their heading). The trajectory's velocity and acceleration are fed forward.
//!
//! Ours, around the paper's law: gains per unit mass and inertia (so k_x is in 1/s², k_R in 1/s²);
//! an integral of the position error (zero by default); the proportional terms sqrt-linear shaped
//! beyond the point where the linear law would ask for more than the limits give (identical to the
//! paper's law below it: k_x e_x + k_v e_v = k_v (e_v + (k_x/k_v) e_x)); a low-pass on the gyro; the
//! limits that keep the demand inside the rotors' range; attitude mode (no position reference:
//! R_d from the reference's Euler angles, collective with tilt compensation) for the step scenario.

use nalgebra::Vector3;
use plant::{Params, State};
use serde::{Deserialize, Serialize};

use crate::channel::ChannelOutput;
use crate::common::{LowPass, VelocitySource, euler_from_rotation, sqrt_linear, vee};
use crate::law::{Command, Setpoint, wrap_angle};
use crate::outer::{self, Airframe, FlightLimits, Observers};

/// Gains of the SE(3) controller (`gains/se3.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Se3Gains {
    /// Where the velocity comes from.
    #[serde(default)]
    pub velocity_source: VelocitySource,
    /// Horizontal k_x, 1/s².
    pub kx: f64,
    /// Horizontal k_v, 1/s.
    pub kv: f64,
    /// Horizontal integral gain, 1/s³.
    pub ki: f64,
    /// Vertical k_x, 1/s².
    pub kx_z: f64,
    /// Vertical k_v, 1/s.
    pub kv_z: f64,
    /// Vertical integral gain, 1/s³.
    pub ki_z: f64,
    /// Roll/pitch k_R, 1/s².
    pub kr: f64,
    /// Roll/pitch k_Ω, 1/s.
    pub kw: f64,
    /// Yaw k_R, 1/s².
    pub kr_yaw: f64,
    /// Yaw k_Ω, 1/s.
    pub kw_yaw: f64,
    /// Roll/pitch gyro low-pass, s (0: none).
    pub lowpass: f64,
    /// Yaw gyro low-pass, s.
    pub lowpass_yaw: f64,
    /// Limits.
    #[serde(default)]
    pub limits: FlightLimits,
}

/// The SE(3) controller's memory.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Se3State {
    /// ∫(x_d − x) dt, north, east, up.
    pub integral: [f64; 3],
    /// Gyro low-passes.
    pub gyro: [LowPass; 3],
    /// The kinematic observers.
    pub observers: Observers,
}

/// The SE(3) controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Se3 {
    gains: Se3Gains,
    source: VelocitySource,
    af: Airframe,
    state: Se3State,
    shaping: Vector3<f64>,
}

impl Se3 {
    /// The mass the thrust is computed with (an estimator's estimate); ignored unless finite and
    /// positive.
    pub fn adapt_mass(&mut self, mass: f64) {
        if mass.is_finite() && mass > 0.0 {
            self.af.mass = mass;
        }
    }

    /// A controller for `params`' airframe, taking velocities from `source` (resolved: not `Auto`).
    pub fn new(gains: &Se3Gains, params: &Params, source: VelocitySource) -> Self {
        let af = Airframe::new(params, &gains.limits);
        Self {
            shaping: af.shaping_accelerations(&gains.limits),
            gains: gains.clone(),
            source,
            af,
            state: Se3State::default(),
        }
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.state = Se3State::default();
    }

    /// The whole memory.
    pub fn snapshot(&self) -> Se3State {
        self.state
    }

    /// Restores a memory taken by [`Se3::snapshot`].
    pub fn restore(&mut self, s: &Se3State) {
        self.state = *s;
    }

    /// One control period.
    pub fn step(&mut self, sp: &Setpoint, est: &State, h: f64) -> Command {
        let g = &self.gains;
        let lim = &g.limits;
        let st = &mut self.state;
        let k = outer::kinematics(est, self.source, &mut st.observers, h);
        let v_d = sp.velocity.map_or(Vector3::zeros(), Vector3::from);
        let a_xy = self.af.gravity * lim.tilt_deg.to_radians().tan();
        let a_z = lim.accel_up.min(lim.accel_down);
        // One axis of k_v·(v_ref − v) + k_i ∫(x_d − x), v_ref = v_d + shaped (k_x/k_v)(x_d − x).
        let axis = |e: f64, v_d: f64, v: f64, kx: f64, kv: f64, ki: f64, a: f64, int: &mut f64| {
            let v_ref = if kv > 0.0 {
                v_d + sqrt_linear(e, kx / kv, lim.shaping * a)
            } else {
                v_d
            };
            // The integral may give at most 1 m/s² (ours: enough for a mass or thrust error of 10 %).
            *int += h * e;
            if ki > 0.0 {
                *int = int.clamp(-1.0 / ki, 1.0 / ki);
            }
            kv * (v_ref - v) + if kv > 0.0 { 0.0 } else { kx * e } + ki * *int
        };
        let e_z = sp.altitude - k.position.z;
        let a_up = axis(
            e_z,
            v_d.z,
            k.velocity.z,
            g.kx_z,
            g.kv_z,
            g.ki_z,
            a_z,
            &mut st.integral[2],
        );
        let (rd, thrust) = match sp.position {
            Some([n, e]) => {
                let a_ff = sp.acceleration.unwrap_or([0.0; 2]);
                let mut a = Vector3::new(0.0, 0.0, a_up);
                for (i, r) in [n, e].into_iter().enumerate() {
                    let e = r - k.position[i];
                    a[i] = a_ff[i]
                        + axis(
                            e,
                            v_d[i],
                            k.velocity[i],
                            g.kx,
                            g.kv,
                            g.ki,
                            a_xy,
                            &mut st.integral[i],
                        );
                }
                let a = outer::limit_acceleration(a, lim, self.af.gravity);
                let a = st.observers.smooth(a, lim.command_lowpass, h);
                outer::thrust_vector(&a, sp.attitude[2], &k, &self.af)
            }
            None => {
                let a_up = a_up.clamp(-lim.accel_down, lim.accel_up);
                outer::attitude_mode(sp, a_up, &k, &self.af)
            }
        };
        // Attitude on SO(3).
        // Ours: the heading is decoupled from the tilt (as in PX4 and Mellinger & Kumar's minimum-snap
        // controller): e_R is taken against R_d at the current heading, and the heading error is
        // added about the earth's vertical (Rᵀe3 in body axes). With the paper's c the yaw takes
        // 20 s, and Lee's coupled e_R would tilt the vehicle off its roll/pitch reference meanwhile.
        let r = &k.rotation;
        let [phi, theta, psi] = k.euler;
        let rd_tilt = match sp.position {
            Some(_) => crate::common::rotation_from_b3_yaw(&rd.column(2).into_owned(), psi),
            None => plant::dynamics::body_to_earth(sp.attitude[0], sp.attitude[1], psi),
        };
        let vertical = Vector3::new(-theta.sin(), phi.sin() * theta.cos(), phi.cos() * theta.cos());
        let e_r = 0.5 * vee(&(rd_tilt.transpose() * r - r.transpose() * rd_tilt));
        let tfs = [g.lowpass, g.lowpass, g.lowpass_yaw];
        let w = Vector3::from_fn(|i, _| st.gyro[i].update(k.rates[i], tfs[i], h));
        let kr = Vector3::new(g.kr, g.kr, g.kr_yaw);
        let kw = Vector3::new(g.kw, g.kw, g.kw_yaw);
        // −k_R e_R − k_Ω Ω = k_Ω (Ω_ref − Ω) with Ω_ref = −(k_R/k_Ω) e_R, shaped; the heading's part
        // of Ω_ref is its rate about the vertical.
        let shaped = |e: f64, i: usize| {
            if kw[i] > 0.0 {
                sqrt_linear(e, kr[i] / kw[i], self.shaping[i])
            } else {
                0.0
            }
        };
        let psi_rate = shaped(wrap_angle(sp.attitude[2] - psi), 2);
        let w_ref =
            Vector3::new(shaped(-e_r.x, 0), shaped(-e_r.y, 1), shaped(-e_r.z, 2)) + vertical * psi_rate;
        let j = self.af.inertia;
        let jw = j.component_mul(&w);
        let mut m = Vector3::from_fn(|i, _| j[i] * kw[i] * (w_ref[i] - w[i]));
        m += w.cross(&jw);
        let unlimited = m;
        m.x = m.x.clamp(-self.af.max_roll_pitch, self.af.max_roll_pitch);
        m.y = m.y.clamp(-self.af.max_roll_pitch, self.af.max_roll_pitch);
        let (lo, hi) = outer::yaw_limits(m.x, m.y, thrust, &self.af, lim);
        m.z = m.z.max(lo).min(hi);
        let (mixed, wr) = outer::mix(&self.af, &m, thrust);
        if self.source == VelocitySource::Observer {
            outer::predict_observers(&mut st.observers, &k, wr[3], &self.af, h);
        }
        let e = euler_from_rotation(&rd);
        let ch = |u: f64, unl: f64| ChannelOutput {
            u,
            unlimited: unl,
            ..ChannelOutput::default()
        };
        Command {
            thrust: mixed.thrust,
            wrench: [m.x, m.y, m.z, thrust],
            attitude_ref: [e[0], e[1], sp.attitude[2]],
            channels: [
                ch(m.x, unlimited.x),
                ch(m.y, unlimited.y),
                ch(m.z, unlimited.z),
                ch(thrust, thrust),
            ],
            mixed,
        }
    }
}

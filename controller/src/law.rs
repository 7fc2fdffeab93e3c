//! The MIMO law: four PIDA channels, hover/tilt feed-forward, the position loop and the mixer.

use plant::{Params, State};
use serde::{Deserialize, Serialize};

use crate::channel::{ChannelOutput, ChannelState, DerivativeOn, Pida};
use crate::gains::PidaGains;
use crate::mixer::{Mixed, Mixer};

/// What the reference asks for at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Setpoint {
    /// Roll, pitch, yaw, rad. With a position reference and the position loop on, roll and pitch are
    /// replaced by the loop's output.
    pub attitude: [f64; 3],
    /// Altitude, m.
    pub altitude: f64,
    /// North and east position, m, when the reference is a trajectory.
    pub position: Option<[f64; 2]>,
    /// North and east acceleration of the trajectory, m/s², fed forward by the position loop (which
    /// otherwise lags a curving path by its own bandwidth).
    pub acceleration: Option<[f64; 2]>,
    /// North, east and climb (up) velocity of the trajectory, m/s, fed forward by the cascade and
    /// SE(3) controllers. Absent from older messages (then read as none).
    #[serde(default)]
    pub velocity: Option<[f64; 3]>,
}

/// One step's output.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Command {
    /// Rotor thrusts F1..F4 after the mixer, N.
    pub thrust: [f64; 4],
    /// Channel demands (u_φ N·m, u_θ N·m, u_ψ N·m, u_T N) before the mixer.
    pub wrench: [f64; 4],
    /// The attitude references the channels tracked (after the position loop), rad.
    pub attitude_ref: [f64; 3],
    /// Per-channel terms (roll, pitch, yaw, altitude).
    pub channels: [ChannelOutput; 4],
    /// The mixer's result.
    pub mixed: Mixed,
}

/// The memory of the whole law, for snapshot/restore.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PidaLawState {
    /// Roll, pitch, yaw, altitude, north, east channels.
    pub channels: [ChannelState; 6],
    /// The yaw and altitude reference generators.
    #[serde(default)]
    pub generators: [Generator; 2],
    /// The low-passes of the position loop's roll and pitch references.
    #[serde(default)]
    pub tilt_filters: [crate::common::LowPass; 2],
}

/// A time-optimal reference generator: (value, rate) driven towards a target with acceleration
/// at most `a`, braking along rate = sqrt(2·a·|e|) (see [`crate::gains::Prefilter`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Generator {
    /// The reference handed to the channel.
    pub value: f64,
    /// Its rate.
    pub rate: f64,
    /// False until the first step, which starts it at rest on the target.
    pub started: bool,
}

impl Generator {
    /// One period towards `target` (`e` = target − value, wrapped by the caller for angles) with
    /// acceleration at most min(`a`, `a_now`): `a` is the planned one, `a_now` what the actuators can
    /// give at this step.
    pub fn step(&mut self, target: f64, e: impl Fn(f64, f64) -> f64, a: f64, a_now: f64, h: f64) -> f64 {
        if !self.started {
            *self = Self {
                value: target,
                rate: 0.0,
                started: true,
            };
            return target;
        }
        let a = a.min(a_now).max(0.0);
        let err = e(target, self.value);
        // Braking curve with a linear zone of width 4·a·h² around the target, so the generator
        // lands instead of chattering by one period's Δv.
        let knee = 4.0 * a * h * h;
        let want = if err.abs() <= knee {
            err / (2.0 * h)
        } else {
            err.signum() * ((2.0 * a * (err.abs() - 0.5 * knee)).sqrt())
        };
        let lim = a * h;
        let dv = (want - self.rate).clamp(-lim, lim);
        self.rate += dv;
        self.value += self.rate * h;
        self.value
    }
}

/// The PIDA flight controller.
#[derive(Debug, Clone, PartialEq)]
pub struct PidaLaw {
    roll: Pida,
    pitch: Pida,
    yaw: Pida,
    altitude: Pida,
    north: Pida,
    east: Pida,
    position_enabled: bool,
    tilt_limit: f64,
    mixer: Mixer,
    mass: f64,
    gravity: f64,
    max_total_thrust: f64,
    /// Fixed yaw torque limit (limits.yaw of the hover authority), N·m.
    yaw_limit: f64,
    /// Share of the yaw room left by roll, pitch and the collective that yaw may take.
    yaw_fraction: f64,
    /// Yaw and altitude reference generators and their accelerations (0: off).
    generators: [Generator; 2],
    generator_accel: [f64; 2],
    izz: f64,
    tilt_filters: [crate::common::LowPass; 2],
    reference_lowpass: f64,
    /// Roll inertia of the model, kg·m² (turns an estimated roll bias into a torque).
    ixx: f64,
    /// Roll torque fed forward against an estimated roll bias, N·m (0 until [`PidaLaw::adapt`]).
    roll_feedforward: f64,
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let w = a - two_pi * (a / two_pi).round();
    if w <= -std::f64::consts::PI { w + two_pi } else { w }
}

impl PidaLaw {
    /// A controller for `params`' airframe with validated `gains`.
    pub fn new(gains: &PidaGains, params: &Params) -> Self {
        let mixer = Mixer::new(params);
        let mk = |g| Pida::new(g, gains.derivative_on, gains.anti_windup);
        let mut roll = mk(gains.roll);
        let mut pitch = mk(gains.pitch);
        // A channel fed by a reference generator takes its derivative and acceleration terms on the
        // error: the generated reference is smooth (no kick), and those terms then feed its rate and
        // acceleration forward (see `Prefilter`).
        let on = |generated: bool| {
            if generated {
                DerivativeOn::Error
            } else {
                gains.derivative_on
            }
        };
        let mut yaw = Pida::new(gains.yaw, on(gains.prefilter.yaw > 0.0), gains.anti_windup);
        let rp = gains.limits.roll_pitch * mixer.max_roll_torque();
        let yw = gains.limits.yaw * params.yaw_coefficient * params.mass * params.gravity;
        roll.set_limits(-rp, rp);
        pitch.set_limits(-rp, rp);
        yaw.set_limits(-yw, yw);
        let yaw_limit = yw;
        let tilt_limit = gains.position.tilt_limit_deg.to_radians();
        let a_max = params.gravity * tilt_limit.tan();
        let pos = gains.position.channel();
        let mut north = Pida::new(pos, DerivativeOn::Error, gains.anti_windup);
        let mut east = Pida::new(pos, DerivativeOn::Error, gains.anti_windup);
        north.set_limits(-a_max, a_max);
        east.set_limits(-a_max, a_max);
        Self {
            roll,
            pitch,
            yaw,
            altitude: Pida::new(
                gains.altitude,
                on(gains.prefilter.altitude > 0.0),
                gains.anti_windup,
            ),
            north,
            east,
            position_enabled: gains.position.enabled,
            tilt_limit,
            mixer,
            mass: params.mass,
            gravity: params.gravity,
            max_total_thrust: 4.0 * params.max_thrust,
            yaw_limit,
            yaw_fraction: gains.limits.yaw_room,
            generators: [Generator::default(); 2],
            generator_accel: [
                gains.prefilter.yaw * params.yaw_coefficient * params.mass * params.gravity / params.izz,
                gains.prefilter.altitude,
            ],
            izz: params.izz,
            tilt_filters: [crate::common::LowPass::default(); 2],
            reference_lowpass: gains.position.reference_lowpass,
            ixx: params.ixx,
            roll_feedforward: 0.0,
        }
    }

    /// Takes an estimator's parameter estimates: the mass the hover feed-forward carries, and a
    /// roll angular acceleration bias, cancelled by a roll torque −Ixx·bias fed forward (the roll
    /// integrator would otherwise have to build it up). Called before every step by the loop when
    /// the estimator estimates them; a value that is not finite or a mass that is not positive is
    /// ignored (the previous values stay).
    pub fn adapt(&mut self, mass: f64, roll_bias: f64) {
        if mass.is_finite() && mass > 0.0 {
            self.mass = mass;
        }
        if roll_bias.is_finite() {
            self.roll_feedforward = -self.ixx * roll_bias;
        }
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        for c in self.channels_mut() {
            c.reset();
        }
        self.generators = [Generator::default(); 2];
        self.tilt_filters = [crate::common::LowPass::default(); 2];
    }

    fn channels_mut(&mut self) -> [&mut Pida; 6] {
        [
            &mut self.roll,
            &mut self.pitch,
            &mut self.yaw,
            &mut self.altitude,
            &mut self.north,
            &mut self.east,
        ]
    }

    /// The law's memory.
    pub fn snapshot(&self) -> PidaLawState {
        PidaLawState {
            channels: [
                self.roll.snapshot(),
                self.pitch.snapshot(),
                self.yaw.snapshot(),
                self.altitude.snapshot(),
                self.north.snapshot(),
                self.east.snapshot(),
            ],
            generators: self.generators,
            tilt_filters: self.tilt_filters,
        }
    }

    /// Restores a memory taken by [`PidaLaw::snapshot`].
    pub fn restore(&mut self, s: &PidaLawState) {
        for (c, st) in self.channels_mut().into_iter().zip(s.channels.iter()) {
            c.restore(*st);
        }
        self.generators = s.generators;
        self.tilt_filters = s.tilt_filters;
    }

    /// One control period: setpoint and state estimate at t_k, period h; returns the rotor thrusts.
    pub fn step(&mut self, sp: &Setpoint, est: &State, h: f64) -> Command {
        let [phi, theta, psi] = [
            est.x[plant::state::PHI],
            est.x[plant::state::THETA],
            est.x[plant::state::PSI],
        ];
        let mut att_ref = sp.attitude;
        let mut alt_ref = sp.altitude;
        if self.generator_accel[1] > 0.0 {
            let a = self.generator_accel[1];
            alt_ref = self.generators[1].step(sp.altitude, |t, v| t - v, a, a, h);
        }
        if let (true, Some([n_ref, e_ref])) = (self.position_enabled, sp.position) {
            let [ff_n, ff_e] = sp.acceleration.unwrap_or([0.0; 2]);
            let a_n = self.north.update(n_ref, est.x[plant::state::X], h).u + ff_n;
            let a_e = self.east.update(e_ref, est.x[plant::state::Y], h).u + ff_e;
            // Small-angle inversion of the thrust direction in the heading frame:
            // forward acceleration = −g·θ, rightward acceleration = g·φ.
            let (s, c) = psi.sin_cos();
            let a_fwd = a_n * c + a_e * s;
            let a_right = -a_n * s + a_e * c;
            let lim = self.tilt_limit;
            att_ref[1] = (-a_fwd / self.gravity).atan().clamp(-lim, lim);
            att_ref[0] = (a_right / self.gravity).atan().clamp(-lim, lim);
            if self.reference_lowpass > 0.0 {
                att_ref[0] = self.tilt_filters[0].update(att_ref[0], self.reference_lowpass, h);
                att_ref[1] = self.tilt_filters[1].update(att_ref[1], self.reference_lowpass, h);
            }
        }
        let mut roll = self.roll.update(att_ref[0], phi, h);
        if self.roll_feedforward != 0.0 {
            roll.u += self.roll_feedforward;
        }
        let pitch = self.pitch.update(att_ref[1], theta, h);
        // Hover and tilt feed-forward; the tilt factor is capped at 60° so a tumbling estimate cannot
        // demand unbounded thrust.
        let tilt = (phi.cos() * theta.cos()).max(0.5);
        let ff = self.mass * self.gravity / tilt;
        self.altitude.set_limits(-ff, self.max_total_thrust - ff);
        let alt = self.altitude.update(alt_ref, est.altitude(), h);
        let total = ff + alt.u;
        // Yaw asks for at most its share of what fits beside roll, pitch and the collective, so a
        // yaw demand beyond the rotors' range is the channel's own limit (and its anti-windup), not
        // a cut by the mixer.
        let (room_up, room_down) = self.mixer.yaw_rooms(roll.u, pitch.u, total);
        self.yaw.set_limits(
            -(self.yaw_fraction * room_down).min(self.yaw_limit),
            (self.yaw_fraction * room_up).min(self.yaw_limit),
        );
        if self.generator_accel[0] > 0.0 {
            // The yaw reference accelerates by what the room allows now (the collective moves it, e.g.
            // during an altitude step), with a fifth kept for the loop's own corrections; it brakes
            // along the planned curve, for which the room is back by then.
            let room = room_up.min(room_down) * self.yaw_fraction * 0.8 / self.izz;
            let a = self.generator_accel[0];
            att_ref[2] = self.generators[0].step(sp.attitude[2], |t, v| wrap_angle(t - v), a, room, h);
        }
        let yaw = self.yaw.update_with_error(wrap_angle(att_ref[2] - psi), psi, h);
        let mixed = self.mixer.mix(roll.u, pitch.u, yaw.u, total);
        if mixed.saturated {
            // Anti-windup on what the rotors really deliver.
            let w = self.mixer.wrench(&mixed.thrust);
            self.roll.delivered(w[0] - self.roll_feedforward, h);
            self.pitch.delivered(w[1], h);
            self.yaw.delivered(w[2], h);
            self.altitude.delivered(w[3] - ff, h);
        }
        Command {
            thrust: mixed.thrust,
            wrench: [roll.u, pitch.u, yaw.u, total],
            attitude_ref: att_ref,
            channels: [roll, pitch, yaw, alt],
            mixed,
        }
    }
}

//! The mixer: the inverse of the plant's eq. (7), with saturation that keeps roll/pitch authority
//! first, then yaw, then collective thrust.

use plant::Params;

/// The actuator geometry the mixer inverts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mixer {
    arm_length: f64,
    yaw_coefficient: f64,
    max_thrust: f64,
}

/// What the mixer produced.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Mixed {
    /// Rotor thrusts F1..F4, N, each in [0, F_max].
    pub thrust: [f64; 4],
    /// The fraction of the roll/pitch demand delivered (1 when it fits).
    pub attitude_scale: f64,
    /// The fraction of the yaw demand delivered.
    pub yaw_scale: f64,
    /// True if anything was cut (attitude, yaw or collective).
    pub saturated: bool,
}

impl Mixer {
    /// The mixer for a plant's geometry and rotor limit.
    pub fn new(params: &Params) -> Self {
        Self {
            arm_length: params.arm_length,
            yaw_coefficient: params.yaw_coefficient,
            max_thrust: params.max_thrust,
        }
    }

    /// Largest roll (or pitch) torque the rotors can produce, N·m.
    pub fn max_roll_torque(&self) -> f64 {
        self.arm_length * self.max_thrust
    }

    /// Largest yaw torque the rotors can produce, N·m.
    pub fn max_yaw_torque(&self) -> f64 {
        2.0 * self.yaw_coefficient * self.max_thrust
    }

    /// Eq. (7): rotor thrusts → (u_φ, u_θ, u_ψ, u_T).
    pub fn wrench(&self, f: &[f64; 4]) -> [f64; 4] {
        let (l, c) = (self.arm_length, self.yaw_coefficient);
        [
            l * (f[1] - f[3]),
            l * (f[2] - f[0]),
            c * (f[1] - f[0] + f[3] - f[2]),
            f.iter().sum(),
        ]
    }

    /// Unsaturated inverse of eq. (7): (u_φ, u_θ, u_ψ, u_T) → (F1, F2, F3, F4).
    pub fn invert(&self, roll: f64, pitch: f64, yaw: f64, thrust: f64) -> [f64; 4] {
        let (a, b, y, c0) = self.parts(roll, pitch, yaw, thrust);
        [c0 - b - y, c0 + a + y, c0 + b - y, c0 - a + y]
    }

    fn parts(&self, roll: f64, pitch: f64, yaw: f64, thrust: f64) -> (f64, f64, f64, f64) {
        let yaw_part = if self.yaw_coefficient > 0.0 {
            yaw / (4.0 * self.yaw_coefficient)
        } else {
            0.0
        };
        (
            roll / (2.0 * self.arm_length),
            pitch / (2.0 * self.arm_length),
            yaw_part,
            thrust / 4.0,
        )
    }

    /// Rotor thrusts for the demanded torques and total thrust. When they do not fit in
    /// [0, F_max]⁴: roll and pitch are scaled together (keeping their ratio) until their spread fits,
    /// then the collective is moved as little as possible to keep them in range, and yaw gets what
    /// room is left (the exact largest fraction of its demand that fits). Yaw comes last, as in PX4's
    /// mixer: with the paper's c = 3e-5 m the yaw channel wants far more than the rotors have for
    /// most of a 30° step, and taking that from the collective would starve the altitude channel.
    pub fn mix(&self, roll: f64, pitch: f64, yaw: f64, thrust: f64) -> Mixed {
        let fmax = self.max_thrust;
        let (a, b, y, c0) = self.parts(roll, pitch, yaw, thrust);
        // Roll/pitch alone: rotor offsets (-b, +a, +b, -a) spread 2·max(|a|, |b|).
        let half = a.abs().max(b.abs());
        let attitude_scale = if 2.0 * half > fmax {
            fmax / (2.0 * half)
        } else {
            1.0
        };
        let (a, b, half) = (a * attitude_scale, b * attitude_scale, half * attitude_scale);
        // Collective: closest to the demand with the attitude offsets in range. The spread fits, so
        // half <= fmax - half up to rounding; never let rounding invert the range.
        let c = c0.max(half).min((fmax - half).max(half));
        let room = self.yaw_room_parts(a, b, c, y);
        let yaw_scale = if y.abs() <= room { 1.0 } else { room / y.abs() };
        let t = y * yaw_scale;
        let thrust = [c - b - t, c + a + t, c + b - t, c - a + t].map(|f| f.clamp(0.0, fmax));
        Mixed {
            thrust,
            attitude_scale,
            yaw_scale,
            saturated: attitude_scale < 1.0 || yaw_scale < 1.0 || c != c0,
        }
    }

    /// The largest yaw torque (N·m, of the sign of `yaw`) that fits beside the given roll and pitch
    /// torques and total thrust when they fit themselves: what a controller may ask for without
    /// the mixer cutting anything.
    pub fn yaw_room(&self, roll: f64, pitch: f64, yaw_sign: f64, thrust: f64) -> f64 {
        let (a, b, _, c) = self.parts(roll, pitch, 0.0, thrust);
        let room = self.yaw_room_parts(a, b, c, yaw_sign);
        room * 4.0 * self.yaw_coefficient
    }

    /// Both yaw rooms (positive, negative) of [`Mixer::yaw_room`] in one pass.
    pub fn yaw_rooms(&self, roll: f64, pitch: f64, thrust: f64) -> (f64, f64) {
        let (a, b, _, c) = self.parts(roll, pitch, 0.0, thrust);
        let fmax = self.max_thrust;
        // Rotors 2, 4 rise with a positive yaw, 1, 3 with a negative one (eq. 4).
        let (f1, f2, f3, f4) = (c - b, c + a, c + b, c - a);
        let up = (fmax - f2).min(fmax - f4).min(f1).min(f3).max(0.0);
        let down = (fmax - f1).min(fmax - f3).min(f2).min(f4).max(0.0);
        let k = 4.0 * self.yaw_coefficient;
        (up * k, down * k)
    }

    /// Largest |t| (per-rotor yaw offset) with rotors 2, 4 at c ± a + t·sgn and 1, 3 at c ∓ b − t·sgn
    /// all in [0, F_max]. Written as plain min chains: it runs every step.
    fn yaw_room_parts(&self, a: f64, b: f64, c: f64, y: f64) -> f64 {
        let fmax = self.max_thrust;
        let (f1, f2, f3, f4) = (c - b, c + a, c + b, c - a);
        // Yaw adds +t to rotors 2 and 4 and −t to rotors 1 and 3 (eq. 4).
        let room = if y >= 0.0 {
            (fmax - f2).min(fmax - f4).min(f1).min(f3)
        } else {
            (fmax - f1).min(fmax - f3).min(f2).min(f4)
        };
        room.max(0.0)
    }
}

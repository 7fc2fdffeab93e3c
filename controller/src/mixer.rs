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
    /// then yaw is scaled down until it fits beside them (the exact largest fraction), then the collective is moved as little as
    /// possible to bring every rotor into range.
    pub fn mix(&self, roll: f64, pitch: f64, yaw: f64, thrust: f64) -> Mixed {
        let fmax = self.max_thrust;
        let (a, b, y, c0) = self.parts(roll, pitch, yaw, thrust);
        // Roll/pitch alone: rotor offsets (-b, +a, +b, -a) spread 2·max(|a|, |b|).
        let rp_spread = 2.0 * a.abs().max(b.abs());
        let attitude_scale = if rp_spread > fmax { fmax / rp_spread } else { 1.0 };
        let (a, b) = (a * attitude_scale, b * attitude_scale);
        let offsets = |ys: f64| [-b - ys, a + ys, b - ys, -a + ys];
        let range = |o: [f64; 4]| {
            o.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(*v), h.max(*v))
            })
        };
        // Yaw adds +t to rotors 2, 4 and −t to rotors 1, 3. With A = |a|, B = |b| the spread is
        // max(2·max(A, B), A + B + 2|t|) (work through the four rotor offsets), so the largest yaw
        // that fits is |t| ≤ (F_max − A − B)/2: closed form, no iteration.
        let room = 0.5 * (fmax - a.abs() - b.abs()).max(0.0);
        let yaw_scale = if y.abs() <= room { 1.0 } else { room / y.abs() };
        let o = offsets(y * yaw_scale);
        let (omin, omax) = range(o);
        // Collective: closest to the demand with every rotor in [0, F_max].
        // The spread fits, so -omin <= fmax - omax up to rounding; never let rounding invert the range
        // (f64::clamp panics on an inverted range).
        let lo = -omin;
        let c = c0.max(lo).min((fmax - omax).max(lo));
        let thrust = o.map(|oi| (c + oi).clamp(0.0, fmax));
        Mixed {
            thrust,
            attitude_scale,
            yaw_scale,
            saturated: attitude_scale < 1.0 || yaw_scale < 1.0 || c != c0,
        }
    }
}

//! The powertrain beyond the paper: first-order motors and a battery whose voltage sags under load.
//!
//! Both are off by default ([`Params::motor_time_constant`] = 0, [`Params::battery_cells`] = 0), and
//! then the plant never enters this module: its results are the paper model's, bit for bit.
//!
//! ## Motors
//! Each rotor's speed follows its command as Ω̇ = (Ω_cmd − Ω)/τ. The command is held over a step
//! (zero-order hold), so within it Ω(t) = Ω_cmd + (Ω₀ − Ω_cmd) e^{−(t − t₀)/τ} exactly: the
//! integrator evaluates the thrust k_f Ω² at its stage times from that closed form (no Euler step
//! on a stiff 5 ms mode inside a 1 ms sub-step).
//!
//! ## Battery
//! A pack of n cells in series with internal resistance R and capacity C (A·h): terminal voltage
//! V = E(SoC) − I R with E = n · OCV(SoC), the cell's resting voltage by state of charge (the
//! table [`LIPO_OCV`], interpolated linearly), and dSoC/dt = −I / (3600 C). The current is what
//! the rotors' electrical power P = Σ k_p Ω_i³ needs at that voltage: V I = P gives
//! I = (E − √(E² − 4 R P)) / (2R); past the pack's maximum power E²/(4R) the current is held at
//! E/(2R) (the pack delivers what it can). The sag takes thrust away: a motor's top speed is
//! proportional to its voltage, so the available thrust per rotor is F_max (V / V_full)², with
//! V_full = n · OCV(1).

use crate::params::Params;

/// A lithium-polymer cell's open-circuit (resting) voltage by state of charge, V: (SoC, OCV)
/// breakpoints, interpolated linearly. Our choice: a typical LiPo discharge curve (4.20 V full,
/// a plateau near 3.7–3.9 V, the knee below 10 %), the shape battery datasheets and the ArduPilot
/// and PX4 simulators' battery models share; exact values vary by cell.
pub const LIPO_OCV: [(f64, f64); 12] = [
    (0.0, 3.27),
    (0.05, 3.61),
    (0.1, 3.69),
    (0.2, 3.73),
    (0.3, 3.77),
    (0.4, 3.79),
    (0.5, 3.82),
    (0.6, 3.87),
    (0.7, 3.92),
    (0.8, 3.97),
    (0.9, 4.10),
    (1.0, 4.20),
];

/// One cell's open-circuit voltage at `soc` (clamped to [0, 1]), V.
pub fn cell_ocv(soc: f64) -> f64 {
    let s = soc.clamp(0.0, 1.0);
    let i = LIPO_OCV
        .windows(2)
        .position(|w| s <= w[1].0)
        .unwrap_or(LIPO_OCV.len() - 2);
    let ((s0, v0), (s1, v1)) = (LIPO_OCV[i], LIPO_OCV[i + 1]);
    v0 + (v1 - v0) * (s - s0) / (s1 - s0)
}

/// The battery's constants (its state, the state of charge, lives in the plant).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Battery {
    cells: f64,
    capacity_ah: f64,
    resistance: f64,
}

impl Battery {
    /// The battery of `params`, or `None` when it has none (an ideal supply).
    pub fn of(params: &Params) -> Option<Self> {
        (params.battery_cells > 0).then(|| Self {
            cells: f64::from(params.battery_cells),
            capacity_ah: params.battery_capacity,
            resistance: params.battery_resistance,
        })
    }

    /// Open-circuit voltage E(SoC), V.
    pub fn open_circuit(&self, soc: f64) -> f64 {
        self.cells * cell_ocv(soc)
    }

    /// The open-circuit voltage when full, V.
    pub fn full_voltage(&self) -> f64 {
        self.cells * cell_ocv(1.0)
    }

    /// Terminal voltage at `soc` while `current` A flows, V.
    pub fn terminal_voltage(&self, soc: f64, current: f64) -> f64 {
        self.open_circuit(soc) - current * self.resistance
    }

    /// The current that delivers electrical `power` W at `soc`, A (held at E/(2R) beyond the
    /// pack's maximum power).
    pub fn current_for_power(&self, soc: f64, power: f64) -> f64 {
        self.current_at(self.open_circuit(soc), power)
    }

    /// [`Battery::current_for_power`] at the open-circuit voltage `e` (V).
    pub fn current_at(&self, e: f64, power: f64) -> f64 {
        if self.resistance == 0.0 {
            return power / e;
        }
        let disc = e * e - 4.0 * self.resistance * power;
        if disc <= 0.0 {
            e / (2.0 * self.resistance)
        } else {
            // The smaller root, written to keep its digits when R P is small against E².
            2.0 * power / (e + disc.sqrt())
        }
    }

    /// The state of charge after `current` A for `dt` s (exact for a constant current).
    pub fn soc_after(&self, soc: f64, current: f64, dt: f64) -> f64 {
        soc - current * dt / (3600.0 * self.capacity_ah)
    }

    /// The fraction of the nominal maximum thrust the motors can give at terminal voltage `v`.
    pub fn thrust_fraction(&self, v: f64) -> f64 {
        (v.max(0.0) / self.full_voltage()).powi(2)
    }
}

/// The mean of k_f Ω(t)² over a step of length `h` that starts at `omega0` towards `command`
/// (Ω(t) = Ω_cmd + (Ω₀ − Ω_cmd) e^{−t/τ}): the thrust a rotor with lag delivered on average, what
/// the plant reports as applied. `e1` is the step's decay e^{−h/τ}, the same for every rotor.
pub fn mean_thrust_decayed(kf: f64, omega0: f64, command: f64, tau: f64, h: f64, e1: f64) -> f64 {
    let (a, b) = (command, omega0 - command);
    let e2 = e1 * e1;
    kf * (a * a + 2.0 * a * b * tau * (1.0 - e1) / h + b * b * tau * (1.0 - e2) / (2.0 * h))
}

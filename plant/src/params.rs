//! Physical and environmental parameters of the quadcopter.
//!
//! Every parameter carries its unit and its source: "paper table" for the values of the paper's Table
//! "Quadcopter Model Parameters", "our choice" (with the reason) for what the paper leaves out.

use serde::{Deserialize, Serialize};

use crate::PlantError;

/// The longest measurement latency, in sample periods: it bounds the samples the plant holds in
/// flight (a value from a file or an FMU host is never an allocation size unchecked).
pub const MAX_LATENCY_PERIODS: u32 = 100_000;

/// The dropout fields, in the order of [`Params::dropout`].
const DROPOUT_NAMES: [&str; 4] = [
    "dropout_attitude",
    "dropout_rates",
    "dropout_altitude",
    "dropout_position",
];

/// Parameters of the plant. `Params::default()` is the paper's airframe in the paper's noisy environment
/// (roll disturbance from 1 s and noisy sensors); [`Params::noise_free`] switches the environment off.
///
/// Deserialising fills missing fields from the defaults and refuses unknown ones, so a scenario file can
/// override only what it changes. Always call [`Params::validate`] (done by [`crate::Plant::new`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Mass m, kg. Paper table: 0.8.
    pub mass: f64,
    /// Arm length l (rotor centre to centre of mass), m. Paper table: 0.2.
    pub arm_length: f64,
    /// Gravity g, m/s². Paper table: 9.81. Zero is allowed (torque-free tests).
    pub gravity: f64,
    /// Force-to-torque coefficient c of eq. (4), m. Paper table: 3.0e-5, printed as kg·m²; in eq. (4)
    /// τ_ψ = c·(F2 − F1 + F4 − F3) it multiplies a force to give a torque, so it acts as a length. The
    /// consequence: yaw authority is tiny (about 1e-4 N·m at hover differential thrusts), so yaw responds
    /// slowly whatever the controller does.
    pub yaw_coefficient: f64,
    /// Body inertia about x, kg·m². Paper table: 2.28e-2.
    pub ixx: f64,
    /// Body inertia about y, kg·m². Paper table: 3.10e-2.
    pub iyy: f64,
    /// Body inertia about z, kg·m². Paper table: 4.40e-2.
    pub izz: f64,
    /// Rotor (motor + propeller) inertia I_m about its spin axis, kg·m². Paper table: 8.30e-5.
    pub rotor_inertia: f64,
    /// Thrust coefficient k_f in F = k_f·Ω², N·s²/rad². Our choice: 3.0e-6, a typical value for a
    /// 0.8 kg quadcopter with 8–10 inch propellers; it puts hover at Ω ≈ 809 rad/s (7 700 rpm). Only the
    /// gyroscopic term of eq. (14) uses it.
    pub thrust_coefficient: f64,
    /// Maximum thrust per rotor F_max, N. Our choice: 4.0, a thrust-to-weight ratio of about 2, common
    /// for this class; must exceed the hover thrust per rotor m·g/4 (1.962 N by default).
    pub max_thrust: f64,
    /// Whether the propeller gyroscopic torque of eq. (14) acts. Our choice: on (the paper includes it);
    /// off is for analytic tests such as torque-free rotation.
    pub gyroscopic: bool,
    /// Standard deviation of the attitude sensor noise (each Euler angle), rad. Our choice: 3e-4
    /// (0.017°), a navigation-grade INS; the paper says only "white noise". The paper's gains cannot
    /// take more without an estimator: their noise gains kp + kd/Tf + ka/Tf² are about 570 N·m/rad in
    /// roll and 1.7e5 N·m/rad in yaw, against 0.8 and 2.4e-4 N·m of authority, so at the 0.01 rad of a
    /// consumer AHRS every channel saturates on noise alone (and yaw does even at this level).
    pub noise_attitude: f64,
    /// Standard deviation of the gyro noise (each body rate), rad/s. Our choice: 3e-3, a good MEMS
    /// gyro sampled at 1 kHz.
    pub noise_rates: f64,
    /// Standard deviation of the altitude sensor noise, m. Our choice: 5e-3, a laser altimeter.
    pub noise_altitude: f64,
    /// Standard deviation of the position sensor noise (each axis), m. Our choice: 0.02, RTK-GNSS or
    /// motion-capture class.
    pub noise_position: f64,
    /// Long-run fraction of the attitude sensor's samples that are missing, in [0, 1). Our choice
    /// for all four groups: 0 (the paper's "missing measurements" are selectable, not default; the
    /// `step_dropout` experiment sweeps them). Each group runs its own two-state chain (see
    /// [`Params::dropout_burst_length`]) on its own draws.
    pub dropout_attitude: f64,
    /// Long-run fraction of the gyro's samples that are missing, in [0, 1).
    pub dropout_rates: f64,
    /// Long-run fraction of the altitude sensor's samples that are missing, in [0, 1).
    pub dropout_altitude: f64,
    /// Long-run fraction of the position sensor's samples that are missing, in [0, 1).
    pub dropout_position: f64,
    /// Mean length of a run of consecutive missing samples (a burst), in samples, >= 1. Each group is
    /// a two-state Markov chain (Gilbert's burst-loss model): a burst ends after each sample with
    /// probability 1/L and starts with probability a = p / (L (1 − p)), which makes the long-run
    /// missing fraction exactly p and the mean burst exactly L. That needs a <= 1, i.e.
    /// p <= L / (1 + L). Our choice: 1 (no two consecutive samples of a group missing). Independent
    /// draws are the special case L = 1 / (1 − p).
    pub dropout_burst_length: f64,
    /// Measurement latency in whole sample periods n: the sample [`crate::Plant::measure`] returns
    /// was taken n calls earlier (noise and dropout drawn when it was taken); the first n calls
    /// return every group missing (nothing has arrived yet). Our choice: 0. The paper names "the
    /// delay time" as the cause of its missing measurements but gives no value. At most
    /// [`MAX_LATENCY_PERIODS`].
    pub latency_periods: u32,
    /// Standard deviation of the roll disturbance, rad/s² (an angular acceleration d_φ added to eq. (11);
    /// the torque is ixx times this). Paper: "white noise, μ = 0, σ = 1"; the paper calls d an
    /// "angular acceleration disturbance", so we read σ = 1 in rad/s². Zero switches it off.
    pub disturbance_std: f64,
    /// Hold time of each disturbance sample, s: the white noise is a zero-order-held sequence of
    /// independent draws. Our choice: 0.01 (the paper gives no bandwidth).
    pub disturbance_hold: f64,
    /// Time at which the roll disturbance starts, s. Paper: 1.
    pub disturbance_start: f64,
    /// Longest RK4 sub-step, s: a step of length h is integrated with ceil(h / max_internal_step) equal
    /// sub-steps (and split where the disturbance changes). Our choice: 1e-3; the fastest closed-loop
    /// modes are well below 100 rad/s, where RK4 at 1 ms is accurate to far better than sensor noise.
    pub max_internal_step: f64,
    /// Parasitic (frame) drag coefficient along body x, N/(m/s)²: the frame feels
    /// D = −|v_a| diag(c_x, c_y, c_z) v_a, with v_a the body-frame velocity through the air (the
    /// vehicle's minus the wind's). Our choice: 0 (the paper's airframe has no drag); the airframe
    /// files give measured or published values. RotorPy's `c_Dx` (Folk et al., "RotorPy", 2023).
    pub drag_x: f64,
    /// Parasitic drag coefficient along body y, N/(m/s)². Default 0.
    pub drag_y: f64,
    /// Parasitic drag coefficient along body z, N/(m/s)². Default 0.
    pub drag_z: f64,
    /// Rotor (blade-flapping/induced) drag coefficient k_d, kg/rad: each rotor feels
    /// H = −Ω diag(k_d, k_d, k_z) v_i in the body frame, v_i the air velocity at its hub
    /// (v_a + ω × r_i), and its moment r_i × H acts on the body. The linear rotor-drag model RotorPy
    /// uses (after Faessler et al., "Differential flatness of quadrotor dynamics subject to rotor
    /// drag", RA-L 2018). Default 0.
    pub rotor_drag: f64,
    /// Induced-inflow coefficient k_z of the same model, kg/rad: a climb (v_z < 0, body z down)
    /// takes thrust away, a descent adds it. Default 0.
    pub rotor_inflow: f64,
    /// First-order motor time constant τ_m, s: each rotor's speed follows its command as
    /// Ω̇ = (Ω_cmd − Ω)/τ_m, with Ω_cmd = √(F_cmd / k_f) and the thrust k_f Ω². 0 (the default,
    /// the paper's reading) makes the rotors instant: the commanded thrust acts at once. The rotors
    /// start at the hover speed √(m g / 4 k_f) (a vehicle that starts trimmed).
    pub motor_time_constant: f64,
    /// Lowest rotor speed (idle), rad/s: the thrust cannot go below k_f Ω_min². Default 0.
    pub min_rotor_speed: f64,
    /// Battery cells in series; 0 (the default) is an ideal supply (no battery, no sag). With a
    /// battery the available thrust is max_thrust (V / V_full)², V the terminal voltage and
    /// V_full the pack's open-circuit voltage when full (4.2 V a cell): a motor's top speed is
    /// proportional to its voltage.
    pub battery_cells: u32,
    /// Battery capacity, A·h. Default 2.2 (a 3-cell 2.2 A·h pack, common on this class).
    pub battery_capacity: f64,
    /// Pack internal resistance, Ω: V = E(SoC) − I R. Default 0.03 (our choice, a healthy 3-cell
    /// pack; the ArduPilot simulator's `SIM_BATT_RES_OHM` plays the same role).
    pub battery_resistance: f64,
    /// State of charge at the start, in (0, 1]. Default 1.
    pub battery_soc: f64,
    /// Electrical power a rotor draws at speed Ω: P = k_p Ω³, W·s³/rad³. Our choice: 3.0e-8,
    /// from momentum theory for the paper's 0.8 kg vehicle on 10-inch propellers (about 8 W of
    /// ideal induced power a rotor at hover, over a figure of merit of 0.6 and a motor efficiency
    /// of 0.8: 16 W a rotor, 65 W in all).
    pub rotor_power_coefficient: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            mass: 0.8,
            arm_length: 0.2,
            gravity: 9.81,
            yaw_coefficient: 3.0e-5,
            ixx: 2.28e-2,
            iyy: 3.10e-2,
            izz: 4.40e-2,
            rotor_inertia: 8.30e-5,
            thrust_coefficient: 3.0e-6,
            max_thrust: 4.0,
            gyroscopic: true,
            noise_attitude: 3e-4,
            noise_rates: 3e-3,
            noise_altitude: 5e-3,
            noise_position: 0.02,
            dropout_attitude: 0.0,
            dropout_rates: 0.0,
            dropout_altitude: 0.0,
            dropout_position: 0.0,
            dropout_burst_length: 1.0,
            latency_periods: 0,
            disturbance_std: 1.0,
            disturbance_hold: 0.01,
            disturbance_start: 1.0,
            max_internal_step: 1e-3,
            drag_x: 0.0,
            drag_y: 0.0,
            drag_z: 0.0,
            rotor_drag: 0.0,
            rotor_inflow: 0.0,
            motor_time_constant: 0.0,
            min_rotor_speed: 0.0,
            battery_cells: 0,
            battery_capacity: 2.2,
            battery_resistance: 0.03,
            battery_soc: 1.0,
            rotor_power_coefficient: 3.0e-8,
        }
    }
}

impl Params {
    /// The paper's airframe with the environment switched off: no sensor noise, no dropout, no
    /// disturbance (paper Figs. 2–3).
    pub fn noise_free() -> Self {
        Self::default().without_sensor_noise().without_disturbance()
    }

    /// The same parameters with every sensor noise level and every dropout probability set to zero
    /// (the latency stays: a delay is not noise).
    pub fn without_sensor_noise(mut self) -> Self {
        self.noise_attitude = 0.0;
        self.noise_rates = 0.0;
        self.noise_altitude = 0.0;
        self.noise_position = 0.0;
        self.set_dropout(0.0);
        self
    }

    /// The same missing fraction `p` on every sensor group.
    pub fn set_dropout(&mut self, p: f64) {
        self.dropout_attitude = p;
        self.dropout_rates = p;
        self.dropout_altitude = p;
        self.dropout_position = p;
    }

    /// The missing fractions in the order attitude, rates, altitude, position.
    pub fn dropout(&self) -> [f64; 4] {
        [
            self.dropout_attitude,
            self.dropout_rates,
            self.dropout_altitude,
            self.dropout_position,
        ]
    }

    /// The same parameters with the roll disturbance switched off.
    pub fn without_disturbance(mut self) -> Self {
        self.disturbance_std = 0.0;
        self
    }

    /// Thrust per rotor that balances gravity, N.
    pub fn hover_thrust_per_rotor(&self) -> f64 {
        self.mass * self.gravity / 4.0
    }

    /// The longest step [`crate::Plant::step`] takes: [`crate::MAX_SUBSTEPS`] internal steps, s.
    /// Each disturbance hold is at least one internal step, so with the disturbance on, a hold
    /// shorter than `max_internal_step` bounds it too (without that a tiny hold is a hang).
    pub fn max_step(&self) -> f64 {
        let sub = if self.disturbance_std > 0.0 {
            self.max_internal_step.min(self.disturbance_hold)
        } else {
            self.max_internal_step
        };
        crate::MAX_SUBSTEPS as f64 * sub
    }

    /// Checks every parameter, each on its own and against the others; the error names the first
    /// offending one.
    pub fn validate(&self) -> Result<(), PlantError> {
        self.check_ranges()?;
        self.check_consistency()
    }

    /// Checks each parameter against its own range only (finite, sign, [0, 1) for a fraction): what
    /// can be refused the moment one value is set, e.g. by the FMU's fmi2SetReal, where the others
    /// may not have their final values yet.
    pub fn check_ranges(&self) -> Result<(), PlantError> {
        let positive = [
            ("mass", self.mass),
            ("arm_length", self.arm_length),
            ("ixx", self.ixx),
            ("iyy", self.iyy),
            ("izz", self.izz),
            ("thrust_coefficient", self.thrust_coefficient),
            ("max_thrust", self.max_thrust),
            ("disturbance_hold", self.disturbance_hold),
            ("max_internal_step", self.max_internal_step),
            ("dropout_burst_length", self.dropout_burst_length),
            ("battery_capacity", self.battery_capacity),
            ("battery_soc", self.battery_soc),
        ];
        let non_negative = [
            ("gravity", self.gravity),
            ("yaw_coefficient", self.yaw_coefficient),
            ("rotor_inertia", self.rotor_inertia),
            ("noise_attitude", self.noise_attitude),
            ("noise_rates", self.noise_rates),
            ("noise_altitude", self.noise_altitude),
            ("noise_position", self.noise_position),
            ("dropout_attitude", self.dropout_attitude),
            ("dropout_rates", self.dropout_rates),
            ("dropout_altitude", self.dropout_altitude),
            ("dropout_position", self.dropout_position),
            ("disturbance_std", self.disturbance_std),
            ("disturbance_start", self.disturbance_start),
            ("drag_x", self.drag_x),
            ("drag_y", self.drag_y),
            ("drag_z", self.drag_z),
            ("rotor_drag", self.rotor_drag),
            ("rotor_inflow", self.rotor_inflow),
            ("motor_time_constant", self.motor_time_constant),
            ("min_rotor_speed", self.min_rotor_speed),
            ("battery_resistance", self.battery_resistance),
            ("rotor_power_coefficient", self.rotor_power_coefficient),
        ];
        for (name, value) in positive.iter().chain(non_negative.iter()) {
            if !value.is_finite() {
                return Err(invalid(name, *value, "must be finite"));
            }
        }
        for (name, value) in positive {
            if value <= 0.0 {
                return Err(invalid(name, value, "must be > 0"));
            }
        }
        for (name, value) in non_negative {
            if value < 0.0 {
                return Err(invalid(name, value, "must be >= 0"));
            }
        }
        for (name, p) in DROPOUT_NAMES.into_iter().zip(self.dropout()) {
            if p >= 1.0 {
                return Err(invalid(
                    name,
                    p,
                    "must be < 1 (a sensor that never delivers is not a sensor)",
                ));
            }
        }
        if self.dropout_burst_length < 1.0 {
            return Err(invalid(
                "dropout_burst_length",
                self.dropout_burst_length,
                "must be >= 1 (a burst is at least one missing sample)",
            ));
        }
        if self.battery_soc > 1.0 {
            return Err(invalid("battery_soc", self.battery_soc, "must be in (0, 1]"));
        }
        if self.battery_cells > MAX_BATTERY_CELLS {
            return Err(invalid(
                "battery_cells",
                f64::from(self.battery_cells),
                &format!("must be <= {MAX_BATTERY_CELLS} (0: no battery)"),
            ));
        }
        if self.latency_periods > MAX_LATENCY_PERIODS {
            return Err(invalid(
                "latency_periods",
                f64::from(self.latency_periods),
                &format!("must be <= {MAX_LATENCY_PERIODS} (the plant keeps that many samples in flight)"),
            ));
        }
        Ok(())
    }

    /// The checks that involve several parameters.
    fn check_consistency(&self) -> Result<(), PlantError> {
        let l = self.dropout_burst_length;
        for (name, p) in DROPOUT_NAMES.into_iter().zip(self.dropout()) {
            if p > l / (1.0 + l) {
                return Err(invalid(
                    name,
                    p,
                    &format!(
                        "with dropout_burst_length = {l} the missing fraction can be at most L/(1+L) = {:.4} (longer bursts allow more)",
                        l / (1.0 + l)
                    ),
                ));
            }
        }
        // A rigid body's principal inertias obey the triangle inequality; a violation is a typo.
        for (name, value, a, b) in [
            ("ixx", self.ixx, self.iyy, self.izz),
            ("iyy", self.iyy, self.izz, self.ixx),
            ("izz", self.izz, self.ixx, self.iyy),
        ] {
            if value > a + b {
                return Err(invalid(
                    name,
                    value,
                    "violates the triangle inequality of principal inertias (each <= sum of the other two)",
                ));
            }
        }
        let hover = self.hover_thrust_per_rotor();
        if self.max_thrust <= hover {
            return Err(PlantError::InvalidParameter {
                name: "max_thrust",
                value: self.max_thrust,
                reason: format!("must exceed the hover thrust per rotor m*g/4 = {hover:.4} N"),
            });
        }
        let idle = self.thrust_coefficient * self.min_rotor_speed.powi(2);
        if self.min_rotor_speed > 0.0 && idle >= hover {
            return Err(invalid(
                "min_rotor_speed",
                self.min_rotor_speed,
                &format!(
                    "its idle thrust k_f Ω_min² = {idle:.4} N reaches the hover thrust per rotor {hover:.4} N: the vehicle could not descend"
                ),
            ));
        }
        if self.battery_cells > 0 {
            let sag = self.full_thrust_fraction_at_hover();
            if (sag * self.max_thrust).partial_cmp(&hover) != Some(std::cmp::Ordering::Greater) {
                return Err(invalid(
                    "battery_resistance",
                    self.battery_resistance,
                    &format!(
                        "a full battery's sag at hover leaves {:.4} N a rotor, not more than the hover thrust {hover:.4} N",
                        sag * self.max_thrust
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Whether any aerodynamic drag acts (frame or rotor).
    pub fn has_drag(&self) -> bool {
        self.drag_x > 0.0
            || self.drag_y > 0.0
            || self.drag_z > 0.0
            || self.rotor_drag > 0.0
            || self.rotor_inflow > 0.0
    }

    /// Whether anything beyond the paper's model acts on the rotors: motor lag, an idle speed or
    /// a battery. False keeps the plant on the paper's path, bit for bit.
    pub fn has_powertrain(&self) -> bool {
        self.motor_time_constant > 0.0 || self.min_rotor_speed > 0.0 || self.battery_cells > 0
    }

    /// The hover rotor speed √(m g / 4 k_f), rad/s.
    pub fn hover_rotor_speed(&self) -> f64 {
        (self.hover_thrust_per_rotor() / self.thrust_coefficient).sqrt()
    }

    /// The fraction of `max_thrust` a full battery leaves while it holds hover:
    /// (V / V_full)² at the hover draw (1 without a battery).
    pub fn full_thrust_fraction_at_hover(&self) -> f64 {
        match crate::rotors::Battery::of(self) {
            None => 1.0,
            Some(b) => {
                let w = self.hover_rotor_speed();
                let power = 4.0 * self.rotor_power_coefficient * w * w * w;
                let v = b.terminal_voltage(self.battery_soc, b.current_for_power(self.battery_soc, power));
                (v / b.full_voltage()).powi(2)
            }
        }
    }
}

/// The most cells a pack may have (a value from a file or an FMU host is checked before use).
pub const MAX_BATTERY_CELLS: u32 = 24;

fn invalid(name: &'static str, value: f64, reason: &str) -> PlantError {
    PlantError::InvalidParameter {
        name,
        value,
        reason: reason.to_owned(),
    }
}

//! The one table of the FMU's variables. modelDescription.xml, the documentation page, the GUID and
//! the C layer's value-reference lookup are all derived from it.

use std::sync::OnceLock;

use plant::Params;

use crate::model::Model;

/// A variable's base type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ty {
    /// fmi2Real.
    Real,
    /// fmi2Integer.
    Integer,
    /// fmi2Boolean.
    Boolean,
}

/// A value of one of the base types.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// Real.
    Real(f64),
    /// Integer.
    Integer(i32),
    /// Boolean.
    Boolean(bool),
}

impl Value {
    /// The base type.
    pub fn ty(&self) -> Ty {
        match self {
            Value::Real(_) => Ty::Real,
            Value::Integer(_) => Ty::Integer,
            Value::Boolean(_) => Ty::Boolean,
        }
    }
    fn real(self) -> f64 {
        if let Value::Real(x) = self { x } else { f64::NAN }
    }
    fn boolean(self) -> bool {
        matches!(self, Value::Boolean(true))
    }
    fn integer(self) -> i32 {
        if let Value::Integer(i) = self { i } else { 0 }
    }
}

/// Causality of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Fixed parameter, settable before initialisation.
    Parameter,
    /// Input, settable at any communication point.
    Input,
    /// Output, computed.
    Output,
    /// Computed, not an output: the state derivatives `der(…)` (Model Exchange's unknowns).
    Local,
}

/// One row of the table.
pub struct Var {
    /// Name (flat naming convention, dots for structure).
    pub name: &'static str,
    /// Base type.
    pub ty: Ty,
    /// Causality.
    pub causality: Causality,
    /// Unit, or "" for none.
    pub unit: &'static str,
    /// What it is and where its default comes from.
    pub description: &'static str,
    /// Reads the value.
    pub get: fn(&Model) -> Value,
    /// Writes the value (parameters and inputs only).
    pub set: Option<fn(&mut Model, Value)>,
    /// A Real that changes only at events (a sensor sample, a disturbance hold): variability
    /// "discrete", so a Model Exchange host reads it as constant between events.
    pub sampled: bool,
}

impl Var {
    /// True for parameters.
    pub fn is_parameter(&self) -> bool {
        self.causality == Causality::Parameter
    }

    /// The start value (parameters and inputs), from a default model.
    pub fn start(&self) -> Option<Value> {
        self.start_in(default_model())
    }

    /// The start value in an FMU whose variables start from `defaults` (an airframe's FMU).
    pub fn start_in(&self, defaults: &Model) -> Option<Value> {
        matches!(self.causality, Causality::Parameter | Causality::Input).then(|| (self.get)(defaults))
    }

    /// For `der(NAME)`: the value reference of the state NAME it is the derivative of.
    pub fn derivative_of(&self) -> Option<u32> {
        let state = self.name.strip_prefix("der(")?.strip_suffix(')')?;
        vr(state)
    }
}

fn default_model() -> &'static Model {
    static M: OnceLock<Model> = OnceLock::new();
    M.get_or_init(Model::default)
}

macro_rules! param {
    ($field:ident, $unit:expr, $desc:expr) => {
        Var {
            name: concat!("param.", stringify!($field)),
            ty: Ty::Real,
            causality: Causality::Parameter,
            unit: $unit,
            description: $desc,
            get: |m| Value::Real(m.params.$field),
            set: Some(|m, v| m.params.$field = v.real()),
            sampled: false,
        }
    };
}

macro_rules! real {
    ($name:expr, $causality:expr, $unit:expr, $desc:expr, $get:expr, $set:expr) => {
        Var {
            name: $name,
            ty: Ty::Real,
            causality: $causality,
            unit: $unit,
            description: $desc,
            get: $get,
            set: $set,
            sampled: false,
        }
    };
}

macro_rules! initial {
    ($name:expr, $i:expr, $unit:expr, $desc:expr) => {
        real!(
            concat!("initial.", $name),
            Causality::Parameter,
            $unit,
            $desc,
            |m| Value::Real(m.initial[$i]),
            Some(|m, v| m.initial[$i] = v.real())
        )
    };
}

macro_rules! truth {
    ($name:expr, $i:expr, $unit:expr, $desc:expr) => {
        real!(
            $name,
            Causality::Output,
            $unit,
            $desc,
            |m| Value::Real(m.truth().x[$i]),
            None
        )
    };
}

macro_rules! meas {
    ($name:expr, $i:expr, $unit:expr, $desc:expr) => {
        Var {
            sampled: true,
            ..real!(
                concat!("meas.", $name),
                Causality::Output,
                $unit,
                $desc,
                |m| Value::Real(m.meas[$i]),
                None
            )
        }
    };
}

macro_rules! der {
    ($name:expr, $i:expr, $unit:expr) => {
        real!(
            concat!("der(", $name, ")"),
            Causality::Local,
            $unit,
            concat!(
                "Time derivative of ",
                $name,
                " (Model Exchange: the dynamics at the current state, inputs and disturbance)"
            ),
            |m| Value::Real(m.derivative()[$i]),
            None
        )
    };
}

mod air;
mod lookup;
pub use lookup::{derivatives, states, vr};

/// The table, in value-reference order: the value reference of a variable is its index.
pub fn variables() -> &'static [Var] {
    static VARS: OnceLock<Vec<Var>> = OnceLock::new();
    VARS.get_or_init(build)
}

fn build() -> Vec<Var> {
    // Keep the plant's parameter list complete: this destructuring fails to compile when a field is
    // added to plant::Params and not to the table.
    let Params {
        mass: _,
        arm_length: _,
        gravity: _,
        yaw_coefficient: _,
        ixx: _,
        iyy: _,
        izz: _,
        rotor_inertia: _,
        thrust_coefficient: _,
        max_thrust: _,
        gyroscopic: _,
        noise_attitude: _,
        noise_rates: _,
        noise_altitude: _,
        noise_position: _,
        dropout_attitude: _,
        dropout_rates: _,
        dropout_altitude: _,
        dropout_position: _,
        dropout_burst_length: _,
        latency_periods: _,
        disturbance_std: _,
        disturbance_hold: _,
        disturbance_start: _,
        max_internal_step: _,
        drag_x: _,
        drag_y: _,
        drag_z: _,
        rotor_drag: _,
        rotor_inflow: _,
        motor_time_constant: _,
        min_rotor_speed: _,
        battery_cells: _,
        battery_capacity: _,
        battery_resistance: _,
        battery_soc: _,
        rotor_power_coefficient: _,
    } = Params::default();
    let mut table = vec![
        param!(mass, "kg", "Mass m (paper table)"),
        param!(arm_length, "m", "Arm length l (paper table)"),
        param!(gravity, "m/s2", "Gravity g (paper table)"),
        param!(
            yaw_coefficient,
            "m",
            "Force-to-torque coefficient c of eq. (4) (paper table, printed kg m2; acts as a length)"
        ),
        param!(ixx, "kg.m2", "Body inertia about x (paper table)"),
        param!(iyy, "kg.m2", "Body inertia about y (paper table)"),
        param!(izz, "kg.m2", "Body inertia about z (paper table)"),
        param!(
            rotor_inertia,
            "kg.m2",
            "Rotor inertia Im of eq. (14) (paper table)"
        ),
        param!(
            thrust_coefficient,
            "N.s2",
            "Thrust coefficient kf in F = kf Omega^2 (our choice)"
        ),
        param!(
            max_thrust,
            "N",
            "Largest thrust per rotor (our choice, thrust-to-weight about 2)"
        ),
        param!(
            noise_attitude,
            "rad",
            "Attitude sensor noise standard deviation (our choice)"
        ),
        param!(noise_rates, "rad/s", "Gyro noise standard deviation (our choice)"),
        param!(
            noise_altitude,
            "m",
            "Altitude sensor noise standard deviation (our choice)"
        ),
        param!(
            noise_position,
            "m",
            "Position sensor noise standard deviation (our choice)"
        ),
        param!(
            dropout_attitude,
            "1",
            "Long-run fraction of attitude samples missing, in [0, 1) (our choice: 0)"
        ),
        param!(
            disturbance_std,
            "rad/s2",
            "Roll disturbance standard deviation (paper: sigma = 1)"
        ),
        param!(
            disturbance_hold,
            "s",
            "Hold time of each disturbance sample (our choice)"
        ),
        param!(
            disturbance_start,
            "s",
            "Start time of the roll disturbance (paper: 1 s)"
        ),
        param!(max_internal_step, "s", "Longest RK4 sub-step (our choice)"),
        initial!("north", 0, "m", "Initial north position x"),
        initial!("east", 1, "m", "Initial east position y"),
        initial!("altitude", 2, "m", "Initial altitude h = -z (paper: 50 m)"),
        initial!("phi", 3, "rad", "Initial roll"),
        initial!("theta", 4, "rad", "Initial pitch"),
        initial!("psi", 5, "rad", "Initial yaw"),
        initial!("u", 6, "m/s", "Initial body velocity u"),
        initial!("v", 7, "m/s", "Initial body velocity v"),
        initial!("w", 8, "m/s", "Initial body velocity w"),
        initial!("p", 9, "rad/s", "Initial roll rate"),
        initial!("q", 10, "rad/s", "Initial pitch rate"),
        initial!("r", 11, "rad/s", "Initial yaw rate"),
        real!(
            "F1",
            Causality::Input,
            "N",
            "Rotor 1 thrust command (saturated to [0, max_thrust])",
            |m| Value::Real(m.thrust[0]),
            Some(|m, v| m.thrust[0] = v.real())
        ),
        real!(
            "F2",
            Causality::Input,
            "N",
            "Rotor 2 thrust command",
            |m| Value::Real(m.thrust[1]),
            Some(|m, v| m.thrust[1] = v.real())
        ),
        real!(
            "F3",
            Causality::Input,
            "N",
            "Rotor 3 thrust command",
            |m| Value::Real(m.thrust[2]),
            Some(|m, v| m.thrust[2] = v.real())
        ),
        real!(
            "F4",
            Causality::Input,
            "N",
            "Rotor 4 thrust command",
            |m| Value::Real(m.thrust[3]),
            Some(|m, v| m.thrust[3] = v.real())
        ),
        truth!("x", 0, "m", "True north position (NED)"),
        truth!("y", 1, "m", "True east position"),
        truth!("z", 2, "m", "True down position"),
        truth!("u", 3, "m/s", "True body velocity u"),
        truth!("v", 4, "m/s", "True body velocity v"),
        truth!("w", 5, "m/s", "True body velocity w"),
        truth!("phi", 6, "rad", "True roll"),
        truth!("theta", 7, "rad", "True pitch"),
        truth!("psi", 8, "rad", "True yaw"),
        truth!("p", 9, "rad/s", "True roll rate"),
        truth!("q", 10, "rad/s", "True pitch rate"),
        truth!("r", 11, "rad/s", "True yaw rate"),
        real!(
            "altitude",
            Causality::Output,
            "m",
            "True altitude h = -z",
            |m| Value::Real(m.truth().altitude()),
            None
        ),
        meas!(
            "phi",
            0,
            "rad",
            "Measured roll (held while the attitude sensor drops out)"
        ),
        meas!("theta", 1, "rad", "Measured pitch"),
        meas!("psi", 2, "rad", "Measured yaw"),
        meas!("p", 3, "rad/s", "Measured roll rate"),
        meas!("q", 4, "rad/s", "Measured pitch rate"),
        meas!("r", 5, "rad/s", "Measured yaw rate"),
        meas!("altitude", 6, "m", "Measured altitude"),
        meas!("x", 7, "m", "Measured north position"),
        meas!("y", 8, "m", "Measured east position"),
        meas!("z", 9, "m", "Measured down position"),
        real!(
            "applied.F1",
            Causality::Output,
            "N",
            "Rotor 1 thrust applied in the last step (after saturation)",
            |m| Value::Real(m.applied_thrust()[0]),
            None
        ),
        real!(
            "applied.F2",
            Causality::Output,
            "N",
            "Rotor 2 thrust applied",
            |m| Value::Real(m.applied_thrust()[1]),
            None
        ),
        real!(
            "applied.F3",
            Causality::Output,
            "N",
            "Rotor 3 thrust applied",
            |m| Value::Real(m.applied_thrust()[2]),
            None
        ),
        real!(
            "applied.F4",
            Causality::Output,
            "N",
            "Rotor 4 thrust applied",
            |m| Value::Real(m.applied_thrust()[3]),
            None
        ),
        Var {
            sampled: true,
            ..real!(
                "roll_disturbance",
                Causality::Output,
                "rad/s2",
                "Roll disturbance acting in the last step (Model Exchange: now; it changes at time events)",
                |m| Value::Real(m.plant.as_ref().map_or(0.0, |p| p.roll_disturbance())),
                None
            )
        },
        Var {
            name: "param.seed",
            ty: Ty::Integer,
            causality: Causality::Parameter,
            unit: "",
            description: "Seed of every random draw (disturbance and sensor noise): its low 32 bits, read as unsigned (param.seed_high holds the high ones)",
            get: |m| Value::Integer(m.seed),
            set: Some(|m, v| m.seed = v.integer()),
            sampled: false,
        },
        Var {
            name: "param.gyroscopic",
            ty: Ty::Boolean,
            causality: Causality::Parameter,
            unit: "",
            description: "Whether the propeller gyroscopic torque of eq. (14) acts",
            get: |m| Value::Boolean(m.params.gyroscopic),
            set: Some(|m, v| m.params.gyroscopic = v.boolean()),
            sampled: false,
        },
        Var {
            name: "disturbance_enabled",
            ty: Ty::Boolean,
            causality: Causality::Input,
            unit: "",
            description: "Roll disturbance switch",
            get: |m| Value::Boolean(m.disturbance_on),
            set: Some(|m, v| m.disturbance_on = v.boolean()),
            sampled: false,
        },
        Var {
            name: "meas.attitude_valid",
            ty: Ty::Boolean,
            causality: Causality::Output,
            unit: "",
            description: "False when the attitude sensor dropped out this sample",
            get: |m| Value::Boolean(m.valid[0]),
            set: None,
            sampled: false,
        },
        Var {
            name: "meas.rates_valid",
            ty: Ty::Boolean,
            causality: Causality::Output,
            unit: "",
            description: "False when the gyro dropped out",
            get: |m| Value::Boolean(m.valid[1]),
            set: None,
            sampled: false,
        },
        Var {
            name: "meas.altitude_valid",
            ty: Ty::Boolean,
            causality: Causality::Output,
            unit: "",
            description: "False when the altitude sensor dropped out",
            get: |m| Value::Boolean(m.valid[2]),
            set: None,
            sampled: false,
        },
        Var {
            name: "meas.position_valid",
            ty: Ty::Boolean,
            causality: Causality::Output,
            unit: "",
            description: "False when the position sensor dropped out",
            get: |m| Value::Boolean(m.valid[3]),
            set: None,
            sampled: false,
        },
        // Last, so that every earlier value reference stays what it was.
        Var {
            name: "param.seed_high",
            ty: Ty::Integer,
            causality: Causality::Parameter,
            unit: "",
            description: "High 32 bits of the seed, read as unsigned (seed = high * 2^32 + low)",
            get: |m| Value::Integer(m.seed_high),
            set: Some(|m, v| m.seed_high = v.integer()),
            sampled: false,
        },
        param!(
            dropout_rates,
            "1",
            "Long-run fraction of gyro samples missing, in [0, 1) (our choice: 0)"
        ),
        param!(
            dropout_altitude,
            "1",
            "Long-run fraction of altitude samples missing, in [0, 1) (our choice: 0)"
        ),
        param!(
            dropout_position,
            "1",
            "Long-run fraction of position samples missing, in [0, 1) (our choice: 0)"
        ),
        param!(
            dropout_burst_length,
            "1",
            "Mean length of a run of missing samples, >= 1; each fraction must be <= L/(1+L) (our choice: 1)"
        ),
        Var {
            name: "param.latency_periods",
            ty: Ty::Integer,
            causality: Causality::Parameter,
            unit: "",
            description: "Measurement latency in communication steps: meas.* are the sample taken that many steps earlier (our choice: 0)",
            get: |m| Value::Integer(i32::try_from(m.params.latency_periods).unwrap_or(i32::MAX)),
            // A negative value is kept as is (wrapped) and refused by the range check of `set`.
            set: Some(|m, v| m.params.latency_periods = v.integer() as u32),
            sampled: false,
        },
        // Model Exchange (after the rest, so every earlier value reference stays what it was).
        real!(
            "param.sample_period",
            Causality::Parameter,
            "s",
            "Model Exchange only: the sensors are sampled at time events every this many seconds from the start time (Co-Simulation samples them at every communication point) (our choice: 0.001, the paper's step)",
            |m| Value::Real(m.sample_period),
            Some(|m, v| m.sample_period = v.real())
        ),
        der!("x", 0, "m/s"),
        der!("y", 1, "m/s"),
        der!("z", 2, "m/s"),
        der!("u", 3, "m/s2"),
        der!("v", 4, "m/s2"),
        der!("w", 5, "m/s2"),
        der!("phi", 6, "rad/s"),
        der!("theta", 7, "rad/s"),
        der!("psi", 8, "rad/s"),
        der!("p", 9, "rad/s2"),
        der!("q", 10, "rad/s2"),
        der!("r", 11, "rad/s2"),
        // After the rest, so every earlier value reference stays what it was.
        Var {
            sampled: true,
            ..real!(
                "meas.taken",
                Causality::Output,
                "s",
                "When the sample in meas.* was taken (simulation time): the communication time minus the latency, held while every sensor group is missing",
                |m| Value::Real(m.taken),
                None
            )
        },
    ];
    table.extend(air::rows());
    table
}

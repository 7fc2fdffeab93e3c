//! The one variable table of each component FMU: what a controller and an estimator take and give,
//! in the protocol's signals. The model description, the GUID, the value references and what each
//! Get/Set touches all come from it.
//!
//! The names are the plant FMU's where a signal is the same (`meas.phi`, `applied.F1`), so that a
//! master wiring a system by names (an SSP) connects plant, estimator and controller without a map,
//! and the estimator's `xhat.*` outputs are the controller's `xhat.*` inputs.

use controller::ControllerGains;
use plant::STATE_NAMES;

use crate::config::{ComponentConfig, Role};

/// A variable's FMI type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ty {
    /// fmi2Real.
    Real,
    /// fmi2Integer.
    Integer,
    /// fmi2Boolean.
    Boolean,
}

/// A variable's causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Set before initialisation (`variability="fixed"`): the law is built from it.
    Parameter,
    /// Set by the master before each step.
    Input,
    /// Written by each step.
    Output,
}

/// Where a variable's value lives in the instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// The i-th gain of [`ControllerGains::named_values`].
    Gain(usize),
    /// The seed's low (0) or high (1) 32 bits.
    Seed(usize),
    /// The i-th Real input.
    RealIn(usize),
    /// The i-th Boolean input.
    BoolIn(usize),
    /// The i-th Real output.
    RealOut(usize),
    /// The i-th Boolean output.
    BoolOut(usize),
}

/// One variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Var {
    /// Name (structured: `group.signal`).
    pub name: String,
    /// Type.
    pub ty: Ty,
    /// Causality.
    pub causality: Causality,
    /// Unit (Reals only; empty: none).
    pub unit: &'static str,
    /// What it is.
    pub description: String,
    /// Where its value lives.
    pub slot: Slot,
}

/// The variables of a controller FMU's Real inputs, in [`Slot::RealIn`] order: r_k (attitude,
/// altitude, the trajectory's position, acceleration and velocity), x̂_k, the estimated parameters.
pub const CONTROLLER_REAL_IN: usize = 25;
/// Its Boolean inputs: which optional parts of r_k and of x̂'s message are present.
pub const CONTROLLER_BOOL_IN: usize = 4;
/// Its Real outputs: F1..F4, the channel demands, the attitude references.
pub const CONTROLLER_REAL_OUT: usize = 11;
/// Its Boolean outputs: the mixer cut, a command record is present.
pub const CONTROLLER_BOOL_OUT: usize = 2;

/// An estimator FMU's Real inputs: y_k's ten values, its stamp, the applied thrust.
pub const ESTIMATOR_REAL_IN: usize = 15;
/// Its Boolean inputs: the four sensor groups' validity.
pub const ESTIMATOR_BOOL_IN: usize = 4;
/// Its Real outputs: x̂_k, σ_k, mass and roll bias.
pub const ESTIMATOR_REAL_OUT: usize = 26;
/// Its Boolean outputs: σ, the parameters and the health are stated; the health flag.
pub const ESTIMATOR_BOOL_OUT: usize = 4;

/// A reference FMU's Real outputs: r(t)'s attitude, altitude, position, acceleration, velocity.
pub const REFERENCE_REAL_OUT: usize = 11;
/// Its Boolean outputs: which optional parts r(t) has.
pub const REFERENCE_BOOL_OUT: usize = 3;

/// The reference's signals, in the controller's input order (`ref.*`, unit): the names are the
/// controller FMU's inputs, so a master wires them by name.
pub const REFERENCE: [(&str, &str); 11] = [
    ("ref.phi", "rad"),
    ("ref.theta", "rad"),
    ("ref.psi", "rad"),
    ("ref.altitude", "m"),
    ("ref.north", "m"),
    ("ref.east", "m"),
    ("ref.accel_north", "m/s2"),
    ("ref.accel_east", "m/s2"),
    ("ref.vel_north", "m/s"),
    ("ref.vel_east", "m/s"),
    ("ref.vel_up", "m/s"),
];
/// Its flags, in the controller's Boolean input order.
pub const REFERENCE_VALID: [&str; 3] = [
    "ref.position_valid",
    "ref.acceleration_valid",
    "ref.velocity_valid",
];

/// The state's units, in [`STATE_NAMES`] order.
const STATE_UNITS: [&str; 12] = [
    "m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s",
];

/// The short name of each state (`x`, `phi`): [`STATE_NAMES`] without the unit.
pub fn state_short(i: usize) -> &'static str {
    const SHORT: [&str; 12] = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"];
    SHORT[i]
}

/// The sensor values' names, as the plant FMU publishes them.
pub const MEAS: [(&str, &str); 10] = [
    ("meas.phi", "rad"),
    ("meas.theta", "rad"),
    ("meas.psi", "rad"),
    ("meas.p", "rad/s"),
    ("meas.q", "rad/s"),
    ("meas.r", "rad/s"),
    ("meas.altitude", "m"),
    ("meas.x", "m"),
    ("meas.y", "m"),
    ("meas.z", "m"),
];

/// The sensor groups' validity flags, as the plant FMU publishes them.
pub const MEAS_VALID: [&str; 4] = [
    "meas.attitude_valid",
    "meas.rates_valid",
    "meas.altitude_valid",
    "meas.position_valid",
];

struct Table(Vec<Var>);

impl Table {
    fn push(
        &mut self,
        name: impl Into<String>,
        ty: Ty,
        causality: Causality,
        unit: &'static str,
        description: impl Into<String>,
        slot: Slot,
    ) {
        self.0.push(Var {
            name: name.into(),
            ty,
            causality,
            unit,
            description: description.into(),
            slot,
        });
    }
    fn real_in(&mut self, name: impl Into<String>, unit: &'static str, d: impl Into<String>, i: usize) {
        self.push(name, Ty::Real, Causality::Input, unit, d, Slot::RealIn(i));
    }
    fn bool_in(&mut self, name: impl Into<String>, d: impl Into<String>, i: usize) {
        self.push(name, Ty::Boolean, Causality::Input, "", d, Slot::BoolIn(i));
    }
    fn real_out(&mut self, name: impl Into<String>, unit: &'static str, d: impl Into<String>, i: usize) {
        self.push(name, Ty::Real, Causality::Output, unit, d, Slot::RealOut(i));
    }
    fn bool_out(&mut self, name: impl Into<String>, d: impl Into<String>, i: usize) {
        self.push(name, Ty::Boolean, Causality::Output, "", d, Slot::BoolOut(i));
    }
}

/// The variables of the FMU `config` describes.
pub fn variables(config: &ComponentConfig, gains: Option<&ControllerGains>) -> Vec<Var> {
    let mut t = Table(Vec::new());
    match config.role {
        Role::Controller => {
            if let Some(g) = gains {
                for (i, (name, _)) in g.named_values().into_iter().enumerate() {
                    let d = format!(
                        "Gain `{name}` of the {} gains (as in the gains file)",
                        g.kind().name()
                    );
                    t.push(name, Ty::Real, Causality::Parameter, "", d, Slot::Gain(i));
                }
            }
            for (i, a) in ["phi", "theta", "psi"].iter().enumerate() {
                t.real_in(format!("ref.{a}"), "rad", format!("r_k: the {a} reference"), i);
            }
            t.real_in("ref.altitude", "m", "r_k: the altitude reference", 3);
            t.real_in(
                "ref.north",
                "m",
                "r_k: the trajectory's north position (when ref.position_valid)",
                4,
            );
            t.real_in(
                "ref.east",
                "m",
                "r_k: the trajectory's east position (when ref.position_valid)",
                5,
            );
            t.real_in(
                "ref.accel_north",
                "m/s2",
                "r_k: the trajectory's north acceleration (when ref.acceleration_valid)",
                6,
            );
            t.real_in(
                "ref.accel_east",
                "m/s2",
                "r_k: the trajectory's east acceleration (when ref.acceleration_valid)",
                7,
            );
            t.real_in(
                "ref.vel_north",
                "m/s",
                "r_k: the trajectory's north velocity (when ref.velocity_valid)",
                8,
            );
            t.real_in(
                "ref.vel_east",
                "m/s",
                "r_k: the trajectory's east velocity (when ref.velocity_valid)",
                9,
            );
            t.real_in(
                "ref.vel_up",
                "m/s",
                "r_k: the trajectory's climb velocity (when ref.velocity_valid)",
                10,
            );
            for (i, (unit, name)) in STATE_UNITS.iter().zip(STATE_NAMES).enumerate() {
                t.real_in(
                    format!("xhat.{}", state_short(i)),
                    unit,
                    format!("x̂_k: {name}"),
                    11 + i,
                );
            }
            t.real_in(
                "param.mass",
                "kg",
                "The mass the estimator estimated with x̂_k (when param.valid)",
                23,
            );
            t.real_in(
                "param.roll_bias",
                "rad/s2",
                "The roll bias the estimator estimated with x̂_k (when param.valid)",
                24,
            );
            t.bool_in("ref.position_valid", "r_k carries a trajectory position", 0);
            t.bool_in(
                "ref.acceleration_valid",
                "r_k carries a trajectory acceleration",
                1,
            );
            t.bool_in("ref.velocity_valid", "r_k carries a trajectory velocity", 2);
            t.bool_in(
                "param.valid",
                "param.* hold an estimate; the law adapts to it before u_k",
                3,
            );
            for i in 0..4 {
                t.real_out(
                    format!("F{}", i + 1),
                    "N",
                    format!("u_k: rotor {} thrust command, held over the step", i + 1),
                    i,
                );
            }
            for (i, (n, u)) in [
                ("u_phi", "N.m"),
                ("u_theta", "N.m"),
                ("u_psi", "N.m"),
                ("u_T", "N"),
            ]
            .iter()
            .enumerate()
            {
                t.real_out(
                    format!("cmd.{n}"),
                    u,
                    format!("The law's {n} demand before the mixer (when cmd.valid)"),
                    4 + i,
                );
            }
            for (i, a) in ["phi_ref", "theta_ref", "psi_ref"].iter().enumerate() {
                t.real_out(
                    format!("cmd.{a}"),
                    "rad",
                    format!("The attitude reference the channels tracked, {a} (when cmd.valid)"),
                    8 + i,
                );
            }
            t.bool_out("cmd.saturated", "The mixer cut the demand", 0);
            t.bool_out(
                "cmd.valid",
                "cmd.* hold the law's record (false: the open-loop hover trim flies)",
                1,
            );
        }
        Role::Reference => {
            for (i, (n, u)) in REFERENCE.iter().enumerate() {
                t.real_out(
                    *n,
                    u,
                    format!("r(t): {n} (the next communication point's after a step)"),
                    i,
                );
            }
            for (i, n) in REFERENCE_VALID.iter().enumerate() {
                t.bool_out(*n, format!("r(t) has this part ({n})"), i);
            }
        }
        Role::Estimator => {
            t.push(
                "param.seed",
                Ty::Integer,
                Causality::Parameter,
                "",
                "Low 32 bits (read as unsigned) of the seed of the estimator's random draws",
                Slot::Seed(0),
            );
            t.push(
                "param.seed_high",
                Ty::Integer,
                Causality::Parameter,
                "",
                "High 32 bits (read as unsigned) of the seed",
                Slot::Seed(1),
            );
            for (i, (n, u)) in MEAS.iter().enumerate() {
                t.real_in(*n, u, format!("y_k: {n} (when its group is valid)"), i);
            }
            t.real_in(
                "meas.taken",
                "s",
                "When the sample y_k was taken (its stamp; a latency delays arrival, not the stamp)",
                10,
            );
            for i in 0..4 {
                t.real_in(
                    format!("applied.F{}", i + 1),
                    "N",
                    format!("The thrust rotor {} applied over the last period", i + 1),
                    11 + i,
                );
            }
            for (i, n) in MEAS_VALID.iter().enumerate() {
                t.bool_in(*n, "This sensor group delivered at this step", i);
            }
            for (i, (unit, name)) in STATE_UNITS.iter().zip(STATE_NAMES).enumerate() {
                t.real_out(
                    format!("xhat.{}", state_short(i)),
                    unit,
                    format!("x̂_k: {name}"),
                    i,
                );
            }
            for (i, unit) in STATE_UNITS.iter().enumerate() {
                t.real_out(
                    format!("sigma.{}", state_short(i)),
                    unit,
                    format!("σ of x̂_k's {} (when sigma_valid)", state_short(i)),
                    12 + i,
                );
            }
            t.real_out("param.mass", "kg", "Estimated mass (when param.valid)", 24);
            t.real_out(
                "param.roll_bias",
                "rad/s2",
                "Estimated roll bias (when param.valid)",
                25,
            );
            t.bool_out("sigma_valid", "The estimator states σ with x̂_k", 0);
            t.bool_out("param.valid", "The estimator estimates the mass and roll bias", 1);
            t.bool_out("health_valid", "The estimator watches its innovations", 2);
            t.bool_out(
                "diverged",
                "Its innovations left their band: x̂_k is not to be trusted",
                3,
            );
        }
    }
    t.0
}

/// Every unit the table uses, sorted, once each.
pub fn units(vars: &[Var]) -> Vec<&'static str> {
    let mut u: Vec<&'static str> = vars
        .iter()
        .filter(|v| !v.unit.is_empty())
        .map(|v| v.unit)
        .collect();
    u.sort_unstable();
    u.dedup();
    u
}

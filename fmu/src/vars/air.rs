//! The rows of the air and the airframe (drag, motors, battery, wind), appended after every
//! earlier variable so that no value reference moves.

use super::{Causality, Ty, Value, Var};
use crate::model::wind::GUST_SLOTS;

macro_rules! wind_param {
    ($name:expr, $unit:expr, $desc:expr, $field:ident $([$i:expr])?) => {
        real!(
            concat!("param.", $name),
            Causality::Parameter,
            $unit,
            $desc,
            |m| Value::Real(m.wind.$field $([$i])?),
            Some(|m, v| m.wind.$field $([$i])? = v.real())
        )
    };
}

macro_rules! gust {
    ($slot:literal) => {
        [
            real!(
                concat!("param.gust", $slot, "_start"),
                Causality::Parameter,
                "s",
                "Gust slot start time",
                |m| Value::Real(m.wind.gusts[$slot - 1].start),
                Some(|m, v| m.wind.gusts[$slot - 1].start = v.real())
            ),
            real!(
                concat!("param.gust", $slot, "_length"),
                Causality::Parameter,
                "s",
                "Gust slot rise time of the 1-cosine shape (0: the slot is unused)",
                |m| Value::Real(m.wind.gusts[$slot - 1].length),
                Some(|m, v| m.wind.gusts[$slot - 1].length = v.real())
            ),
            real!(
                concat!("param.gust", $slot, "_north"),
                Causality::Parameter,
                "m/s",
                "Gust slot full velocity, north",
                |m| Value::Real(m.wind.gusts[$slot - 1].velocity[0]),
                Some(|m, v| m.wind.gusts[$slot - 1].velocity[0] = v.real())
            ),
            real!(
                concat!("param.gust", $slot, "_east"),
                Causality::Parameter,
                "m/s",
                "Gust slot full velocity, east",
                |m| Value::Real(m.wind.gusts[$slot - 1].velocity[1]),
                Some(|m, v| m.wind.gusts[$slot - 1].velocity[1] = v.real())
            ),
            real!(
                concat!("param.gust", $slot, "_down"),
                Causality::Parameter,
                "m/s",
                "Gust slot full velocity, down",
                |m| Value::Real(m.wind.gusts[$slot - 1].velocity[2]),
                Some(|m, v| m.wind.gusts[$slot - 1].velocity[2] = v.real())
            ),
            Var {
                name: concat!("param.gust", $slot, "_returns"),
                ty: Ty::Boolean,
                causality: Causality::Parameter,
                unit: "",
                description: "Gust slot: true, it falls back after rising (the full 1-cosine); false, it holds",
                get: |m| Value::Boolean(m.wind.gusts[$slot - 1].returns),
                set: Some(|m, v| m.wind.gusts[$slot - 1].returns = v.boolean()),
                sampled: false,
            },
        ]
    };
}

macro_rules! input {
    ($name:expr, $i:expr, $desc:expr) => {
        real!(
            concat!("wind.", $name),
            Causality::Input,
            "m/s",
            $desc,
            |m| Value::Real(m.wind_input[$i]),
            Some(|m, v| m.wind_input[$i] = v.real())
        )
    };
}

macro_rules! rotor {
    ($name:expr, $i:expr) => {
        real!(
            concat!("rotor.", $name),
            Causality::Output,
            "rad/s",
            "Rotor speed (with motor lag: the powertrain's state; without: that of the applied thrust)",
            |m| Value::Real(m.plant.as_ref().map_or(0.0, |p| p.rotor_speeds()[$i])),
            None
        )
    };
}

/// The rows, in value-reference order after the earlier ones.
pub(super) fn rows() -> Vec<Var> {
    let mut v = vec![
        param!(
            drag_x,
            "N.s2/m2",
            "Frame drag coefficient along body x: D = -|va| c va (RotorPy's c_Dx; default 0)"
        ),
        param!(
            drag_y,
            "N.s2/m2",
            "Frame drag coefficient along body y (default 0)"
        ),
        param!(
            drag_z,
            "N.s2/m2",
            "Frame drag coefficient along body z (default 0)"
        ),
        param!(
            rotor_drag,
            "kg/rad",
            "Rotor drag coefficient k_d: H = -Omega diag(k_d, k_d, k_z) v_hub (RotorPy; default 0)"
        ),
        param!(
            rotor_inflow,
            "kg/rad",
            "Induced-inflow coefficient k_z of the rotor drag (default 0)"
        ),
        param!(
            motor_time_constant,
            "s",
            "First-order motor time constant (0, the default: instant rotors)"
        ),
        param!(min_rotor_speed, "rad/s", "Idle rotor speed (default 0)"),
        Var {
            name: "param.battery_cells",
            ty: Ty::Integer,
            causality: Causality::Parameter,
            unit: "",
            description: "Battery cells in series (0, the default: an ideal supply, no sag)",
            get: |m| Value::Integer(i32::try_from(m.params.battery_cells).unwrap_or(i32::MAX)),
            // A negative value wraps to a huge count, refused by the range check of `set`.
            set: Some(|m, v| m.params.battery_cells = v.integer() as u32),
            sampled: false,
        },
        param!(battery_capacity, "A.h", "Battery capacity (our choice: 2.2)"),
        param!(
            battery_resistance,
            "Ohm",
            "Battery internal resistance (our choice: 0.03)"
        ),
        param!(
            battery_soc,
            "1",
            "Battery state of charge at the start, in (0, 1] (default 1)"
        ),
        param!(
            rotor_power_coefficient,
            "W.s3",
            "Electrical power a rotor draws, P = k_p Omega^3 (our choice: 3e-8)"
        ),
        wind_param!(
            "wind_north",
            "m/s",
            "Built-in steady wind, north (the air's velocity; default 0)",
            steady[0]
        ),
        wind_param!("wind_east", "m/s", "Built-in steady wind, east", steady[1]),
        wind_param!("wind_down", "m/s", "Built-in steady wind, down", steady[2]),
        wind_param!(
            "dryden_wind_at_6m",
            "m/s",
            "Dryden turbulence: wind speed at 6 m (20 ft) setting the intensities (0, the default: no turbulence)",
            dryden_wind_at_6m
        ),
        wind_param!(
            "dryden_altitude",
            "m",
            "Dryden turbulence: height above ground, in (0, 304.8]",
            dryden_altitude
        ),
        wind_param!(
            "dryden_airspeed",
            "m/s",
            "Dryden turbulence: airspeed through the frozen field",
            dryden_airspeed
        ),
        wind_param!(
            "wind_sample_period",
            "s",
            "How often the turbulence is sampled (held between samples; default 0.01)",
            sample_period
        ),
    ];
    v.extend(gust!(1));
    v.extend(gust!(2));
    v.extend(gust!(3));
    v.extend(gust!(4));
    debug_assert_eq!(GUST_SLOTS, 4);
    v.extend([
        input!("north", 0, "Wind from outside, north (added to the built-in wind; an FMI master connects a wind or turbulence FMU here)"),
        input!("east", 1, "Wind from outside, east"),
        input!("down", 2, "Wind from outside, down"),
        rotor!("omega1", 0),
        rotor!("omega2", 1),
        rotor!("omega3", 2),
        rotor!("omega4", 3),
        real!(
            "battery.soc",
            Causality::Output,
            "1",
            "Battery state of charge (1 without a battery)",
            |m| Value::Real(m.plant.as_ref().map_or(m.params.battery_soc, |p| p.state_of_charge())),
            None
        ),
        real!(
            "battery.voltage",
            Causality::Output,
            "V",
            "Battery terminal voltage at the last step's start (0 without a battery)",
            |m| Value::Real(m.plant.as_ref().map_or(0.0, |p| p.battery_voltage())),
            None
        ),
    ]);
    v
}

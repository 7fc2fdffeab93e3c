//! What a campaign may perturb, in which ranges, and how a run's values reach the plant (and not
//! the model the controller and estimators are built with).

use std::collections::BTreeMap;

use scenario::Scenario;

/// The parameters a campaign may perturb. The airframe's (`mass` … `yaw_coefficient`) and
/// `sensor_noise` are relative (0.1 is +10 %) and act on the plant only: `sensor_noise` scales
/// every sensor's σ, and the controller and estimators are told the nominal values. `dropout` is
/// the long-run fraction of samples every sensor group loses (absolute, in [0, 0.95]; the
/// estimators see the gaps, no parameter tells them). The `initial_*` are absolute offsets of the
/// true start (`initial_x`, `initial_y`, `initial_altitude` in m, `initial_roll`, `initial_pitch`,
/// `initial_yaw` in degrees); the estimators start from the nominal one.
pub const PERTURBABLE: [&str; 15] = [
    "mass",
    "ixx",
    "iyy",
    "izz",
    "arm_length",
    "thrust_coefficient",
    "yaw_coefficient",
    "sensor_noise",
    "dropout",
    "initial_x",
    "initial_y",
    "initial_altitude",
    "initial_roll",
    "initial_pitch",
    "initial_yaw",
];

/// Whether `v` is a value of perturbation `name`, and the range said when it is not.
pub(super) fn in_range(name: &str, v: f64) -> Result<(), &'static str> {
    if name == "dropout" {
        return if (0.0..=0.95).contains(&v) {
            Ok(())
        } else {
            Err("a dropout fraction in [0, 0.95]")
        };
    }
    if matches!(name, "initial_x" | "initial_y" | "initial_altitude") {
        return if v.is_finite() && v.abs() <= 1000.0 {
            Ok(())
        } else {
            Err("an offset in [-1000, 1000] m")
        };
    }
    if name.starts_with("initial_") {
        return if v.is_finite() && v.abs() <= 85.0 {
            Ok(())
        } else {
            Err("an offset in [-85, 85] degrees")
        };
    }
    if v.is_finite() && v > -1.0 && v < 10.0 {
        Ok(())
    } else {
        Err("a relative change in (-1, 10)")
    }
}

/// `base` with the perturbation `values` applied: the relative ones to the plant, `dropout` to
/// every sensor group, the `initial_*` to the true start, and the nominal values written into its
/// `[model]` (what the controller and estimators are told).
pub(super) fn apply(base: &Scenario, values: &BTreeMap<String, f64>) -> Scenario {
    let mut scenario = base.clone();
    // What the controller and estimators are told: the nominal values, whatever the plant's.
    let nominal = scenario.model_params();
    let p = &mut scenario.plant;
    for (name, &v) in values {
        let relative: Vec<&mut f64> = match name.as_str() {
            "mass" => vec![&mut p.mass],
            "ixx" => vec![&mut p.ixx],
            "iyy" => vec![&mut p.iyy],
            "izz" => vec![&mut p.izz],
            "arm_length" => vec![&mut p.arm_length],
            "thrust_coefficient" => vec![&mut p.thrust_coefficient],
            "yaw_coefficient" => vec![&mut p.yaw_coefficient],
            "sensor_noise" => vec![
                &mut p.noise_attitude,
                &mut p.noise_rates,
                &mut p.noise_altitude,
                &mut p.noise_position,
            ],
            "dropout" => {
                p.dropout_attitude = v;
                p.dropout_rates = v;
                p.dropout_altitude = v;
                p.dropout_position = v;
                vec![]
            }
            // The initial offsets, absolute.
            _ => {
                let i = &mut scenario.initial;
                let slot = match name.as_str() {
                    "initial_x" => &mut i.position[0],
                    "initial_y" => &mut i.position[1],
                    "initial_altitude" => &mut i.altitude,
                    "initial_roll" => &mut i.attitude_deg[0],
                    "initial_pitch" => &mut i.attitude_deg[1],
                    _ => &mut i.attitude_deg[2],
                };
                *slot += v;
                vec![]
            }
        };
        for x in relative {
            *x *= 1.0 + v;
        }
    }
    if values.keys().any(|k| k.starts_with("initial_")) && scenario.model.initial.is_none() {
        // The estimators start from where the scenario says the vehicle is, not where it is.
        scenario.model.initial = Some(base.initial.clone());
    }
    let m = &mut scenario.model;
    for name in values.keys() {
        let told: Vec<(&mut Option<f64>, f64)> = match name.as_str() {
            "mass" => vec![(&mut m.mass, nominal.mass)],
            "ixx" => vec![(&mut m.ixx, nominal.ixx)],
            "iyy" => vec![(&mut m.iyy, nominal.iyy)],
            "izz" => vec![(&mut m.izz, nominal.izz)],
            "arm_length" => vec![(&mut m.arm_length, nominal.arm_length)],
            "thrust_coefficient" => vec![(&mut m.thrust_coefficient, nominal.thrust_coefficient)],
            "yaw_coefficient" => vec![(&mut m.yaw_coefficient, nominal.yaw_coefficient)],
            "sensor_noise" => vec![
                (&mut m.noise_attitude, nominal.noise_attitude),
                (&mut m.noise_rates, nominal.noise_rates),
                (&mut m.noise_altitude, nominal.noise_altitude),
                (&mut m.noise_position, nominal.noise_position),
            ],
            // The gaps are seen, not told.
            _ => vec![],
        };
        for (slot, v) in told {
            *slot = Some(v);
        }
    }
    scenario
}

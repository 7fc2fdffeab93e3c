//! Airframes as files (`airframes/*.toml`): the vehicle's own parameters (mass, inertia, rotors,
//! drag, motors, battery), each with its source, apart from the flight's (sensors, disturbance,
//! wind), so that one scenario can fly on any airframe (`airframe = "crazyflie"` in a scenario,
//! `pida fly --airframe`).

use std::path::{Path, PathBuf};

use plant::{Params, PlantError};
use serde::Deserialize;

use crate::ScenarioError;

/// The airframes shipped in `airframes/`, compiled in so that a name works from any folder.
pub const BUILTIN: [(&str, &str); 3] = [
    ("paper", include_str!("../../airframes/paper.toml")),
    ("crazyflie", include_str!("../../airframes/crazyflie.toml")),
    ("hummingbird", include_str!("../../airframes/hummingbird.toml")),
];

/// The plant parameters an airframe sets: what belongs to the vehicle. The others (gravity,
/// sensors, the disturbance, the integrator, the battery's initial charge) belong to the flight.
pub const KEYS: [&str; 21] = [
    "mass",
    "arm_length",
    "yaw_coefficient",
    "ixx",
    "iyy",
    "izz",
    "rotor_inertia",
    "thrust_coefficient",
    "max_thrust",
    "drag_x",
    "drag_y",
    "drag_z",
    "rotor_drag",
    "rotor_inflow",
    "motor_time_constant",
    "min_rotor_speed",
    "battery_cells",
    "battery_capacity",
    "battery_resistance",
    "rotor_power_coefficient",
    "gyroscopic",
];

/// One airframe file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Airframe {
    /// Its name.
    pub name: String,
    /// What it is and where its values come from.
    #[serde(default)]
    pub description: String,
    /// Its parameters (a subset of [`KEYS`]); what it leaves out keeps the base's value.
    params: toml::Table,
}

impl Airframe {
    /// A built-in airframe by name, or a file by path (a path that exists wins).
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        let path = PathBuf::from(name_or_path);
        if path.is_file() {
            return Self::from_path(&path);
        }
        match BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            Some((n, text)) => Self::from_toml_str(text, &format!("airframes/{n}.toml")),
            None => Err(ScenarioError::Unknown {
                name: format!("airframe {name_or_path}"),
                known: BUILTIN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", "),
            }),
        }
    }

    /// Reads and checks an airframe file.
    pub fn from_path(path: &Path) -> Result<Self, ScenarioError> {
        let (file, text) = crate::read_text(path)?;
        Self::from_toml_str(&text, &file)
    }

    /// Parses and checks airframe text (every key known, every value flyable on the default
    /// flight); `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let airframe: Airframe = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: origin.to_owned(),
            message: e.to_string(),
        })?;
        if let Some(k) = airframe.params.keys().find(|k| !KEYS.contains(&k.as_str())) {
            return Err(ScenarioError::Invalid {
                file: origin.to_owned(),
                key: format!("params.{k}"),
                value: airframe.params[k].to_string(),
                reason: format!(
                    "not an airframe parameter (an airframe sets {}; sensors, disturbance and wind belong to the scenario)",
                    KEYS.join(", ")
                ),
            });
        }
        airframe.apply(&Params::default(), origin)?;
        Ok(airframe)
    }

    /// `base` with this airframe's values, checked; errors name `origin` and the key.
    pub fn apply(&self, base: &Params, origin: &str) -> Result<Params, ScenarioError> {
        overlay(base, &self.params, "params", origin)
    }
}

/// `base` with the values of `table` over it, checked as a whole; `prefix` and `origin` name a
/// refused key (`params.mass`, `plant.mass`).
pub fn overlay(
    base: &Params,
    table: &toml::Table,
    prefix: &str,
    origin: &str,
) -> Result<Params, ScenarioError> {
    let mut merged = toml::Table::try_from(base).map_err(|e| ScenarioError::Parse {
        file: origin.to_owned(),
        message: e.to_string(),
    })?;
    for (k, v) in table {
        merged.insert(k.clone(), v.clone());
    }
    let params: Params = merged
        .try_into()
        .map_err(|e: toml::de::Error| ScenarioError::Parse {
            file: origin.to_owned(),
            message: format!("{prefix}: {}", e.message()),
        })?;
    match params.validate() {
        Ok(()) => Ok(params),
        Err(PlantError::InvalidParameter { name, value, reason }) => Err(ScenarioError::Invalid {
            file: origin.to_owned(),
            key: format!("{prefix}.{name}"),
            value: value.to_string(),
            reason,
        }),
        Err(other) => Err(ScenarioError::Invalid {
            file: origin.to_owned(),
            key: prefix.to_owned(),
            value: String::new(),
            reason: other.to_string(),
        }),
    }
}

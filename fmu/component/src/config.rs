//! What a component FMU is: `resources/component.json`, written by `pida fmu --component` and read
//! at fmi2Instantiate. It holds what the loop builds the component from (the run's scenario, the
//! gains, the estimator), so the FMU runs the very component a run would: its model of the vehicle,
//! its period, its noise levels, its initial belief.

use component::EstimatorKind;
use controller::ControllerGains;
use scenario::Scenario;
use serde::{Deserialize, Serialize};

/// The resource file's name.
pub const FILE: &str = "component.json";
/// The format this library reads and writes.
pub const FORMAT: u32 = 1;
/// The largest resource file read (a scenario is a few KB): checked before reading.
const MAX_BYTES: u64 = 1 << 20;

/// Which component.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// r_k and x̂_k in, u_k out.
    Controller,
    /// y_k and the applied thrust in, x̂_k out.
    Estimator,
    /// The scenario's reference r(t) out (what a master without our coordinator needs to drive a
    /// controller: `pida ssp`).
    Reference,
}

impl Role {
    /// The modelIdentifier (the shared library's base name inside the FMU).
    pub fn model_identifier(self) -> &'static str {
        match self {
            Role::Controller => "pida_controller",
            Role::Estimator => "pida_estimator",
            Role::Reference => "pida_reference",
        }
    }
}

/// `resources/component.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComponentConfig {
    /// [`FORMAT`].
    pub format: u32,
    /// Controller or estimator.
    pub role: Role,
    /// The scenario the component is built for (its model, period, noise, initial belief).
    pub scenario: Scenario,
    /// A controller's gains, as a gains file (TOML); an estimator has none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gains: Option<String>,
    /// The estimator: an estimator FMU's filter; for a controller, the estimator it flies beside
    /// (the cascade and SE(3) take velocities only from one that estimates them).
    pub estimator: EstimatorKind,
}

/// Why a configuration is refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Reading it failed.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// Its content is refused.
    #[error("{FILE}: {0}")]
    Invalid(String),
}

impl ComponentConfig {
    /// The gains of a controller (validated), None for an estimator.
    pub fn controller_gains(&self) -> Result<Option<ControllerGains>, ConfigError> {
        match (self.role, &self.gains) {
            (Role::Controller, Some(text)) => ControllerGains::from_toml_str(text, "the gains")
                .map(Some)
                .map_err(|e| ConfigError::Invalid(e.to_string())),
            (Role::Controller, None) => Err(ConfigError::Invalid("a controller needs `gains`".into())),
            (Role::Estimator | Role::Reference, None) => Ok(None),
            (Role::Estimator | Role::Reference, Some(_)) => {
                Err(ConfigError::Invalid("only a controller takes `gains`".into()))
            }
        }
    }

    /// Every check of the file: its format, the scenario's own validation, the gains.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.format != FORMAT {
            return Err(ConfigError::Invalid(format!(
                "format {} (this library reads format {FORMAT}): package the FMU again with this version",
                self.format
            )));
        }
        self.scenario
            .validate("the scenario")
            .map_err(|e| ConfigError::Invalid(e.to_string()))?;
        self.controller_gains().map(|_| ())
    }

    /// The file's text (what is packaged and hashed into the GUID).
    pub fn to_json(&self) -> String {
        // Plain data with f64s and strings: serialising cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Parses and validates the text of [`FILE`].
    pub fn from_json(text: &str) -> Result<Self, ConfigError> {
        let c: Self = serde_json::from_str(text).map_err(|e| ConfigError::Invalid(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Reads [`FILE`] in the resources folder `dir`, bounded in size before it is read.
    pub fn read(dir: &std::path::Path) -> Result<(Self, String), ConfigError> {
        let path = dir.join(FILE);
        let io = |e: &dyn std::fmt::Display| ConfigError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        let len = std::fs::metadata(&path).map_err(|e| io(&e))?.len();
        if len > MAX_BYTES {
            return Err(io(&format!(
                "{len} bytes, more than the {MAX_BYTES} a component file may have"
            )));
        }
        let text = std::fs::read_to_string(&path).map_err(|e| io(&e))?;
        Ok((Self::from_json(&text)?, text))
    }
}

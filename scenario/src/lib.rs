//! # scenario: the experiments as data
//!
//! A scenario file (`scenarios/*.toml`) says everything a run needs besides the gains and the seed
//! override: duration and control period, initial condition, environment (roll disturbance, sensor
//! noise), plant parameter overrides, whether a controller flies, and the reference signal. The CLI,
//! the tuner and the bridge all read scenarios through this crate, so one file means the same run
//! everywhere.
//!
//! Why a crate of its own: the scenario types are needed by the CLI, the tuner and
//! the bridge alike, and none of the algorithm crates is the right owner (the plant must not know
//! references, the controller must not know initial conditions or noise switches).
//!
//! May depend on: `plant` (parameters, state), serde and toml. It reads files only in
//! [`Scenario::from_path`]; everything else is pure.
#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};

pub use controller::Setpoint;
use plant::{Params, PlantError, State};
use serde::{Deserialize, Serialize};

pub mod airframe;
mod model;
mod reference;
pub use airframe::Airframe;
pub use model::Model;
pub use plant::wind::WindSettings;
pub use reference::{PAPER_SPIRAL_OMEGA, Reference};

/// Why a scenario could not be loaded. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML, has an unknown key, lacks a required one or has a value of the wrong
    /// type. The message comes from the TOML parser and holds the key, line and column.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// The parser's message.
        message: String,
    },
    /// A value parses but is out of range.
    #[error("{file}: `{key}` = {value}: {reason}")]
    Invalid {
        /// The file.
        file: String,
        /// Dotted key path, e.g. `reference.delay`.
        key: String,
        /// The value as written.
        value: String,
        /// Why it is refused.
        reason: String,
    },
    /// No built-in scenario has that name, and it is not a file either.
    #[error("unknown scenario `{name}`: not a file, and not one of the built-in scenarios ({known})")]
    Unknown {
        /// The name asked for.
        name: String,
        /// The built-in names.
        known: String,
    },
}

/// Who flies: nothing (rotor thrusts held at hover trim) or the PIDA controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Control {
    /// Open loop: every rotor holds the hover-trim thrust m·g/4.
    None,
    /// The PIDA controller closes the loop.
    Pida,
}

/// Initial condition. Defaults: the paper's start, at rest and level at 50 m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Initial {
    /// North and east position, m.
    pub position: [f64; 2],
    /// Altitude, m (up).
    pub altitude: f64,
    /// Roll, pitch, yaw, degrees.
    pub attitude_deg: [f64; 3],
    /// Body velocity (u, v, w), m/s.
    pub body_velocity: [f64; 3],
    /// Body rates (p, q, r), rad/s.
    pub body_rates: [f64; 3],
}

impl Initial {
    /// The plant state this describes.
    pub fn to_state(&self) -> State {
        let mut s = State::hover(
            self.position[0],
            self.position[1],
            self.altitude,
            self.attitude_deg[2].to_radians(),
        );
        s.x[plant::state::PHI] = self.attitude_deg[0].to_radians();
        s.x[plant::state::THETA] = self.attitude_deg[1].to_radians();
        for k in 0..3 {
            s.x[plant::state::U + k] = self.body_velocity[k];
            s.x[plant::state::P + k] = self.body_rates[k];
        }
        s
    }
}

impl Default for Initial {
    fn default() -> Self {
        Self {
            position: [0.0; 2],
            altitude: 50.0,
            attitude_deg: [0.0; 3],
            body_velocity: [0.0; 3],
            body_rates: [0.0; 3],
        }
    }
}

/// The environment switches. Defaults: the paper's noisy environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Environment {
    /// The paper's white-noise roll disturbance (level, hold time and start are plant parameters).
    /// `false` overrides `plant.disturbance_std` to zero.
    pub roll_disturbance: bool,
    /// Noise on every sensor (levels and dropout are plant parameters). `false` overrides every
    /// `plant.noise_*` and `plant.dropout_*` to zero (the latency stays).
    pub sensor_noise: bool,
}

impl Default for Environment {
    fn default() -> Self {
        Self {
            roll_disturbance: true,
            sensor_noise: true,
        }
    }
}

/// One experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used for output file names.
    pub name: String,
    /// What the experiment shows.
    #[serde(default)]
    pub description: String,
    /// Simulated time, s.
    pub duration: f64,
    /// Control and sampling period, s. Default 1 ms.
    #[serde(default = "default_period")]
    pub period: f64,
    /// Seed of every random draw, unless the command line overrides it.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Who flies.
    pub control: Control,
    /// Initial condition.
    #[serde(default)]
    pub initial: Initial,
    /// Environment switches.
    #[serde(default)]
    pub environment: Environment,
    /// The reference signal.
    #[serde(default = "default_reference")]
    pub reference: Reference,
    /// The airframe the plant starts from (a name from `airframes/` or a file); absent: the
    /// paper's. `[plant]` overrides it key by key.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub airframe: Option<String>,
    /// Plant parameter overrides; anything not given keeps the airframe's value (the default of
    /// [`plant::Params`] without an airframe).
    #[serde(default)]
    pub plant: Params,
    /// The wind (off by default): steady, gusts, Dryden turbulence. It acts through drag, so
    /// the airframe needs drag coefficients.
    #[serde(default, skip_serializing_if = "WindSettings::is_calm")]
    pub wind: WindSettings,
    /// What the controller and the estimators believe of the airframe where it differs from the
    /// plant (a payload they were not told about); absent: they know the plant.
    #[serde(default, skip_serializing_if = "Model::is_exact")]
    pub model: Model,
    /// Planned swaps of a component mid-flight (the component-swap experiment), in time order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub swap: Vec<Swap>,
}

/// `swap = [{ at = 30.0, role = "controller", controller = "se3" }]`: at the first step with
/// t ≥ `at`, the controller is replaced by `controller` with its shipped gains, built afresh; by
/// the same controller, its memory carries over (the flight is then the one without a swap). Over
/// zenoh a standby peer takes the role (`pida peer controller --standby`), the old one leaves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Swap {
    /// Time of the swap, s.
    pub at: f64,
    /// The role swapped: `controller` (the only one for now).
    pub role: String,
    /// The controller that takes over.
    pub controller: controller::ControllerKind,
}

fn default_period() -> f64 {
    1e-3
}
fn default_seed() -> u64 {
    1
}
fn default_reference() -> Reference {
    Reference::Hover
}

/// The scenarios shipped in `scenarios/`, compiled in so that `pida fly hover` works from any folder.
pub const BUILTIN: [(&str, &str); 4] = [
    ("hover", include_str!("../../scenarios/hover.toml")),
    ("disturbance", include_str!("../../scenarios/disturbance.toml")),
    ("step", include_str!("../../scenarios/step.toml")),
    ("spiral", include_str!("../../scenarios/spiral.toml")),
];

/// The largest scenario or airframe file read, bytes: the shipped ones are under 4 KB; a larger
/// one is not a hand-written experiment, and is refused before it is read into memory.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// A scenario's or an airframe's file as text, with its name for errors; refused beyond
/// [`MAX_FILE_BYTES`].
pub(crate) fn read_text(path: &Path) -> Result<(String, String), ScenarioError> {
    let file = path.display().to_string();
    let io = |source| ScenarioError::Io {
        file: file.clone(),
        source,
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > MAX_FILE_BYTES {
        return Err(ScenarioError::Invalid {
            file: file.clone(),
            key: "size".into(),
            value: format!("{len} bytes"),
            reason: format!("larger than {MAX_FILE_BYTES} bytes: not a scenario or airframe file"),
        });
    }
    let text = std::fs::read_to_string(path).map_err(io)?;
    Ok((file, text))
}

/// The most steps a scenario may have (duration / period): every record, trace and CSV is sized by
/// it, and a scenario may come from the network (a worker's request, a run's setup).
pub const MAX_STEPS: u64 = 10_000_000;

/// The controller benchmark's scenarios (`pida bench controllers`) and the step on a realistic yaw
/// coefficient and with missing measurements, also loadable by name; not part of `pida fly --all`
/// (the paper's experiments).
pub const BENCH: [(&str, &str); 8] = [
    ("hold-noise", include_str!("../../scenarios/hold-noise.toml")),
    ("step_dropout", include_str!("../../scenarios/step_dropout.toml")),
    ("step-payload", include_str!("../../scenarios/step-payload.toml")),
    (
        "hold-disturbance",
        include_str!("../../scenarios/hold-disturbance.toml"),
    ),
    (
        "step-realistic-c",
        include_str!("../../scenarios/step-realistic-c.toml"),
    ),
    ("spiral-wind", include_str!("../../scenarios/spiral-wind.toml")),
    ("step-gust", include_str!("../../scenarios/step-gust.toml")),
    ("step-lag", include_str!("../../scenarios/step-lag.toml")),
];

impl Scenario {
    /// Parses and validates scenario text; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let mut scenario: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: origin.to_owned(),
            message: e.to_string(),
        })?;
        if let Some(name) = &scenario.airframe {
            // `[plant]` holds overrides of the airframe, not of the defaults: read it again over
            // the airframe's values.
            let raw: toml::Table = toml::from_str(text).map_err(|e| ScenarioError::Parse {
                file: origin.to_owned(),
                message: e.to_string(),
            })?;
            let overrides = raw
                .get("plant")
                .and_then(|v| v.as_table())
                .cloned()
                .unwrap_or_default();
            let base = Airframe::load(name)?.apply(&Params::default(), origin)?;
            scenario.plant = airframe::overlay(&base, &overrides, "plant", origin)?;
        }
        scenario.validate(origin)?;
        Ok(scenario)
    }

    /// The same flight on `airframe`: its values replace the plant's airframe parameters (the
    /// scenario's sensors, disturbance and wind stay). Refused for a scenario whose `[model]`
    /// differs from its plant: that difference was written for its own airframe.
    pub fn with_airframe(mut self, airframe: &Airframe, origin: &str) -> Result<Self, ScenarioError> {
        if !self.model.is_exact() {
            return Err(ScenarioError::Invalid {
                file: origin.to_owned(),
                key: "model".into(),
                value: format!("{:?}", self.model),
                reason: format!(
                    "scenario `{}` gives its controller a model that differs from its plant, written for its own airframe; it cannot fly on airframe `{}`",
                    self.name, airframe.name
                ),
            });
        }
        self.plant = airframe.apply(&self.plant, origin)?;
        self.airframe = Some(airframe.name.clone());
        self.validate(origin)?;
        Ok(self)
    }

    /// Reads, parses and validates a scenario file.
    pub fn from_path(path: &Path) -> Result<Self, ScenarioError> {
        let (file, text) = read_text(path)?;
        Self::from_toml_str(&text, &file)
    }

    /// A built-in scenario by name, or a file by path: a path that exists wins over a name.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        let path = PathBuf::from(name_or_path);
        if path.is_file() {
            return Self::from_path(&path);
        }
        match BUILTIN
            .iter()
            .chain(BENCH.iter())
            .find(|(n, _)| *n == name_or_path)
        {
            Some((n, text)) => Self::from_toml_str(text, &format!("scenarios/{n}.toml")),
            None => Err(ScenarioError::Unknown {
                name: name_or_path.to_owned(),
                known: BUILTIN
                    .iter()
                    .chain(BENCH.iter())
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", "),
            }),
        }
    }

    /// The plant parameters of this run: the overrides with the environment switches applied.
    pub fn plant_params(&self) -> Params {
        let mut p = self.plant.clone();
        if !self.environment.roll_disturbance {
            p = p.without_disturbance();
        }
        if !self.environment.sensor_noise {
            p = p.without_sensor_noise();
        }
        p
    }

    /// The parameters the controller and the estimators are built with: the plant's
    /// ([`Scenario::plant_params`]) with the `[model]` differences.
    pub fn model_params(&self) -> Params {
        let mut p = self.plant_params();
        self.model.apply(&mut p);
        p
    }

    /// The initial true state.
    pub fn initial_state(&self) -> State {
        self.initial.to_state()
    }

    /// The start the estimators believe: `[model.initial]` when given, else the true one.
    pub fn believed_initial_state(&self) -> State {
        self.model.initial.as_ref().unwrap_or(&self.initial).to_state()
    }

    /// Number of control periods in the run.
    pub fn steps(&self) -> u64 {
        // Validated: duration and period are finite and positive, period <= duration.
        (self.duration / self.period).round() as u64
    }

    /// Checks every value, whatever the scenario's source (a file, a run's setup, a worker's
    /// request); the error names `file` (the source) and the key. Bounds the number of steps by
    /// [`MAX_STEPS`], so that no caller allocates or loops without limit on a value from outside.
    pub fn validate(&self, file: &str) -> Result<(), ScenarioError> {
        let bad = |key: &str, value: String, reason: &str| ScenarioError::Invalid {
            file: file.to_owned(),
            key: key.to_owned(),
            value,
            reason: reason.to_owned(),
        };
        let finite = |key: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(bad(key, v.to_string(), "must be finite"))
            }
        };
        if self.name.trim().is_empty() {
            return Err(bad("name", format!("{:?}", self.name), "must not be empty"));
        }
        finite("duration", self.duration)?;
        if self.duration <= 0.0 {
            return Err(bad("duration", self.duration.to_string(), "must be > 0 s"));
        }
        finite("period", self.period)?;
        if self.period <= 0.0 || self.period > self.duration {
            return Err(bad(
                "period",
                self.period.to_string(),
                "must be > 0 s and no longer than `duration`",
            ));
        }
        if self.duration / self.period > MAX_STEPS as f64 {
            return Err(bad(
                "duration",
                self.duration.to_string(),
                &format!(
                    "is {} steps of {} s: at most {MAX_STEPS} steps (a 10 000 s flight at 1 kHz)",
                    (self.duration / self.period).ceil(),
                    self.period
                ),
            ));
        }
        let starts = std::iter::once(("initial", &self.initial))
            .chain(self.model.initial.as_ref().map(|i| ("model.initial", i)));
        for (table, i) in starts {
            let key = |k: &str| format!("{table}.{k}");
            for (k, v) in [("altitude", i.altitude)]
                .into_iter()
                .chain(i.position.iter().map(|v| ("position", *v)))
                .chain(i.attitude_deg.iter().map(|v| ("attitude_deg", *v)))
                .chain(i.body_velocity.iter().map(|v| ("body_velocity", *v)))
                .chain(i.body_rates.iter().map(|v| ("body_rates", *v)))
            {
                finite(&key(k), v)?;
            }
            if i.attitude_deg[1].abs() >= 89.0 {
                return Err(bad(
                    &key("attitude_deg"),
                    format!("{:?}", i.attitude_deg),
                    "pitch must be within ±89° (Euler angles are singular at ±90°)",
                ));
            }
        }
        self.reference.check(&bad)?;
        if u64::from(self.plant.latency_periods) >= self.steps() {
            return Err(bad(
                "plant.latency_periods",
                self.plant.latency_periods.to_string(),
                &format!(
                    "must be shorter than the run ({} periods of {} s): no measurement would ever arrive",
                    self.steps(),
                    self.period
                ),
            ));
        }
        match self.plant.validate() {
            Ok(()) => {}
            Err(PlantError::InvalidParameter { name, value, reason }) => {
                return Err(bad(&format!("plant.{name}"), value.to_string(), &reason));
            }
            Err(other) => return Err(bad("plant", String::new(), &other.to_string())),
        }
        if let Err(e) = self.wind.check() {
            return Err(match e {
                PlantError::InvalidParameter { name, value, reason } => bad(
                    &format!("wind.{}", name.trim_start_matches("wind.")),
                    value.to_string(),
                    &reason,
                ),
                other => bad("wind", String::new(), &other.to_string()),
            });
        }
        if !self.wind.is_calm() && !self.plant.has_drag() {
            return Err(bad(
                "wind",
                String::new(),
                "wind acts through drag, and this plant has none (drag_x, drag_y, drag_z, rotor_drag, rotor_inflow all 0): pick an airframe with drag or give [plant] drag coefficients",
            ));
        }
        // The model: only what it changes (the plant's own values were checked above).
        if !self.model.is_exact() {
            let m = &self.model;
            for (key, v) in [
                ("model.mass", m.mass),
                ("model.ixx", m.ixx),
                ("model.iyy", m.iyy),
                ("model.izz", m.izz),
                ("model.arm_length", m.arm_length),
                ("model.thrust_coefficient", m.thrust_coefficient),
                ("model.yaw_coefficient", m.yaw_coefficient),
            ] {
                if let Some(v) = v
                    && !(v.is_finite() && v > 0.0)
                {
                    return Err(bad(key, v.to_string(), "must be finite and > 0"));
                }
            }
            for (key, v) in [
                ("model.noise_attitude", m.noise_attitude),
                ("model.noise_rates", m.noise_rates),
                ("model.noise_altitude", m.noise_altitude),
                ("model.noise_position", m.noise_position),
            ] {
                if let Some(v) = v
                    && !(v.is_finite() && v >= 0.0)
                {
                    return Err(bad(key, v.to_string(), "must be finite and >= 0"));
                }
            }
            if let Err(PlantError::InvalidParameter { name, value, reason }) = self.model_params().validate()
            {
                return Err(bad(&format!("model.{name}"), value.to_string(), &reason));
            }
        }
        let mut last = f64::NEG_INFINITY;
        for (i, sw) in self.swap.iter().enumerate() {
            let key = format!("swap[{i}]");
            if sw.role != "controller" {
                return Err(bad(
                    &format!("{key}.role"),
                    format!("{:?}", sw.role),
                    "only the controller can be swapped (\"controller\")",
                ));
            }
            if !(sw.at.is_finite() && sw.at > 0.0 && sw.at < self.duration) {
                return Err(bad(
                    &format!("{key}.at"),
                    sw.at.to_string(),
                    "must be within (0, duration) s",
                ));
            }
            if sw.at <= last {
                return Err(bad(
                    &format!("{key}.at"),
                    sw.at.to_string(),
                    "swaps must be in time order",
                ));
            }
            last = sw.at;
            if self.control != Control::Pida {
                return Err(bad(
                    &key,
                    String::new(),
                    "a swap needs a controller (control = \"pida\")",
                ));
            }
        }
        Ok(())
    }
}

//! The FMU instance in safe Rust: the standard's state machine, the variable values, stepping, FMU
//! state. The C layer (`export`) only converts pointers and statuses.

use plant::{Measurement, Params, Plant, State};
use serde::{Deserialize, Serialize};

use crate::vars::{Value, Var, variables};

pub use crate::snapshot::Snapshot;

mod defaults;
mod seed;
mod values;
pub use seed::{seed_from_halves, seed_to_halves};
pub mod wind;

pub use wind::FmuWind;

/// FMI status, in Rust.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Status {
    /// fmi2OK.
    Ok,
    /// fmi2Warning.
    Warning,
    /// fmi2Discard.
    Discard,
    /// fmi2Error.
    Error,
    /// fmi2Fatal.
    Fatal,
}

/// The instance states of FMI 2.0 Co-Simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    /// After fmi2Instantiate (or fmi2Reset).
    Instantiated,
    /// Between fmi2EnterInitializationMode and fmi2ExitInitializationMode.
    InitializationMode,
    /// Ready for fmi2DoStep.
    StepComplete,
    /// A step was discarded; the simulation cannot go on.
    StepFailed,
    /// After fmi2Terminate.
    Terminated,
    /// After an error the instance cannot recover from (e.g. a panic): only reset or free.
    Error,
    /// Model Exchange: at an event (after initialisation, or fmi2EnterEventMode).
    EventMode,
    /// Model Exchange: the host integrates the states between events.
    ContinuousTimeMode,
    /// FMI 3 Co-Simulation: inside the intermediate-update callback of a step; only the
    /// intermediate variables may be read.
    IntermediateUpdate,
}

/// Log categories declared in modelDescription.xml.
pub const LOG_CATEGORIES: [(&str, &str); 5] = [
    ("logStatusError", "Errors (always logged)"),
    ("logStatusWarning", "Warnings"),
    ("logStatusDiscard", "Discarded calls and steps"),
    ("logFmiCall", "Every FMI call"),
    ("logAll", "Everything"),
];

/// The values behind the variable table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// Plant parameters (fixed parameters of the FMU).
    pub params: Params,
    /// Seed of every random draw: its low 32 bits (an FMI Integer, read as unsigned).
    pub seed: i32,
    /// The seed's high 32 bits (read as unsigned), so that the FMU takes every u64 seed the native
    /// plant takes. Absent in FMU states serialized before it existed: 0.
    #[serde(default)]
    pub seed_high: i32,
    /// Initial condition: north, east, altitude, φ, θ, ψ, u, v, w, p, q, r.
    pub initial: [f64; 12],
    /// Rotor thrust inputs F1..F4, N.
    pub thrust: [f64; 4],
    /// The disturbance switch input.
    pub disturbance_on: bool,
    /// The plant, once initialised.
    pub plant: Option<Plant>,
    /// The sensor outputs (held while a sensor group drops out) and their validity flags.
    pub meas: [f64; 10],
    /// Attitude, rates, altitude, position validity.
    pub valid: [bool; 4],
    /// When the sample in `meas` was taken, s (absent in older FMU states: 0).
    #[serde(default)]
    pub taken: f64,
    /// Model Exchange: sensor samples taken so far (the next is due at start + samples · period).
    #[serde(default)]
    pub samples: u64,
    /// Model Exchange: the sensor sampling period, s (absent in older FMU states: 0.001).
    #[serde(default = "default_sample_period")]
    pub sample_period: f64,
    /// True for a Model Exchange instance: the applied thrusts are the inputs saturated now, not
    /// those of the last step.
    #[serde(default)]
    pub model_exchange: bool,
    /// The built-in wind model's parameters (absent in older FMU states: calm).
    #[serde(default)]
    pub wind: FmuWind,
    /// Wind from outside (the `wind.*` inputs), NED, m/s, added to the built-in model's.
    #[serde(default)]
    pub wind_input: [f64; 3],
    /// FMI 3 intermediate update: the state at the sub-step being reported, while a step is under way
    /// (never part of an FMU state: a step is never under way when one is taken).
    #[serde(skip)]
    pub intermediate: Option<State>,
}

fn default_sample_period() -> f64 {
    0.001
}

impl Model {
    /// The initial true state from the initial-condition parameters.
    pub fn initial_state(&self) -> State {
        State::from_initial_condition(&self.initial)
    }

    /// The true state: the plant's, or the initial one before initialisation.
    pub fn truth(&self) -> State {
        if let Some(x) = self.intermediate {
            return x;
        }
        self.plant
            .as_ref()
            .map_or_else(|| self.initial_state(), |p| *p.state())
    }

    /// The state derivative at the current state, inputs and disturbance (before initialisation: at
    /// the initial state, without disturbance).
    pub fn derivative(&self) -> plant::StateVector {
        match &self.plant {
            Some(p) => p.derivative_in(&self.thrust, self.wind_input),
            None => {
                let f = plant::saturate(&self.params, &self.thrust);
                plant::derivatives(&self.params, &self.initial_state().x, &f, 0.0)
            }
        }
    }

    /// The rotor thrusts applied: in Co-Simulation those of the last step; in Model Exchange the
    /// inputs as saturated now.
    pub fn applied_thrust(&self) -> [f64; 4] {
        match &self.plant {
            Some(_) if self.model_exchange => plant::saturate(&self.params, &self.thrust),
            Some(p) => p.applied_thrust(),
            None => [0.0; 4],
        }
    }

    /// Stores a measurement; a missing group keeps its last value and clears its flag.
    pub fn store(&mut self, m: &Measurement) {
        m.store_into(&mut self.meas);
        self.valid = m.validity();
        // The stamp of the last sample that delivered anything, held like the values.
        if let (Some(t), true) = (m.taken, m.any()) {
            self.taken = t;
        }
    }

    /// Before initialisation the sensor outputs read the truth.
    fn preview_measurement(&mut self) {
        Measurement::noiseless(&self.initial_state()).store_into(&mut self.meas);
        self.valid = [true; 4];
    }
}

/// Where log messages go: (status, category, message). Set by the C layer to the host's logger.
pub type Logger = Box<dyn Fn(Status, &str, &str)>;

/// One FMU instance.
pub struct Instance {
    name: String,
    logger: Logger,
    logging_on: bool,
    categories: Vec<bool>,
    pub(crate) phase: Phase,
    pub(crate) model: Model,
    pub(crate) start_time: f64,
    stop_time: Option<f64>,
    pub(crate) time: f64,
    terminated: bool,
    /// An FMI 3.0 instance (the same model and state machine; the function names in its log
    /// messages are fmi3's).
    pub(crate) fmi3: bool,
    /// The parameters every variable starts from (the airframe's, or the default), what
    /// fmi2Reset goes back to.
    defaults: Params,
    /// FMI 3: the importer's intermediate-update callback, called after every RK4 sub-step.
    pub(crate) intermediate_hook: Option<crate::fmi3::intermediate::Hook>,
    /// Test builds only (`--features fault-injection`): panic in fmi2DoStep, to prove a panic never
    /// crosses the FFI boundary. The packaged FMU is built without it and has no such code.
    #[cfg(feature = "fault-injection")]
    inject_panic: bool,
}

fn allowed(phase: Phase, allowed: &[Phase]) -> bool {
    allowed.contains(&phase)
}

use Phase::{
    ContinuousTimeMode, Error as PhError, EventMode, InitializationMode, Instantiated, StepComplete,
    StepFailed, Terminated,
};

const SET_PHASES: [Phase; 5] = [
    Instantiated,
    InitializationMode,
    StepComplete,
    EventMode,
    ContinuousTimeMode,
];
const GET_PHASES: [Phase; 8] = [
    InitializationMode,
    StepComplete,
    StepFailed,
    Terminated,
    PhError,
    EventMode,
    ContinuousTimeMode,
    Phase::IntermediateUpdate,
];

impl Instance {
    /// A fresh instance with every variable at its start value, for Co-Simulation or (with
    /// `model_exchange`) Model Exchange.
    pub fn new(name: &str, logger: Logger, logging_on: bool, model_exchange: bool) -> Self {
        let mut model = Model {
            model_exchange,
            ..Model::default()
        };
        model.preview_measurement();
        Self {
            name: name.to_owned(),
            logger,
            logging_on,
            categories: vec![true; LOG_CATEGORIES.len()],
            phase: Instantiated,
            model,
            start_time: 0.0,
            stop_time: None,
            time: 0.0,
            terminated: false,
            fmi3: false,
            defaults: Params::default(),
            intermediate_hook: None,
            #[cfg(feature = "fault-injection")]
            inject_panic: std::env::var_os("PIDA_FMU_INJECT_PANIC").is_some(),
        }
    }

    /// Starts every variable from `params` (an airframe's) instead of the default, now and after
    /// every reset.
    pub fn set_defaults(&mut self, params: Params) {
        self.model = Model {
            model_exchange: self.model.model_exchange,
            ..Model::with_params(params.clone())
        };
        self.model.preview_measurement();
        self.defaults = params;
    }

    /// The instance name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The C name of function `f` in this instance's FMI version (`DoStep`: fmi2DoStep or fmi3DoStep).
    pub(crate) fn c_name(&self, f: &str) -> String {
        format!("{}{f}", if self.fmi3 { "fmi3" } else { "fmi2" })
    }

    /// True for an instance of the Model Exchange interface.
    pub fn model_exchange(&self) -> bool {
        self.model.model_exchange
    }

    /// Logs `msg` under `category` if logging is on for it; discards and errors always (they refuse
    /// something the host asked for, and the host must be able to see why).
    pub fn log(&self, status: Status, category: &str, msg: &str) {
        let enabled = |c: &str| {
            LOG_CATEGORIES
                .iter()
                .position(|(n, _)| *n == c)
                .is_none_or(|i| self.categories[i])
        };
        if status >= Status::Discard || (self.logging_on && (enabled(category) || enabled("logAll"))) {
            (self.logger)(status, category, msg);
        }
    }

    /// Logs an error and returns fmi2Error.
    pub fn error(&self, msg: &str) -> Status {
        self.log(Status::Error, "logStatusError", msg);
        Status::Error
    }

    pub(crate) fn check(&self, func: &str, phases: &[Phase]) -> Result<(), Status> {
        if allowed(self.phase, phases) {
            self.log(Status::Ok, "logFmiCall", func);
            Ok(())
        } else {
            Err(self.error(&format!(
                "illegal call sequence: {func} is not allowed in state {:?}",
                self.phase
            )))
        }
    }

    /// After a panic: nothing but reset or free is allowed.
    pub fn poison(&mut self) {
        self.phase = PhError;
    }

    /// fmi2SetDebugLogging.
    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> Status {
        for c in categories {
            if !LOG_CATEGORIES.iter().any(|(n, _)| n == c) {
                return self.error(&format!("unknown log category `{c}`; declared: logStatusError, logStatusWarning, logStatusDiscard, logFmiCall, logAll"));
            }
        }
        self.logging_on = on;
        if categories.is_empty() {
            self.categories.iter_mut().for_each(|c| *c = on);
        } else {
            for (i, (n, _)) in LOG_CATEGORIES.iter().enumerate() {
                if categories.contains(n) {
                    self.categories[i] = on;
                }
            }
        }
        Status::Ok
    }

    /// fmi2SetupExperiment.
    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Status {
        if let Err(s) = self.check("fmi2SetupExperiment", &[Instantiated]) {
            return s;
        }
        self.experiment(start, stop)
    }

    /// The experiment's start and stop times (FMI 3 passes them to fmi3EnterInitializationMode).
    pub(crate) fn experiment(&mut self, start: f64, stop: Option<f64>) -> Status {
        if !start.is_finite() || stop.is_some_and(|t| !t.is_finite() || t < start) {
            return self.error(&format!("invalid experiment: start {start}, stop {stop:?}"));
        }
        self.start_time = start;
        self.stop_time = stop;
        self.time = start;
        Status::Ok
    }

    /// fmi2EnterInitializationMode.
    pub fn enter_initialization_mode(&mut self) -> Status {
        if let Err(s) = self.check(&self.c_name("EnterInitializationMode"), &[Instantiated]) {
            return s;
        }
        self.phase = InitializationMode;
        Status::Ok
    }

    /// fmi2ExitInitializationMode: validates the parameters, builds the plant, samples the sensors.
    pub fn exit_initialization_mode(&mut self) -> Status {
        if let Err(s) = self.check(&self.c_name("ExitInitializationMode"), &[InitializationMode]) {
            return s;
        }
        let m = &mut self.model;
        if m.model_exchange {
            if m.params.has_powertrain() {
                return self.error(
                    "cannot initialise: motor lag, an idle speed and a battery (motor_time_constant, min_rotor_speed, battery_cells) need states of their own that a Model Exchange host does not integrate here; use Co-Simulation",
                );
            }
            if m.wind.dryden_wind_at_6m != 0.0 {
                return self.error(
                    "cannot initialise: Dryden turbulence is sampled inside Co-Simulation steps; a Model Exchange host can feed turbulence through the wind.* inputs",
                );
            }
        }
        let seed = seed_from_halves(m.seed, m.seed_high);
        let wind = m.wind.settings();
        let input = m.wind_input;
        let plant = Plant::new(m.params.clone(), m.initial_state(), seed)
            .and_then(|p| p.starting_at(self.start_time))
            .and_then(|p| p.with_wind(wind, seed))
            .and_then(|mut p| p.set_wind_input(input).map(|()| p));
        match plant {
            Ok(mut p) => {
                p.set_disturbance_active(m.disturbance_on);
                if m.model_exchange {
                    // The disturbance is a discrete state from here; the first sample is taken
                    // now, the next at the time event start + sample_period.
                    p.hold_disturbance_at(self.start_time);
                    m.samples = 1;
                }
                let meas = p.measure();
                m.store(&meas);
                m.plant = Some(p);
                self.time = self.start_time;
                self.phase = if m.model_exchange { EventMode } else { StepComplete };
                Status::Ok
            }
            Err(e) => self.error(&format!("cannot initialise: {e}")),
        }
    }

    /// fmi2Terminate.
    pub fn terminate(&mut self) -> Status {
        if let Err(s) = self.check(
            &self.c_name("Terminate"),
            &[StepComplete, StepFailed, EventMode, ContinuousTimeMode],
        ) {
            return s;
        }
        self.phase = Terminated;
        Status::Ok
    }

    /// fmi2Reset: back to the state after instantiation, every variable at its start value.
    pub fn reset(&mut self) -> Status {
        if self.phase == Phase::IntermediateUpdate {
            return self.error(&format!(
                "illegal call sequence: {} inside the intermediate update of a step",
                self.c_name("Reset")
            ));
        }
        self.log(Status::Ok, "logFmiCall", &self.c_name("Reset"));
        self.model = Model {
            model_exchange: self.model.model_exchange,
            ..Model::with_params(self.defaults.clone())
        };
        self.model.preview_measurement();
        self.phase = Instantiated;
        self.start_time = 0.0;
        self.stop_time = None;
        self.time = 0.0;
        self.terminated = false;
        Status::Ok
    }

    /// fmi2DoStep.
    pub fn do_step(&mut self, t: f64, h: f64) -> Status {
        let (func, thrust) = match self.prepare_step(t, h) {
            Ok(p) => p,
            Err(s) => return s,
        };
        let result = match self.model.plant.as_mut() {
            Some(plant) => plant.step(thrust, h).map(|()| None),
            None => return self.error(&format!("{func}: the plant is not initialised")),
        };
        self.finish_step(func, t, result)
    }

    /// The checks of a step from `t` of `h`: its name in this version and the thrusts to apply.
    pub(crate) fn prepare_step(&mut self, t: f64, h: f64) -> Result<(&'static str, [f64; 4]), Status> {
        // A static name: this runs every step, and must not allocate.
        let func = if self.fmi3 { "fmi3DoStep" } else { "fmi2DoStep" };
        self.check(func, &[StepComplete])?;
        if !(h.is_finite() && h > 0.0 && t.is_finite()) {
            return Err(self.error(&format!("{func}: invalid step t = {t}, h = {h}")));
        }
        let tol = 1e-9 * self.time.abs().max(1.0);
        if (t - self.time).abs() > tol {
            return Err(self.error(&format!(
                "{func}: communication point {t} does not match the FMU's time {}",
                self.time
            )));
        }
        if let Some(stop) = self.stop_time
            && t + h > stop + tol
        {
            return Err(self.error(&format!("{func}: step to {} passes the stop time {stop}", t + h)));
        }
        #[cfg(feature = "fault-injection")]
        if self.inject_panic {
            panic!("injected panic (PIDA_FMU_INJECT_PANIC is set)");
        }
        let wind_input = self.model.wind_input;
        let limit = match self.model.plant.as_mut() {
            None => return Err(self.error(&format!("{func}: the plant is not initialised"))),
            Some(plant) => plant
                .set_wind_input(wind_input)
                .map(|()| plant.params().max_step()),
        };
        let limit = match limit {
            Ok(l) => l,
            Err(e) => return Err(self.error(&format!("{func}: wind.* inputs {wind_input:?} refused: {e}"))),
        };
        // A step the plant would take seconds (or forever) over is the host's error, not a model
        // failure: refused, and the instance stays where it was.
        if h > limit {
            return Err(self.error(&format!(
                "{func}: step size {h} s is longer than the {limit} s this FMU integrates in one call"
            )));
        }
        Ok((func, self.model.thrust))
    }

    /// After the plant stepped (to its end, or to an early return): sample the sensors, or on a
    /// failed step (nothing moved) report it and stop.
    pub(crate) fn finish_step(
        &mut self,
        func: &str,
        t: f64,
        result: Result<Option<f64>, plant::PlantError>,
    ) -> Status {
        let Some(plant) = self.model.plant.as_mut() else {
            return self.error(&format!("{func}: the plant is not initialised"));
        };
        match result {
            Ok(_) => {
                let meas = plant.measure();
                self.time = plant.time();
                self.model.store(&meas);
                Status::Ok
            }
            Err(e) => {
                self.phase = StepFailed;
                self.terminated = true;
                self.log(
                    Status::Discard,
                    "logStatusDiscard",
                    &format!(
                        "{func} from t = {t} discarded: {e}; the state at t = {} is kept",
                        self.time
                    ),
                );
                Status::Discard
            }
        }
    }

    /// fmi2GetRealStatus(fmi2LastSuccessfulTime).
    pub fn last_successful_time(&self) -> f64 {
        self.time
    }

    /// fmi2GetBooleanStatus(fmi2Terminated).
    pub fn terminated(&self) -> bool {
        self.terminated
    }

    /// fmi2GetFMUstate.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            phase: self.phase,
            model: self.model.clone(),
            start_time: self.start_time,
            stop_time: self.stop_time,
            time: self.time,
            terminated: self.terminated,
        }
    }

    /// fmi2SetFMUstate.
    pub fn restore(&mut self, s: &Snapshot) {
        self.phase = s.phase;
        self.model = s.model.clone();
        self.start_time = s.start_time;
        self.stop_time = s.stop_time;
        self.time = s.time;
        self.terminated = s.terminated;
    }
}

//! The component FMU's instance in safe Rust: the FMI 2.0 Co-Simulation state machine, the values
//! behind the variable table, the step, and the FMU state. The C layer (`export`) only converts
//! pointers and statuses.
//!
//! A step's timing, the one a sampled controller has in any master: the inputs set at the
//! communication point t_k are taken by fmi2DoStep(t_k, h), which computes the component's answer
//! (u_k, or x̂_k) and holds it on the outputs until the next step. So no output depends on an input
//! of its own communication point (`dependencies=""`: no algebraic loop for a master to see); a
//! sequential master (ours: y_k → estimator → controller → plant in one period) reads the answer
//! right after the step and applies it over [t_k, t_k + h], a Jacobi master one period later.

use component::{
    ControllerComponent, ControllerSlot, EstimatorComponent, EstimatorSlot, Health, ParameterEstimate,
};
use controller::{ControllerGains, Setpoint};
use estimator::snapshot::{Reader, Writer};
use plant::{Measurement, State, StateVector, hover_trim};

use crate::config::{ComponentConfig, Role};
use crate::vars::{
    self, CONTROLLER_BOOL_IN, CONTROLLER_BOOL_OUT, CONTROLLER_REAL_IN, CONTROLLER_REAL_OUT, Causality,
    ESTIMATOR_BOOL_IN, ESTIMATOR_BOOL_OUT, ESTIMATOR_REAL_IN, ESTIMATOR_REAL_OUT, REFERENCE_BOOL_OUT,
    REFERENCE_REAL_OUT, Slot, Ty, Var,
};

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
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// After fmi2Instantiate or fmi2Reset.
    Instantiated,
    /// Between fmi2EnterInitializationMode and fmi2ExitInitializationMode.
    Initialization,
    /// Ready for fmi2DoStep.
    StepComplete,
    /// After fmi2Terminate.
    Terminated,
    /// After an error the instance cannot recover from (a panic, a failed step): reset or free.
    Error,
}

/// A value of any of the table's types.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// fmi2Real.
    Real(f64),
    /// fmi2Integer.
    Integer(i32),
    /// fmi2Boolean.
    Boolean(bool),
}

/// Where the host's log messages go: status, category, message.
pub type Logger = Box<dyn Fn(Status, &str, &str) + Send>;

/// The component itself, once initialised.
enum Built {
    Controller(Box<ControllerSlot>),
    Estimator(Box<EstimatorSlot>),
    /// A reference has no memory but its step count.
    Reference,
}

/// What a Get/SetFMUstate copies: every value and the component's whole memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Saved {
    k: u64,
    real_in: Vec<f64>,
    bool_in: Vec<bool>,
    real_out: Vec<f64>,
    bool_out: Vec<bool>,
    component: Vec<u8>,
}

/// The tag a serialised FMU state starts with (and its version).
const STATE_TAG: &str = "pida component FMU state 1";
/// The largest part of a serialised state read (a GF's memory is ~10 KB).
const MAX_PART: usize = 16 << 20;

/// One instance.
pub struct Instance {
    name: String,
    logger: Logger,
    logging: bool,
    /// What it is (from the resources).
    config: ComponentConfig,
    /// The GUID it was instantiated with.
    pub guid: String,
    /// The table.
    vars: Vec<Var>,
    /// The gains as packaged, then as set.
    base_gains: Option<ControllerGains>,
    gains: Vec<f64>,
    seed: [i32; 2],
    real_in: Vec<f64>,
    bool_in: Vec<bool>,
    real_out: Vec<f64>,
    bool_out: Vec<bool>,
    phase: Phase,
    built: Option<Built>,
    /// Steps taken: the component's k.
    k: u64,
    start: f64,
    /// Instantiated through the FMI 3 API: messages name FMI 3's functions.
    pub fmi3: bool,
}

/// FMI 2 function names as FMI 3 calls them, where the two differ by more than the prefix (the
/// rest is renamed by the prefix alone: fmi2DoStep is fmi3DoStep, and so on).
const FMI3_NAMES: [(&str, &str); 6] = [
    ("fmi2GetFMUstate", "fmi3GetFMUState"),
    ("fmi2SetFMUstate", "fmi3SetFMUState"),
    ("fmi2SerializeFMUstate", "fmi3SerializeFMUState"),
    ("fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState"),
    ("fmi2SetupExperiment", "fmi3EnterInitializationMode"),
    ("fmi2Instantiate", "fmi3InstantiateCoSimulation"),
];

/// `msg` with the FMI 2 calls it names renamed to their FMI 3 twins.
fn in_fmi3_terms(msg: &str) -> String {
    let mut m = msg.to_owned();
    for (two, three) in FMI3_NAMES {
        m = m.replace(two, three);
    }
    m.replace("fmi2", "fmi3")
}

impl Instance {
    /// A fresh instance of the component `config` describes.
    pub fn new(
        name: &str,
        logger: Logger,
        logging: bool,
        config: ComponentConfig,
        guid: String,
    ) -> Result<Self, String> {
        let base_gains = config.controller_gains().map_err(|e| e.to_string())?;
        let vars = vars::variables(&config, base_gains.as_ref());
        let mut inst = Self {
            name: name.to_owned(),
            logger,
            logging,
            config,
            guid,
            vars,
            base_gains,
            gains: Vec::new(),
            seed: [0; 2],
            real_in: Vec::new(),
            bool_in: Vec::new(),
            real_out: Vec::new(),
            bool_out: Vec::new(),
            phase: Phase::Instantiated,
            built: None,
            k: 0,
            start: 0.0,
            fmi3: false,
        };
        inst.reset();
        Ok(inst)
    }

    /// The instance's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Back to the start values (fmi2Reset; also the instance's first state).
    pub fn reset(&mut self) {
        self.gains = self
            .base_gains
            .as_ref()
            .map(|g| g.named_values().into_iter().map(|(_, v)| v).collect())
            .unwrap_or_default();
        self.seed = [0; 2];
        let (ri, bi) = match self.config.role {
            Role::Controller => (CONTROLLER_REAL_IN, CONTROLLER_BOOL_IN),
            Role::Estimator => (ESTIMATOR_REAL_IN, ESTIMATOR_BOOL_IN),
            Role::Reference => (0, 0),
        };
        self.real_in = vec![0.0; ri];
        self.bool_in = vec![false; bi];
        let (ro, bo) = start_outputs(&self.config);
        self.real_out = ro;
        self.bool_out = bo;
        self.built = None;
        self.k = 0;
        self.start = 0.0;
        self.phase = Phase::Instantiated;
    }

    /// The variable table.
    pub fn variables(&self) -> &[Var] {
        &self.vars
    }

    /// Logs an error and returns the Error status.
    pub fn error(&self, msg: &str) -> Status {
        if self.fmi3 {
            (self.logger)(Status::Error, "logStatusError", &in_fmi3_terms(msg));
            return Status::Error;
        }
        (self.logger)(Status::Error, "logStatusError", msg);
        Status::Error
    }

    fn trace(&self, msg: &str) {
        if self.logging {
            let renamed;
            let msg = if self.fmi3 {
                renamed = in_fmi3_terms(msg);
                &renamed
            } else {
                msg
            };
            (self.logger)(Status::Ok, "logFmiCall", msg);
        }
    }

    /// fmi2SetDebugLogging.
    pub fn set_debug_logging(&mut self, on: bool) -> Status {
        self.logging = on;
        Status::Ok
    }

    /// Marks the instance unusable (after a panic).
    pub fn poison(&mut self) {
        self.phase = Phase::Error;
    }

    /// fmi2SetupExperiment.
    pub fn setup_experiment(&mut self, start: f64) -> Status {
        if self.phase != Phase::Instantiated {
            return self.error("fmi2SetupExperiment: only after fmi2Instantiate or fmi2Reset");
        }
        if !start.is_finite() {
            return self.error(&format!("fmi2SetupExperiment: start time {start} is not finite"));
        }
        self.start = start;
        Status::Ok
    }

    /// fmi2EnterInitializationMode.
    pub fn enter_initialization(&mut self) -> Status {
        if self.phase != Phase::Instantiated {
            return self.error("fmi2EnterInitializationMode: only after fmi2Instantiate or fmi2Reset");
        }
        self.phase = Phase::Initialization;
        Status::Ok
    }

    /// fmi2ExitInitializationMode: the component is built from the parameters set.
    pub fn exit_initialization(&mut self) -> Status {
        if self.phase != Phase::Initialization {
            return self.error("fmi2ExitInitializationMode: only in initialisation mode");
        }
        let scenario = &self.config.scenario;
        let built = match (self.config.role, &self.base_gains) {
            (Role::Controller, Some(base)) => {
                let gains = base.with_named_values(&self.gains);
                if let Err(e) = gains.validate("the gains set on this FMU") {
                    return self.error(&format!("fmi2ExitInitializationMode: {e}"));
                }
                Built::Controller(Box::new(ControllerSlot::new(
                    scenario,
                    &gains,
                    self.config.estimator,
                )))
            }
            (Role::Controller, None) => {
                return self.error("fmi2ExitInitializationMode: a controller without gains");
            }
            (Role::Reference, _) => Built::Reference,
            (Role::Estimator, _) => {
                let seed = u64::from(self.seed[0] as u32) | (u64::from(self.seed[1] as u32) << 32);
                Built::Estimator(Box::new(EstimatorSlot::new(
                    scenario,
                    seed,
                    self.config.estimator,
                )))
            }
        };
        self.built = Some(built);
        self.phase = Phase::StepComplete;
        Status::Ok
    }

    /// fmi2Terminate.
    pub fn terminate(&mut self) -> Status {
        if self.phase != Phase::StepComplete {
            return self.error("fmi2Terminate: only after initialisation");
        }
        self.phase = Phase::Terminated;
        Status::Ok
    }

    fn lookup(&self, func: &str, vr: u32) -> Result<&Var, Status> {
        self.vars.get(vr as usize).ok_or_else(|| {
            self.error(&format!(
                "{func}: unknown value reference {vr} (this FMU has {} variables)",
                self.vars.len()
            ))
        })
    }

    /// Reads the variables `vrs` of type `ty`; `put(i, v)` stores the i-th value.
    pub fn get(&self, func: &str, ty: Ty, vrs: &[u32], put: &mut dyn FnMut(usize, Value)) -> Status {
        if matches!(self.phase, Phase::Instantiated | Phase::Error) {
            return self.error(&format!(
                "{func}: not before fmi2EnterInitializationMode (nor after an error)"
            ));
        }
        for (i, &vr) in vrs.iter().enumerate() {
            let var = match self.lookup(func, vr) {
                Ok(v) => v,
                Err(s) => return s,
            };
            if var.ty != ty {
                return self.error(&format!(
                    "{func}: `{}` (value reference {vr}) is a {:?}",
                    var.name, var.ty
                ));
            }
            put(
                i,
                match var.slot {
                    Slot::Gain(j) => Value::Real(self.gains[j]),
                    Slot::Seed(j) => Value::Integer(self.seed[j]),
                    Slot::RealIn(j) => Value::Real(self.real_in[j]),
                    Slot::BoolIn(j) => Value::Boolean(self.bool_in[j]),
                    Slot::RealOut(j) => Value::Real(self.real_out[j]),
                    Slot::BoolOut(j) => Value::Boolean(self.bool_out[j]),
                },
            );
        }
        Status::Ok
    }

    /// Sets the variables `vrs`; `value(i)` is the i-th value. Parameters only before
    /// initialisation ends (the law is built from them), inputs until termination, outputs never;
    /// a non-finite Real is refused naming the variable.
    pub fn set(&mut self, func: &str, ty: Ty, vrs: &[u32], value: &dyn Fn(usize) -> Value) -> Status {
        if matches!(self.phase, Phase::Terminated | Phase::Error) {
            return self.error(&format!("{func}: not after fmi2Terminate or an error"));
        }
        // Checked whole before anything is written: a refused call changes nothing.
        for (i, &vr) in vrs.iter().enumerate() {
            let var = match self.lookup(func, vr) {
                Ok(v) => v,
                Err(s) => return s,
            };
            if var.ty != ty {
                return self.error(&format!(
                    "{func}: `{}` (value reference {vr}) is a {:?}",
                    var.name, var.ty
                ));
            }
            match var.causality {
                Causality::Output => return self.error(&format!("{func}: `{}` is an output", var.name)),
                Causality::Parameter
                    if !matches!(self.phase, Phase::Instantiated | Phase::Initialization) =>
                {
                    return self.error(&format!(
                        "{func}: `{}` is a fixed parameter: set it before fmi2ExitInitializationMode",
                        var.name
                    ));
                }
                _ => {}
            }
            if let Value::Real(x) = value(i)
                && !x.is_finite()
            {
                return self.error(&format!("{func}: `{}` = {x} is not finite", var.name));
            }
        }
        for (i, &vr) in vrs.iter().enumerate() {
            let slot = self.vars[vr as usize].slot;
            match (slot, value(i)) {
                (Slot::Gain(j), Value::Real(x)) => self.gains[j] = x,
                (Slot::Seed(j), Value::Integer(x)) => self.seed[j] = x,
                (Slot::RealIn(j), Value::Real(x)) => self.real_in[j] = x,
                (Slot::BoolIn(j), Value::Boolean(b)) => self.bool_in[j] = b,
                _ => {}
            }
        }
        Status::Ok
    }

    /// fmi2DoStep(t, h): the component answers the inputs set at t (see the module's timing).
    pub fn do_step(&mut self, t: f64, h: f64) -> Status {
        if self.phase != Phase::StepComplete {
            return self.error("fmi2DoStep: only after initialisation and before fmi2Terminate");
        }
        let period = self.config.scenario.period;
        if !(h.is_finite() && (h - period).abs() <= 1e-9 * period) {
            return self.error(&format!(
                "fmi2DoStep: communication step size {h} s; this component runs at its period {period} s"
            ));
        }
        if !t.is_finite() {
            return self.error(&format!("fmi2DoStep: communication point {t} is not finite"));
        }
        self.trace(&format!("fmi2DoStep(t = {t}, h = {h}) at k = {}", self.k));
        let k = self.k;
        let (ri, bi) = (&self.real_in, &self.bool_in);
        match &mut self.built {
            Some(Built::Controller(c)) => {
                if bi[3] {
                    c.adapt(&ParameterEstimate {
                        mass: ri[23],
                        roll_bias: ri[24],
                    });
                }
                let sp = Setpoint {
                    attitude: [ri[0], ri[1], ri[2]],
                    altitude: ri[3],
                    position: bi[0].then(|| [ri[4], ri[5]]),
                    acceleration: bi[1].then(|| [ri[6], ri[7]]),
                    velocity: bi[2].then(|| [ri[8], ri[9], ri[10]]),
                };
                let x = State {
                    x: StateVector::from_column_slice(&ri[11..23]),
                };
                let d = c.control(k, t, &sp, &x);
                self.real_out[0..4].copy_from_slice(&d.thrust);
                if let Some(cmd) = d.command {
                    self.real_out[4..8].copy_from_slice(&cmd.wrench);
                    self.real_out[8..11].copy_from_slice(&cmd.attitude_ref);
                    self.bool_out[0] = cmd.saturated;
                }
                self.bool_out[1] = d.command.is_some();
            }
            Some(Built::Estimator(e)) => {
                let valid = [bi[0], bi[1], bi[2], bi[3]];
                let m = Measurement::from_flat(&ri[0..10], valid);
                let m = m.taken_at(m.any().then_some(ri[10]));
                let u = [ri[11], ri[12], ri[13], ri[14]];
                let x = e.estimate(k, &m, &u);
                self.real_out[0..12].copy_from_slice(x.x.as_slice());
                let sigma = e.sigma();
                if let Some(s) = sigma {
                    self.real_out[12..24].copy_from_slice(&s);
                }
                let p = e.parameters();
                if let Some(p) = p {
                    self.real_out[24] = p.mass;
                    self.real_out[25] = p.roll_bias;
                }
                let health = e.health();
                self.bool_out = vec![
                    sigma.is_some(),
                    p.is_some(),
                    health.is_some(),
                    health == Some(Health::Diverged),
                ];
            }
            Some(Built::Reference) => {
                // r at the next communication point, timed by the step count (as the loop times
                // it: k·h), not by summing the master's step sizes.
                let t_next = self.start + (k + 1) as f64 * period;
                let (ro, bo) = reference_at(&self.config, t_next);
                self.real_out = ro;
                self.bool_out = bo;
            }
            None => return self.error("fmi2DoStep: the component was not built"),
        }
        self.k += 1;
        Status::Ok
    }

    /// fmi2GetFMUstate: a copy of every value and the component's memory.
    pub fn save(&self) -> Result<Saved, Status> {
        if self.phase != Phase::StepComplete {
            return Err(self.error("fmi2GetFMUstate: only after initialisation and before fmi2Terminate"));
        }
        let component = match &self.built {
            Some(Built::Controller(c)) => c.snapshot(),
            Some(Built::Estimator(e)) => e.snapshot(),
            Some(Built::Reference) => Some(Vec::new()),
            None => None,
        };
        let Some(component) = component else {
            return Err(self.error("fmi2GetFMUstate: the component takes no snapshot"));
        };
        Ok(Saved {
            k: self.k,
            real_in: self.real_in.clone(),
            bool_in: self.bool_in.clone(),
            real_out: self.real_out.clone(),
            bool_out: self.bool_out.clone(),
            component,
        })
    }

    /// fmi2SetFMUstate: back to `s` (a state of an instance of this FMU); a refused one changes
    /// nothing.
    pub fn load(&mut self, s: &Saved) -> Status {
        if self.phase != Phase::StepComplete {
            return self.error("fmi2SetFMUstate: only after initialisation and before fmi2Terminate");
        }
        if s.real_in.len() != self.real_in.len()
            || s.bool_in.len() != self.bool_in.len()
            || s.real_out.len() != self.real_out.len()
            || s.bool_out.len() != self.bool_out.len()
        {
            return self.error("fmi2SetFMUstate: a state of another component");
        }
        let restored = match &mut self.built {
            Some(Built::Controller(c)) => c.restore(&s.component),
            Some(Built::Estimator(e)) => e.restore(&s.component),
            Some(Built::Reference) => Ok(()),
            None => return self.error("fmi2SetFMUstate: the component was not built"),
        };
        if let Err(e) = restored {
            return self.error(&format!("fmi2SetFMUstate: {e}"));
        }
        self.k = s.k;
        self.real_in.clone_from(&s.real_in);
        self.bool_in.clone_from(&s.bool_in);
        self.real_out.clone_from(&s.real_out);
        self.bool_out.clone_from(&s.bool_out);
        Status::Ok
    }

    /// fmi2SerializeFMUstate's bytes: tagged with the GUID, so that another FMU's refuses them.
    pub fn serialize(&self, s: &Saved) -> Vec<u8> {
        let mut w = Writer::new(STATE_TAG);
        w.bytes(self.guid.as_bytes());
        w.u64(s.k);
        w.f64s(&s.real_in);
        w.bools(&s.bool_in);
        w.f64s(&s.real_out);
        w.bools(&s.bool_out);
        w.bytes(&s.component);
        w.finish()
    }

    /// fmi2DeSerializeFMUstate: bytes of [`Instance::serialize`] of this FMU, checked whole.
    pub fn deserialize(&self, bytes: &[u8]) -> Result<Saved, Status> {
        let fail = |e: &dyn std::fmt::Display| self.error(&format!("fmi2DeSerializeFMUstate: {e}"));
        let mut r = Reader::new(bytes, STATE_TAG).map_err(|e| fail(&e))?;
        let guid = r.bytes(1024).map_err(|e| fail(&e))?;
        if guid != self.guid.as_bytes() {
            return Err(fail(&format!(
                "a state of the FMU {}, this one is {}",
                String::from_utf8_lossy(guid),
                self.guid
            )));
        }
        let k = r.u64().map_err(|e| fail(&e))?;
        let mut s = Saved {
            k,
            real_in: vec![0.0; self.real_in.len()],
            bool_in: vec![false; self.bool_in.len()],
            real_out: vec![0.0; self.real_out.len()],
            bool_out: vec![false; self.bool_out.len()],
            component: Vec::new(),
        };
        r.f64s("inputs", &mut s.real_in).map_err(|e| fail(&e))?;
        r.bools("Boolean inputs", &mut s.bool_in).map_err(|e| fail(&e))?;
        r.f64s("outputs", &mut s.real_out).map_err(|e| fail(&e))?;
        r.bools("Boolean outputs", &mut s.bool_out)
            .map_err(|e| fail(&e))?;
        s.component = r.bytes(MAX_PART).map_err(|e| fail(&e))?.to_vec();
        r.finish().map_err(|e| fail(&e))?;
        Ok(s)
    }
}

/// The outputs before the first step: a controller's hover trim of its model (what an open loop
/// holds), an estimator's initial belief with nothing stated about it.
pub fn start_outputs(config: &ComponentConfig) -> (Vec<f64>, Vec<bool>) {
    match config.role {
        Role::Controller => {
            let mut r = vec![0.0; CONTROLLER_REAL_OUT];
            r[0..4].copy_from_slice(&hover_trim(&config.scenario.model_params()));
            (r, vec![false; CONTROLLER_BOOL_OUT])
        }
        Role::Reference => reference_at(config, 0.0),
        Role::Estimator => {
            let mut r = vec![0.0; ESTIMATOR_REAL_OUT];
            r[0..12].copy_from_slice(config.scenario.believed_initial_state().x.as_slice());
            r[24] = config.scenario.model_params().mass;
            (r, vec![false; ESTIMATOR_BOOL_OUT])
        }
    }
}

/// A reference FMU's outputs at time `t`: the scenario's r(t).
fn reference_at(config: &ComponentConfig, t: f64) -> (Vec<f64>, Vec<bool>) {
    let s = &config.scenario;
    let sp = s.reference.setpoint(t, &s.initial);
    let mut r = vec![0.0; REFERENCE_REAL_OUT];
    r[0..3].copy_from_slice(&sp.attitude);
    r[3] = sp.altitude;
    r[4..6].copy_from_slice(&sp.position.unwrap_or_default());
    r[6..8].copy_from_slice(&sp.acceleration.unwrap_or_default());
    r[8..11].copy_from_slice(&sp.velocity.unwrap_or_default());
    let b = vec![
        sp.position.is_some(),
        sp.acceleration.is_some(),
        sp.velocity.is_some(),
    ];
    debug_assert_eq!(b.len(), REFERENCE_BOOL_OUT);
    (r, b)
}

/// The start value a variable declares.
pub fn start_of(config: &ComponentConfig, gains: &[f64], var: &Var) -> Value {
    let (ro, bo) = start_outputs(config);
    match var.slot {
        Slot::Gain(j) => Value::Real(gains[j]),
        Slot::Seed(_) => Value::Integer(0),
        Slot::RealIn(_) => Value::Real(0.0),
        Slot::BoolIn(_) => Value::Boolean(false),
        Slot::RealOut(j) => Value::Real(ro[j]),
        Slot::BoolOut(j) => Value::Boolean(bo[j]),
    }
}

//! Model Exchange in safe Rust: the host integrates the 12 states between events; the FMU gives the
//! derivatives, the time events (the roll disturbance's holds and the sensor samples) and the
//! exact directional derivatives of the derivatives and continuous outputs.
//!
//! Discrete states change only in event mode: the disturbance sample (held constant on each
//! interval, the sample the Co-Simulation step uses there) and the sensor readings (sampled every
//! `param.sample_period` from the start time). A host that stops at every `nextEventTime` therefore
//! sees the same disturbance and the same random draws as a Co-Simulation run stepped at the
//! sampling period.

use plant::{N_STATES, State};

use crate::model::{Instance, Phase, Status};
use crate::vars::{Causality, derivatives, states, variables, vr};

use Phase::{ContinuousTimeMode, Error as PhError, EventMode, InitializationMode, Instantiated, Terminated};

/// What fmi2NewDiscreteStates reports (fmi2EventInfo).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventInfo {
    /// Another event iteration is needed (never: one iteration settles every discrete state).
    pub new_discrete_states_needed: bool,
    /// The model asks the host to stop.
    pub terminate_simulation: bool,
    /// The next time event, if any.
    pub next_event_time: Option<f64>,
}

/// The four rotor inputs' value references.
fn inputs() -> [u32; 4] {
    ["F1", "F2", "F3", "F4"].map(|n| vr(n).unwrap_or(u32::MAX))
}

/// One unknown of a directional derivative.
#[derive(Debug, Clone, Copy)]
enum Unknown {
    /// `der(state i)`.
    Derivative(usize),
    /// The state output i itself.
    State(usize),
    /// `altitude` = −z.
    Altitude,
    /// `applied.F(i+1)`: the input saturated.
    Applied(usize),
}

/// One known of a directional derivative.
#[derive(Debug, Clone, Copy)]
enum Known {
    State(usize),
    Input(usize),
    /// `wind.north`, `wind.east`, `wind.down`.
    Wind(usize),
}

/// The three wind inputs' value references (north, east, down).
fn wind_inputs() -> [u32; 3] {
    ["wind.north", "wind.east", "wind.down"].map(|n| vr(n).unwrap_or(u32::MAX))
}

/// Columns of ∂ẋ/∂(state, rotor command, wind input) of `plant` at its state with `command` and
/// `wind` held, by central differences of [`plant::Plant::derivative_in`]: with the air on, the
/// dynamics have frame and rotor drag, which the exact Jacobians (differentiated by hand without
/// the air) do not carry. Steps of 1e-6 of each variable's scale (at least 1), the difference's
/// error O(h²) ~ 1e-12 relative.
fn numeric_column(
    plant: &plant::Plant,
    command: &[f64; 4],
    wind: [f64; 3],
    known: Known,
) -> Result<[f64; N_STATES], String> {
    let eval = |delta: f64| -> Result<plant::StateVector, String> {
        let (mut p, mut c, mut w) = (plant.clone(), *command, wind);
        match known {
            Known::State(j) => {
                let mut x = *p.state();
                x.x[j] += delta;
                p.set_state(x).map_err(|e| e.to_string())?;
            }
            Known::Input(j) => c[j] += delta,
            Known::Wind(j) => w[j] += delta,
        }
        Ok(p.derivative_in(&c, w))
    };
    let at = match known {
        Known::State(j) => plant.state().x[j],
        Known::Input(j) => command[j],
        Known::Wind(j) => wind[j],
    };
    let h = 1e-6 * at.abs().max(1.0);
    let (up, down) = (eval(h)?, eval(-h)?);
    Ok(std::array::from_fn(|i| (up[i] - down[i]) / (2.0 * h)))
}

impl Instance {
    /// Refuses a Model Exchange function on a Co-Simulation instance or in a phase the standard
    /// does not allow it in.
    fn check_me(&self, func: &str, phases: &[Phase]) -> Result<(), Status> {
        if !self.model_exchange() {
            return Err(self.error(&format!(
                "{func} is a Model Exchange function; this instance was instantiated for Co-Simulation"
            )));
        }
        self.check(func, phases)
    }

    /// fmi2EnterEventMode.
    pub fn enter_event_mode(&mut self) -> Status {
        if let Err(s) = self.check_me("fmi2EnterEventMode", &[EventMode, ContinuousTimeMode]) {
            return s;
        }
        self.phase = EventMode;
        Status::Ok
    }

    /// fmi2EnterContinuousTimeMode.
    pub fn enter_continuous_time_mode(&mut self) -> Status {
        if let Err(s) = self.check_me("fmi2EnterContinuousTimeMode", &[EventMode]) {
            return s;
        }
        self.phase = ContinuousTimeMode;
        Status::Ok
    }

    /// The time of sensor sample `k`: a product, never a running sum, so event times do not drift.
    fn sample_time(&self, k: u64) -> f64 {
        self.start_time + k as f64 * self.model.sample_period
    }

    fn next_event(&self) -> Option<f64> {
        let sample = self.sample_time(self.model.samples);
        let plant = self.model.plant.as_ref()?;
        let disturbance = self
            .model
            .disturbance_on
            .then(|| plant.next_disturbance_change(self.time))
            .flatten();
        Some(disturbance.map_or(sample, |d| d.min(sample)))
    }

    /// fmi2NewDiscreteStates: at a sample time the sensors are sampled (once, however many sample
    /// times a host that ignored the events skipped), and the disturbance moves to the interval
    /// that starts now.
    pub fn new_discrete_states(&mut self) -> Result<EventInfo, Status> {
        self.check_me("fmi2NewDiscreteStates", &[EventMode])?;
        let t = self.time;
        let tol = 1e-9 * self.model.sample_period;
        let due = self.sample_time(self.model.samples);
        let Some(plant) = self.model.plant.as_mut() else {
            return Err(self.error("fmi2NewDiscreteStates: the plant is not initialised"));
        };
        plant.set_disturbance_active(self.model.disturbance_on);
        plant.hold_disturbance_at(t);
        if t >= due - tol {
            let meas = plant.measure();
            self.model.store(&meas);
            let period = self.model.sample_period;
            let next = ((t + tol - self.start_time) / period).floor() + 1.0;
            self.model.samples = if next.is_finite() && next > 0.0 {
                next as u64
            } else {
                self.model.samples + 1
            };
        }
        Ok(EventInfo {
            new_discrete_states_needed: false,
            terminate_simulation: false,
            next_event_time: self.next_event(),
        })
    }

    /// fmi2CompletedIntegratorStep: no step event is ever needed (the events are all time events).
    pub fn completed_integrator_step(&mut self) -> Result<bool, Status> {
        self.check_me("fmi2CompletedIntegratorStep", &[ContinuousTimeMode])?;
        Ok(false)
    }

    /// fmi2SetTime.
    pub fn set_time(&mut self, t: f64) -> Status {
        if let Err(s) = self.check_me("fmi2SetTime", &[EventMode, ContinuousTimeMode]) {
            return s;
        }
        let Some(plant) = self.model.plant.as_mut() else {
            return self.error("fmi2SetTime: the plant is not initialised");
        };
        match plant.set_time(t) {
            Ok(()) => {
                self.time = t;
                Status::Ok
            }
            Err(e) => self.error(&format!("fmi2SetTime: {e}")),
        }
    }

    fn check_nx(&self, func: &str, n: usize) -> Result<(), Status> {
        if n == N_STATES {
            Ok(())
        } else {
            Err(self.error(&format!(
                "{func}: nx = {n}, this model has {N_STATES} continuous states"
            )))
        }
    }

    /// fmi2SetContinuousStates: a non-finite state or one at the Euler singularity θ = ±90° is
    /// refused with fmi2Discard (the host should shorten its step); the states are then unchanged.
    pub fn set_continuous_states(&mut self, x: &[f64]) -> Status {
        if let Err(s) = self
            .check_me("fmi2SetContinuousStates", &[ContinuousTimeMode])
            .and_then(|()| self.check_nx("fmi2SetContinuousStates", x.len()))
        {
            return s;
        }
        let mut state = self.model.truth();
        state.x.copy_from_slice(x);
        let Some(plant) = self.model.plant.as_mut() else {
            return self.error("fmi2SetContinuousStates: the plant is not initialised");
        };
        match plant.set_state(state) {
            Ok(()) => Status::Ok,
            Err(e) => {
                self.log(
                    Status::Discard,
                    "logStatusDiscard",
                    &format!("fmi2SetContinuousStates refused: {e}; the states are unchanged"),
                );
                Status::Discard
            }
        }
    }

    /// fmi2GetContinuousStates.
    pub fn get_continuous_states(&self, out: &mut [f64]) -> Status {
        let phases = [
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
            PhError,
        ];
        if let Err(s) = self
            .check_me("fmi2GetContinuousStates", &phases)
            .and_then(|()| self.check_nx("fmi2GetContinuousStates", out.len()))
        {
            return s;
        }
        out.copy_from_slice(self.model.truth().x.as_slice());
        Status::Ok
    }

    /// fmi2GetDerivatives.
    pub fn get_derivatives(&self, out: &mut [f64]) -> Status {
        let phases = [EventMode, ContinuousTimeMode, Terminated, PhError];
        if let Err(s) = self
            .check_me("fmi2GetDerivatives", &phases)
            .and_then(|()| self.check_nx("fmi2GetDerivatives", out.len()))
        {
            return s;
        }
        let dx = self.model.derivative();
        if dx.iter().any(|v| !v.is_finite()) {
            self.log(
                Status::Discard,
                "logStatusDiscard",
                "fmi2GetDerivatives: the derivatives are not finite at this state",
            );
            return Status::Discard;
        }
        out.copy_from_slice(dx.as_slice());
        Status::Ok
    }

    /// fmi2GetNominalsOfContinuousStates: 1 for every state (metres, m/s, radians, rad/s: all of
    /// order one in flight).
    pub fn get_nominals(&self, out: &mut [f64]) -> Status {
        let phases = [Instantiated, EventMode, ContinuousTimeMode, Terminated, PhError];
        if let Err(s) = self
            .check_me("fmi2GetNominalsOfContinuousStates", &phases)
            .and_then(|()| self.check_nx("fmi2GetNominalsOfContinuousStates", out.len()))
        {
            return s;
        }
        out.fill(1.0);
        Status::Ok
    }

    /// fmi2GetEventIndicators: this model has none (numberOfEventIndicators="0").
    pub fn get_event_indicators(&self, n: usize) -> Status {
        let phases = [
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
            PhError,
        ];
        if let Err(s) = self.check_me("fmi2GetEventIndicators", &phases) {
            return s;
        }
        if n == 0 {
            Status::Ok
        } else {
            self.error(&format!(
                "fmi2GetEventIndicators: ni = {n}, this model has no event indicators"
            ))
        }
    }

    /// fmi2GetDirectionalDerivative: `dv_unknown = J · dv_known`, J the exact partial derivatives
    /// of the unknowns (`der(…)`, the state outputs, `altitude`, `applied.F*`) with respect to the
    /// knowns (the states, the rotor inputs and the wind inputs) at the current state and inputs,
    /// from [`plant::saturated_jacobians`] (the wind then acts on nothing), or with the air's drag
    /// on by central differences of the derivatives (`numeric_column`). Anything else (a discrete output, a parameter, an unknown
    /// reference) is refused with a log line, as is a point where the dynamics have no derivative.
    pub fn directional_derivative(
        &self,
        unknowns: &[u32],
        knowns: &[u32],
        dv_known: &[f64],
        dv_unknown: &mut [f64],
    ) -> Status {
        let func = "fmi2GetDirectionalDerivative";
        if !self.model_exchange() {
            return self.error(&format!(
                "{func}: offered by the Model Exchange interface (providesDirectionalDerivative there); this instance is Co-Simulation"
            ));
        }
        let phases = [
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
            PhError,
        ];
        if let Err(s) = self.check(func, &phases) {
            return s;
        }
        let (st, der, inp) = (states(), derivatives(), inputs());
        let name = |r: u32| variables().get(r as usize).map_or("?", |v| v.name);
        let mut rows = Vec::with_capacity(unknowns.len());
        for &r in unknowns {
            let row = if let Some(i) = der.iter().position(|d| *d == r) {
                Unknown::Derivative(i)
            } else if let Some(i) = st.iter().position(|d| *d == r) {
                Unknown::State(i)
            } else if Some(r) == vr("altitude") {
                Unknown::Altitude
            } else if let Some(i) = (0..4).find(|i| vr(&format!("applied.F{}", i + 1)) == Some(r)) {
                Unknown::Applied(i)
            } else {
                let what = match variables().get(r as usize) {
                    None => "no variable has it".to_owned(),
                    Some(v) if v.causality == Causality::Output => {
                        format!("`{}` is a discrete-time output, constant between events", v.name)
                    }
                    Some(v) => format!("`{}` is not an output or a state derivative", v.name),
                };
                return self.error(&format!("{func}: unknown value reference {r}: {what}"));
            };
            rows.push(row);
        }
        let mut cols = Vec::with_capacity(knowns.len());
        for &r in knowns {
            let col = if let Some(j) = st.iter().position(|d| *d == r) {
                Known::State(j)
            } else if let Some(j) = inp.iter().position(|d| *d == r) {
                Known::Input(j)
            } else if let Some(j) = wind_inputs().iter().position(|d| *d == r) {
                Known::Wind(j)
            } else {
                return self.error(&format!(
                    "{func}: known value reference {r} (`{}`) is not a continuous state or a Real input",
                    name(r)
                ));
            };
            cols.push(col);
        }
        let truth: State = self.model.truth();
        let (a, b) = match plant::saturated_jacobians(&self.model.params, &truth, &self.model.thrust) {
            Ok(j) => j,
            Err(e) => return self.error(&format!("{func}: no derivative here: {e}")),
        };
        let fmax = self.model.params.max_thrust;
        // ∂ẋ/∂known for each known: exact without the air (the wind then acts on nothing: its
        // columns are zero); with drag on, by central differences of the same derivative function
        // fmi2GetDerivatives evaluates.
        let mut columns: Vec<[f64; N_STATES]> = Vec::with_capacity(cols.len());
        for col in &cols {
            let c = match (self.model.params.has_drag(), self.model.plant.as_ref(), *col) {
                (true, Some(p), known) => {
                    match numeric_column(p, &self.model.thrust, self.model.wind_input, known) {
                        Ok(c) => c,
                        Err(e) => return self.error(&format!("{func}: no derivative here: {e}")),
                    }
                }
                (_, _, Known::State(j)) => std::array::from_fn(|i| a[(i, j)]),
                (_, _, Known::Input(j)) => std::array::from_fn(|i| b[(i, j)]),
                (_, _, Known::Wind(_)) => [0.0; N_STATES],
            };
            columns.push(c);
        }
        let entry = |row: Unknown, (col, column): (Known, &[f64; N_STATES])| -> f64 {
            let delta = |i: usize, j: usize| if i == j { 1.0 } else { 0.0 };
            match (row, col) {
                (Unknown::Derivative(i), _) => column[i],
                (Unknown::State(i), Known::State(j)) => delta(i, j),
                (Unknown::Altitude, Known::State(j)) => -delta(plant::state::Z, j),
                (Unknown::Applied(i), Known::Input(j)) => {
                    let f = self.model.thrust[i];
                    if f > 0.0 && f < fmax { delta(i, j) } else { 0.0 }
                }
                (Unknown::State(_) | Unknown::Altitude, Known::Input(_) | Known::Wind(_))
                | (Unknown::Applied(_), Known::State(_) | Known::Wind(_)) => 0.0,
            }
        };
        for (out, row) in dv_unknown.iter_mut().zip(&rows) {
            *out = cols
                .iter()
                .zip(&columns)
                .zip(dv_known)
                .map(|((col, column), dv)| entry(*row, (*col, column)) * dv)
                .sum();
        }
        Status::Ok
    }
}

/// Which knowns each state derivative depends on: `[i][j]` for state j (j < 12), rotor input
/// j − 12 (j < 16) and wind input j − 16. Read off the exact Jacobians at a generic point (every angle and rate nonzero, distinct
/// inertias, the gyroscopic term on), so an entry is true wherever the dynamics' formula has a term,
/// whatever the parameters: the `ModelStructure/Derivatives` dependencies. The roll derivative also
/// depends on the discrete input `disturbance_enabled`, which [`crate::xml`] adds.
pub fn derivative_structure() -> [[bool; N_STATES + 7]; N_STATES] {
    let params = plant::Params {
        ixx: 0.011,
        iyy: 0.013,
        izz: 0.021,
        gyroscopic: true,
        ..plant::Params::default()
    };
    let mut s = State::hover(0.0, 0.0, 10.0, 0.0);
    let x = [
        1.3, -0.7, -9.0, 0.9, -0.6, 0.45, 0.31, -0.27, 0.83, 0.52, -0.44, 0.66,
    ];
    s.x.copy_from_slice(&x);
    let trim = plant::hover_trim(&params);
    let f = [trim[0] * 1.1, trim[1] * 0.9, trim[2] * 1.05, trim[3] * 0.97];
    let mut out = [[false; N_STATES + 7]; N_STATES];
    // The point is inside the domain by construction; were it not, every entry stays true
    // (depends on everything), which is never wrong.
    match plant::saturated_jacobians(&params, &s, &f) {
        Ok((a, b)) => {
            for (i, row) in out.iter_mut().enumerate() {
                for (j, e) in row.iter_mut().enumerate().take(N_STATES + 4) {
                    *e = if j < N_STATES {
                        a[(i, j)] != 0.0
                    } else {
                        b[(i, j - N_STATES)] != 0.0
                    };
                }
            }
        }
        Err(_) => return [[true; N_STATES + 7]; N_STATES],
    }
    // What the air adds (frame and rotor drag, through the air-relative velocity, and so the wind
    // inputs): read off central differences with every drag coefficient on and a wind blowing,
    // where a term that is there changes the derivative and one that is not leaves it to the bit.
    let air = plant::Params {
        drag_x: 0.1,
        drag_y: 0.12,
        drag_z: 0.15,
        rotor_drag: 0.01,
        rotor_inflow: 0.02,
        ..params
    };
    let wind = [2.0, -1.5, 0.7];
    let knowns = (0..N_STATES)
        .map(Known::State)
        .chain((0..4).map(Known::Input))
        .chain((0..3).map(Known::Wind));
    match plant::Plant::new(air, s, 1) {
        Ok(p) => {
            for (j, known) in knowns.enumerate() {
                match numeric_column(&p, &f, wind, known) {
                    Ok(c) => {
                        for (i, row) in out.iter_mut().enumerate() {
                            row[j] |= c[i] != 0.0;
                        }
                    }
                    Err(_) => return [[true; N_STATES + 7]; N_STATES],
                }
            }
        }
        Err(_) => return [[true; N_STATES + 7]; N_STATES],
    }
    out
}

/// The value references of the wind inputs (north, east, down).
pub fn wind_refs() -> [u32; 3] {
    wind_inputs()
}

/// The value references of the rotor inputs F1 … F4.
pub fn input_refs() -> [u32; 4] {
    inputs()
}

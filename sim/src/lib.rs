//! # sim: the in-process closed loop
//!
//! Job: step plant + estimator slot + controller + scenario reference at the scenario's period, with
//! no allocation per step, and hand each step's [`Sample`] to the caller. The CLI records samples to
//! CSV, figures and metrics; the tuner runs thousands of episodes and keeps only what its objective
//! needs; the zenoh bridge runs the same components across processes and must match this loop bit
//! for bit.
//!
//! One step k (t_k = k·h): y_k = plant.measure(); x̂_k = estimator(y_k); r_k = reference(t_k);
//! u_k = controller(r_k, x̂_k) (or hover trim when the scenario has no controller);
//! plant.step(u_k, h).
//!
//! May depend on: the algorithm crates and `scenario`. No I/O, no zenoh, no FFI.
#![forbid(unsafe_code)]

pub mod axis;
pub mod report;
pub mod stability;

use controller::{Command, Controller, Gains, Setpoint};
use estimator::PassThrough;
use plant::{Measurement, Plant, PlantError, State, hover_trim};
use scenario::{Control, Scenario};

/// Why an episode could not start.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The plant refused the scenario's parameters or initial state.
    #[error("scenario `{scenario}`: {source}")]
    Plant {
        /// Scenario name.
        scenario: String,
        /// The plant's error.
        source: PlantError,
    },
}

/// Everything about one step, at t_k before the plant advances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Step index k.
    pub k: u64,
    /// t_k, s.
    pub t: f64,
    /// r_k.
    pub setpoint: Setpoint,
    /// The true state at t_k.
    pub truth: State,
    /// y_k.
    pub measurement: Measurement,
    /// x̂_k.
    pub estimate: State,
    /// The controller's output, when a controller flies.
    pub command: Option<Command>,
    /// The rotor thrusts commanded (before the plant's own saturation), N.
    pub thrust: [f64; 4],
    /// The roll disturbance acting over the previous period, rad/s².
    pub disturbance: f64,
}

/// How an episode ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Every step ran.
    Completed,
    /// The plant refused a step (e.g. the Euler singularity of a tumbling vehicle); what ran before is
    /// kept.
    Stopped {
        /// Time of the refused step, s.
        t: f64,
        /// The plant's reason.
        reason: PlantError,
    },
}

/// One closed-loop run of a scenario.
pub struct Episode {
    plant: Plant,
    estimator: PassThrough,
    controller: Option<Controller>,
    scenario: Scenario,
    trim: [f64; 4],
    k: u64,
}

impl Episode {
    /// An episode of `scenario` flown with `gains`, every random draw from `seed`.
    pub fn new(scenario: &Scenario, gains: &Gains, seed: u64) -> Result<Self, SimError> {
        let params = scenario.plant_params();
        let initial = scenario.initial_state();
        let plant = Plant::new(params.clone(), initial, seed).map_err(|source| SimError::Plant {
            scenario: scenario.name.clone(),
            source,
        })?;
        let controller = match scenario.control {
            Control::None => None,
            Control::Pida => Some(Controller::new(gains, &params)),
        };
        Ok(Self {
            trim: hover_trim(&params),
            estimator: PassThrough::new(initial),
            controller,
            plant,
            scenario: scenario.clone(),
            k: 0,
        })
    }

    /// The plant (true state, parameters).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Samples, decides and advances one period. Returns the sample of step k and whether the plant
    /// took the step (on error nothing advanced).
    pub fn step(&mut self) -> (Sample, Result<(), PlantError>) {
        let sample = self.sample();
        let result = self.plant.step(sample.thrust, self.scenario.period);
        if result.is_ok() {
            self.k += 1;
        }
        (sample, result)
    }

    /// Measures, estimates and decides at the current step without advancing the plant.
    fn sample(&mut self) -> Sample {
        let t = self.k as f64 * self.scenario.period;
        let truth = *self.plant.state();
        let disturbance = self.plant.roll_disturbance();
        let measurement = self.plant.measure();
        let estimate = self.estimator.update(&measurement);
        let setpoint = self.scenario.reference.setpoint(t, &self.scenario.initial);
        let command = self
            .controller
            .as_mut()
            .map(|c| c.step(&setpoint, &estimate, self.scenario.period));
        let thrust = command.map_or(self.trim, |c| c.thrust);
        Sample {
            k: self.k,
            t,
            setpoint,
            truth,
            measurement,
            estimate,
            command,
            thrust,
            disturbance,
        }
    }

    /// Runs the scenario to its end, handing every sample to `on_sample`: steps 0..N−1 and a final
    /// sample at t_N (measured and decided, not applied), so the record ends at the final state.
    pub fn run(&mut self, mut on_sample: impl FnMut(&Sample)) -> Outcome {
        let n = self.scenario.steps();
        while self.k < n {
            let (s, result) = self.step();
            on_sample(&s);
            if let Err(reason) = result {
                return Outcome::Stopped { t: s.t, reason };
            }
        }
        let last = self.sample();
        on_sample(&last);
        Outcome::Completed
    }
}

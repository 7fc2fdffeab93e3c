//! # sim: the in-process closed loop
//!
//! Job: step plant + estimator slot + controller + scenario reference at the scenario's period, with
//! no allocation per step after warm-up (every estimator and controller; `tests/alloc.rs` counts),
//! and hand each step's [`Sample`] to the caller. The CLI records samples to CSV, figures and
//! metrics; the tuner runs thousands of episodes and keeps only what its objective needs; the zenoh
//! bridge runs the same components across processes and must match this loop bit for bit.
//!
//! One step k (t_k = k·h): y_k = plant.measure(); x̂_k = estimator(y_k); r_k = reference(t_k);
//! u_k = controller(r_k, x̂_k) (or hover trim when the scenario has no controller);
//! plant.step(u_k, h).
//!
//! May depend on: the algorithm crates and `scenario`. No I/O, no zenoh, no FFI.
#![forbid(unsafe_code)]

pub mod axis;
pub mod consistency;
pub mod estimation;
pub mod lineup;
pub mod report;
pub mod stability;
pub mod tuning;
pub mod verdict;

// The component traits, the slots and the record types live in their own crate so that the zenoh
// bridge can use them without this one; re-exported so every `sim::X` keeps working.
pub use component::{
    CommandRecord, ControllerComponent, ControllerSlot, Decision, EstimatorComponent, EstimatorKind,
    EstimatorSlot, GF_ACCEL_NOISE, Health, LOOP_PARTICLES, Outcome, ParameterEstimate, RestoreError, Sample,
    Schedule, UnknownEstimator,
};
use controller::{ControllerGains, PidaGains};
use plant::{Plant, PlantError};
use scenario::Scenario;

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

/// What the estimator last answered and the controller last decided, held for a Jacobi schedule.
#[derive(Debug, Clone, Copy)]
struct Held {
    estimate: plant::State,
    parameters: Option<ParameterEstimate>,
    sigma: Option<[f64; 12]>,
    health: Option<Health>,
    decision: Decision,
}

/// One closed-loop run of a scenario, in process: the native plant and the two components called
/// directly.
pub struct Episode<E = EstimatorSlot, C = ControllerSlot> {
    plant: Plant,
    estimator: E,
    controller: C,
    scenario: Scenario,
    k: u64,
    /// Some under [`Schedule::Jacobi`].
    held: Option<Held>,
    /// The period in whole nanoseconds, under [`Schedule::Jacobi`].
    clock_ns: Option<u64>,
}

impl Episode {
    /// An episode of `scenario` flown with `gains`, every random draw from `seed`, the controller
    /// seeing raw measurements.
    pub fn new(scenario: &Scenario, gains: &PidaGains, seed: u64) -> Result<Self, SimError> {
        Self::with_estimator(scenario, gains, seed, EstimatorKind::None)
    }

    /// As [`Episode::new`] with `kind` in the estimator slot. The estimator's own draws come from a
    /// stream derived from `seed`, so they never disturb the plant's.
    pub fn with_estimator(
        scenario: &Scenario,
        gains: &PidaGains,
        seed: u64,
        kind: EstimatorKind,
    ) -> Result<Self, SimError> {
        Self::flying(scenario, &ControllerGains::Pida(gains.clone()), seed, kind)
    }

    /// An episode of `scenario` flown by any controller of the line-up, with `kind` in the
    /// estimator slot.
    pub fn flying(
        scenario: &Scenario,
        gains: &ControllerGains,
        seed: u64,
        kind: EstimatorKind,
    ) -> Result<Self, SimError> {
        Self::with_components(
            scenario,
            seed,
            EstimatorSlot::new(scenario, seed, kind),
            ControllerSlot::new(scenario, gains, kind).with_planned_swaps(scenario),
        )
    }

    /// Mean wall time per estimator update, s (0 before the first).
    pub fn estimator_seconds_per_update(&self) -> f64 {
        self.estimator.seconds_per_update()
    }
}

impl<E: EstimatorComponent, C: ControllerComponent> Episode<E, C> {
    /// An episode of `scenario` on the native plant seeded with `seed`, with any components.
    pub fn with_components(
        scenario: &Scenario,
        seed: u64,
        estimator: E,
        controller: C,
    ) -> Result<Self, SimError> {
        let plant = Plant::new(scenario.plant_params(), scenario.initial_state(), seed)
            .and_then(|p| p.with_wind(scenario.wind.clone(), seed))
            .map_err(|source| SimError::Plant {
                scenario: scenario.name.clone(),
                source,
            })?;
        Ok(Self {
            plant,
            estimator,
            controller,
            scenario: scenario.clone(),
            k: 0,
            held: None,
            clock_ns: None,
        })
    }

    /// The same episode under `schedule` (before its first step).
    pub fn with_schedule(mut self, schedule: Schedule) -> Self {
        self.clock_ns = match schedule {
            Schedule::Sequential => None,
            // A period of whole nanoseconds (every scenario's: validated to be finite and > 0).
            Schedule::Jacobi => Some((self.scenario.period * 1e9).round().max(1.0) as u64),
        };
        self.held = match schedule {
            Schedule::Sequential => None,
            Schedule::Jacobi => Some(Held {
                estimate: self.scenario.believed_initial_state(),
                parameters: None,
                sigma: None,
                health: None,
                decision: Decision {
                    thrust: plant::hover_trim(&self.scenario.model_params()),
                    command: None,
                },
            }),
        };
        self
    }

    /// The estimator in the slot.
    pub fn estimator(&self) -> &E {
        &self.estimator
    }

    /// The plant (true state, parameters).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Samples, decides and advances one period. Returns the sample of step k and whether the plant
    /// took the step (on error nothing advanced).
    pub fn step(&mut self) -> (Sample, Result<(), PlantError>) {
        let sample = self.sample();
        let result = self.advance(&sample);
        (sample, result)
    }

    /// The plant takes the sample's thrust over one period.
    fn advance(&mut self, sample: &Sample) -> Result<(), PlantError> {
        let h = match self.clock_ns {
            None => self.scenario.period,
            Some(ns) => {
                let at = |k: u64| (k * ns) as f64 / 1e9;
                at(self.k + 1) - at(self.k)
            }
        };
        let result = self.plant.step(sample.thrust, h);
        if result.is_ok() {
            self.k += 1;
        }
        result
    }

    /// A component's failure at the step just decided (the estimator's first).
    fn fault(&self) -> Option<String> {
        self.estimator
            .fault()
            .map(|w| format!("the estimator failed at step {}: {w}", self.k))
            .or_else(|| {
                self.controller
                    .fault()
                    .map(|w| format!("the controller failed at step {}: {w}", self.k))
            })
    }

    /// Measures, estimates and decides at the current step without advancing the plant.
    fn sample(&mut self) -> Sample {
        if let Some(held) = self.held {
            return self.sample_jacobi(held);
        }
        let t = self.k as f64 * self.scenario.period;
        let truth = *self.plant.state();
        let disturbance = self.plant.roll_disturbance();
        let measurement = self.plant.measure();
        let estimate = self
            .estimator
            .estimate(self.k, &measurement, &self.plant.applied_thrust());
        let parameters = self.estimator.parameters();
        let (sigma, health) = (self.estimator.sigma(), self.estimator.health());
        if let Some(p) = &parameters {
            self.controller.adapt(p);
        }
        let setpoint = self.scenario.reference.setpoint(t, &self.scenario.initial);
        let decision = self.controller.control(self.k, t, &setpoint, &estimate);
        Sample {
            k: self.k,
            t,
            setpoint,
            truth,
            measurement,
            estimate,
            parameters,
            sigma,
            health,
            command: decision.command,
            thrust: decision.thrust,
            disturbance,
        }
    }

    /// A step under [`Schedule::Jacobi`]: both components answer the others' outputs at t_k (the
    /// estimator y_k, the controller r_k and the x̂ held from the last step), the plant flies the
    /// decision held from the last step; the sample records what acted (that x̂, that u).
    fn sample_jacobi(&mut self, held: Held) -> Sample {
        let t = self.k as f64 * self.scenario.period;
        let truth = *self.plant.state();
        let disturbance = self.plant.roll_disturbance();
        let measurement = self.plant.measure();
        let fresh = self
            .estimator
            .estimate(self.k, &measurement, &self.plant.applied_thrust());
        if let Some(p) = &held.parameters {
            self.controller.adapt(p);
        }
        let setpoint = self.scenario.reference.setpoint(t, &self.scenario.initial);
        let decision = self.controller.control(self.k, t, &setpoint, &held.estimate);
        self.held = Some(Held {
            estimate: fresh,
            parameters: self.estimator.parameters(),
            sigma: self.estimator.sigma(),
            health: self.estimator.health(),
            decision,
        });
        Sample {
            k: self.k,
            t,
            setpoint,
            truth,
            measurement,
            estimate: held.estimate,
            parameters: held.parameters,
            sigma: held.sigma,
            health: held.health,
            command: held.decision.command,
            thrust: held.decision.thrust,
            disturbance,
        }
    }

    /// Runs the scenario to its end, handing every sample to `on_sample`: steps 0..N−1 and a final
    /// sample at t_N (measured and decided, not applied), so the record ends at the final state.
    pub fn run(&mut self, on_sample: impl FnMut(&Sample)) -> Outcome {
        let never = std::sync::atomic::AtomicBool::new(false);
        match self.run_unless(&never, on_sample) {
            Some(outcome) => outcome,
            None => unreachable!("a flag nobody sets never stops the run"),
        }
    }

    /// As [`Episode::run`], but looks at `stop` before every step (one relaxed load: nothing next to
    /// a step) and returns `None` when it was set: the samples handed over so far are all there is.
    pub fn run_unless(
        &mut self,
        stop: &std::sync::atomic::AtomicBool,
        mut on_sample: impl FnMut(&Sample),
    ) -> Option<Outcome> {
        use std::sync::atomic::Ordering;
        let n = self.scenario.steps();
        while self.k < n {
            if stop.load(Ordering::Relaxed) {
                return None;
            }
            let sample = self.sample();
            // A component that failed producing its answer ends the run before the plant takes
            // it; the sample is not handed on (its x̂ or u is no answer).
            if let Some(why) = self.fault() {
                return Some(Outcome::Aborted(why));
            }
            let result = self.advance(&sample);
            let s = sample;
            on_sample(&s);
            if let Err(reason) = result {
                return Some(Outcome::Stopped {
                    t: s.t,
                    reason: reason.to_string(),
                });
            }
        }
        if stop.load(Ordering::Relaxed) {
            return None;
        }
        let last = self.sample();
        if let Some(why) = self.fault() {
            return Some(Outcome::Aborted(why));
        }
        on_sample(&last);
        Some(Outcome::Completed)
    }
}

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
pub mod tuning;

use controller::{Command, Controller, Gains, Setpoint};
use estimator::quad::{AltitudeModel, MEAS_DIM, QuadModel, to_state, to_vector};
use estimator::{Estimator, Genetic, GfConfig, Kalman, Meas, Particle, PassThrough};
use plant::{Measurement, Plant, PlantError, State, hover_trim};
use scenario::{Control, Scenario};

/// Which estimator fills the slot between the sensors and the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EstimatorKind {
    /// Raw measurements (last value held on dropout).
    #[default]
    None,
    /// Linear Kalman filter on altitude and vertical speed; raw measurements elsewhere.
    Kf,
    /// Extended Kalman filter on the full 12-state model.
    Ekf,
    /// Bootstrap particle filter on the full model.
    Pf,
    /// The paper's Genetic Filter on the full model.
    Gf,
}

impl EstimatorKind {
    /// All of them, in table order.
    pub const ALL: [EstimatorKind; 5] = [Self::None, Self::Kf, Self::Ekf, Self::Pf, Self::Gf];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Kf => "kf",
            Self::Ekf => "ekf",
            Self::Pf => "pf",
            Self::Gf => "gf",
        }
    }
}

impl std::str::FromStr for EstimatorKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("unknown estimator `{s}`: one of none, kf, ekf, pf, gf"))
    }
}

/// Particles of the PF in the loop: as many model propagations per step as the GF's default
/// population, so the two compare at equal model evaluations.
pub const LOOP_PARTICLES: usize = 40;

/// Standard deviation of the filters' initial estimate: position, velocity, attitude, rates.
const INITIAL_STD: [f64; 12] = [
    0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.005, 0.005, 0.005, 0.01, 0.01, 0.01,
];

enum Slot {
    None(PassThrough),
    Altitude {
        kf: Box<Kalman<AltitudeModel>>,
        raw: PassThrough,
    },
    Full(Box<dyn Estimator>),
}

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
    estimator: Slot,
    z: [f64; MEAS_DIM],
    present: [bool; MEAS_DIM],
    estimator_time: std::time::Duration,
    estimator_updates: u64,
    controller: Option<Controller>,
    scenario: Scenario,
    trim: [f64; 4],
    k: u64,
}

impl Episode {
    /// An episode of `scenario` flown with `gains`, every random draw from `seed`, the controller
    /// seeing raw measurements.
    pub fn new(scenario: &Scenario, gains: &Gains, seed: u64) -> Result<Self, SimError> {
        Self::with_estimator(scenario, gains, seed, EstimatorKind::None)
    }

    /// As [`Episode::new`] with `kind` in the estimator slot. The estimator's own draws come from a
    /// stream derived from `seed`, so they never disturb the plant's.
    pub fn with_estimator(
        scenario: &Scenario,
        gains: &Gains,
        seed: u64,
        kind: EstimatorKind,
    ) -> Result<Self, SimError> {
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
        let est_seed = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0xE57);
        let x0 = initial.x.as_slice();
        let model = QuadModel::new(&params, scenario.period);
        let estimator = match kind {
            EstimatorKind::None => Slot::None(PassThrough::new(initial)),
            EstimatorKind::Kf => Slot::Altitude {
                kf: Box::new(Kalman::new(
                    AltitudeModel::new(&params, scenario.period),
                    "kf",
                    &[initial.altitude(), 0.0],
                    &[0.05, 0.05],
                )),
                raw: PassThrough::new(initial),
            },
            EstimatorKind::Ekf => Slot::Full(Box::new(Kalman::new(model, "ekf", x0, &INITIAL_STD))),
            EstimatorKind::Pf => Slot::Full(Box::new(Particle::new(
                model,
                LOOP_PARTICLES,
                x0,
                &INITIAL_STD,
                est_seed,
            ))),
            EstimatorKind::Gf => Slot::Full(Box::new(Genetic::new(
                model,
                GfConfig::default(),
                x0,
                &INITIAL_STD,
                est_seed,
            ))),
        };
        Ok(Self {
            trim: hover_trim(&params),
            estimator,
            z: [0.0; MEAS_DIM],
            present: [false; MEAS_DIM],
            estimator_time: std::time::Duration::ZERO,
            estimator_updates: 0,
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
        let estimate = self.estimate(&measurement);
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

    /// Mean wall time per estimator update, s (0 before the first).
    pub fn estimator_seconds_per_update(&self) -> f64 {
        if self.estimator_updates == 0 {
            0.0
        } else {
            self.estimator_time.as_secs_f64() / self.estimator_updates as f64
        }
    }

    /// x̂_k: predict with the thrust the plant applied over the last period, then update with y_k.
    fn estimate(&mut self, m: &Measurement) -> State {
        let started = std::time::Instant::now();
        let u = self.plant.applied_thrust();
        let first = self.k == 0;
        let x = match &mut self.estimator {
            Slot::None(p) => p.update(m),
            Slot::Altitude { kf, raw } => {
                let mut s = raw.update(m);
                if !first {
                    // Vertical acceleration from the applied thrust and the measured attitude.
                    let p = self.plant.params();
                    let (phi, theta) = (s.x[plant::state::PHI], s.x[plant::state::THETA]);
                    let a = u.iter().sum::<f64>() * phi.cos() * theta.cos() / p.mass - p.gravity;
                    kf.predict(&[a]);
                }
                let present = [m.altitude.is_some()];
                let z = [m.altitude.unwrap_or(0.0)];
                kf.update(Some(Meas {
                    z: &z,
                    present: &present,
                }));
                let e = kf.estimate();
                s.x[plant::state::Z] = -e[0];
                // Level-flight reading of the vertical speed: w ≈ −ḣ.
                s.x[plant::state::W] = -e[1];
                s
            }
            Slot::Full(f) => {
                if !first {
                    f.predict(&u);
                }
                to_vector(m, &mut self.z, &mut self.present);
                f.update(Some(Meas {
                    z: &self.z,
                    present: &self.present,
                }));
                to_state(f.estimate())
            }
        };
        self.estimator_time += started.elapsed();
        self.estimator_updates += 1;
        x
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

//! The two components between the sensors and the rotors, behind the traits both transports use.
//!
//! Why traits: the in-process episode (crate `sim`) and the zenoh peer runtime (crate `bridge`) must run
//! the very same code for a run to be bit-identical across transports. Each trait method sees exactly
//! what travels in one protocol message, nothing else (no plant handle, no wall clock), so anything
//! that implements it can be served as a peer, and a peer written in another language only needs what
//! the message carries.

use controller::{ControllerGains, FlightController, Setpoint};
use estimator::parameters::{ParameterConfig, ParameterIndividuals};
use estimator::quad::{AltitudeModel, MEAS_DIM, QuadModel, to_state};
use estimator::{
    DelayedEkf, EkfConfig, Estimator, GeneticConfig, GeneticFilter, Health, Kalman, Meas, Particle,
    PassThrough,
};
use plant::{Measurement, Params, State, hover_trim};
use scenario::{Control, Scenario};

use crate::horizon::Horizon;
use crate::{CommandRecord, EstimatorKind};
use estimator::snapshot::{Reader, Writer};

/// The longest part of a snapshot accepted (a GF's is about 9 KB): a declared length is checked
/// before it is read, and parts are borrowed from the input, never copied.
const MAX_PART: usize = 16 << 20;

/// The estimator's side of step k: y_k and the thrust the plant applied over the previous period
/// (what the plant reports, after its own saturation) in, x̂_k out.
pub trait EstimatorComponent: Send {
    /// x̂_k. Called once per step, k = 0, 1, 2, … in order.
    fn estimate(&mut self, k: u64, measurement: &Measurement, applied_thrust: &[f64; 4]) -> State;
    /// The parameters estimated with the last x̂, if this estimator estimates any (they travel
    /// with x̂ in the protocol's optional `parameters` field).
    fn parameters(&self) -> Option<ParameterEstimate> {
        None
    }
    /// The standard deviation of each state of the last x̂ (x … r, in the state's unit), when this
    /// estimator states its uncertainty (they travel with x̂ in the protocol's optional `sigma`).
    fn sigma(&self) -> Option<[f64; 12]> {
        None
    }
    /// Whether the last x̂ is to be trusted, when this estimator watches its innovations.
    fn health(&self) -> Option<Health> {
        None
    }
    /// Why the last x̂ must not be used, when the component itself failed producing it (an FMU
    /// that returned fmi2Error, a NaN output): the loop and the peer runtime end the run with this
    /// sentence instead of flying on the answer. A step always has an answer (the trait has no
    /// `Result`, so the transports stay alike); this is how a component says it is not one.
    fn fault(&self) -> Option<String> {
        None
    }
    /// The whole memory as bytes (a checkpoint a replacement restores to continue bit for bit), or
    /// `None` when this component cannot snapshot itself (the default).
    fn snapshot(&self) -> Option<Vec<u8>> {
        None
    }
    /// Restores [`Self::snapshot`] of a component built from the same setup.
    fn restore(&mut self, _bytes: &[u8]) -> Result<(), RestoreError> {
        Err(RestoreError::Unsupported)
    }
}

/// The controller's side of step k: r_k and x̂_k in, the rotor thrust commands out.
pub trait ControllerComponent: Send {
    /// u_k. Called once per step, k = 0, 1, 2, … in order, with t_k = k·h.
    fn control(&mut self, k: u64, t: f64, setpoint: &Setpoint, estimate: &State) -> Decision;
    /// Takes the parameters the estimator estimated with x̂_k, before [`Self::control`] of the same
    /// step; a controller that has no use for them ignores them.
    fn adapt(&mut self, _parameters: &ParameterEstimate) {}
    /// As [`EstimatorComponent::fault`], for the last u.
    fn fault(&self) -> Option<String> {
        None
    }
    /// As [`EstimatorComponent::snapshot`].
    fn snapshot(&self) -> Option<Vec<u8>> {
        None
    }
    /// As [`EstimatorComponent::restore`].
    fn restore(&mut self, _bytes: &[u8]) -> Result<(), RestoreError> {
        Err(RestoreError::Unsupported)
    }
}

/// Why a component's snapshot could not be restored.
#[derive(Debug, thiserror::Error)]
pub enum RestoreError {
    /// This component takes no snapshots.
    #[error("this component does not restore snapshots")]
    Unsupported,
    /// Not a snapshot of this component, or of this component built differently.
    #[error("not a snapshot of this component: {0}")]
    Mismatch(String),
    /// The estimator refused it.
    #[error("the estimator refused the snapshot")]
    Estimator(#[source] estimator::SnapshotError),
    /// The controller refused it.
    #[error("the controller refused the snapshot")]
    Controller(#[source] controller::RestoreError),
}

impl From<estimator::SnapshotError> for RestoreError {
    fn from(e: estimator::SnapshotError) -> Self {
        Self::Estimator(e)
    }
}

/// Plant parameters an estimator estimates with the states.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ParameterEstimate {
    /// Mass, kg (what the thrust carries: a payload or a thrust-coefficient error shows here).
    pub mass: f64,
    /// Roll angular acceleration bias, rad/s² (a constant roll torque over Ixx).
    pub roll_bias: f64,
}

/// What a controller decided at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// Rotor thrust commands F1..F4, N (the plant saturates them).
    pub thrust: [f64; 4],
    /// What the law reports for the record, when the controller reports it.
    pub command: Option<CommandRecord>,
}

/// One update in this many is timed for [`EstimatorSlot::seconds_per_update`].
const TIMED_EVERY: u64 = 16;

/// Particles of the PF in the loop: as many model propagations per step as the GF's symmetric
/// points and a few more, about the GF's cost (22 µs an update against 15–20). The PF is the
/// line-up's baseline, not a filter to fly on: measured on the step (pida-tuned, seed 1), its
/// velocity σ are far too small at any count we can afford (diagonal NEES 5.7e3 with 40 particles,
/// 794 with 400 at 220 µs, 285 with 2,000 at 1.1 ms), and with no mass state it loses the vehicle
/// from about 1 % mass error, which its health flag then says.
pub const LOOP_PARTICLES: usize = 40;

/// White acceleration of the GF's model on the body velocities, m/s² per √Hz: the EKF's. Seeded at
/// the linearised mode, the GF adds no search error where h is linear (the quadcopter's), so it
/// needs no margin of its own. Measured (seed 1, pida-tuned): step NEES 8.8, velocity 2.0e-3 m/s;
/// spiral 8.2, 4.1e-4 (the EKF 8.7 / 2.0e-3 and 8.5 / 6.2e-4); with 1e-3 (the margin issue 28's
/// GF needed for its search noise) the spiral's velocity error was 8.5e-4.
pub const GF_ACCEL_NOISE: f64 = 2e-4;
/// The same for `gf-params`' state GF, whose model takes a mass still being estimated: its white
/// acceleration also covers what the mass estimate's error leaves unexplained (its belief wanders
/// by 0.5 %, 0.05 m/s² of unmodelled acceleration). Measured (seed 1, pida-tuned, the GF seeded at
/// the linearised mode): with 3e-3 its NEES was 33 on the correct step and 30 on the payload,
/// altitude 1.2e-3 m; with 1e-2, 9.6 and 9.4, altitude 6.0e-4 / 5.9e-4 m.
pub const GF_PARAMS_ACCEL_NOISE: f64 = 1e-2;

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
    /// The delayed-horizon EKF with its parameter states, and whether it reports them.
    Ekf(Box<DelayedEkf>, bool),
    /// The GF with its parameter individuals (mass, roll bias), which feed its model.
    GfParams {
        gf: Box<GeneticFilter<QuadModel>>,
        parameters: Box<ParameterIndividuals>,
    },
}

/// Our estimators (pass-through, KF, EKF, PF, GF) as one [`EstimatorComponent`].
pub struct EstimatorSlot {
    slot: Slot,
    kind: EstimatorKind,
    params: Params,
    z: [f64; MEAS_DIM],
    present: [bool; MEAS_DIM],
    /// Where a filter that knows no latency fuses (the full-state filters but the delayed EKF).
    horizon: Horizon,
    /// Wall time of the timed updates (every [`TIMED_EVERY`]-th) and how many were timed.
    time: std::time::Duration,
    updates: u64,
}

impl EstimatorSlot {
    /// `kind` for `scenario`. Its random draws come from a stream derived from `seed`, so they never
    /// disturb the plant's.
    pub fn new(scenario: &Scenario, seed: u64, kind: EstimatorKind) -> Self {
        // What the estimator believes: the scenario's model of the airframe (its plant unless the
        // scenario says otherwise), not the plant's true parameters.
        let params = scenario.model_params();
        // And the start it believes: the scenario's `[model.initial]` when it differs from the truth.
        let initial = scenario.believed_initial_state();
        let est_seed = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0xE57);
        let x0 = initial.x.as_slice();
        let model = QuadModel::new(&params, scenario.period);
        let slot = match kind {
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
            EstimatorKind::EkfClassic => Slot::Full(Box::new(Kalman::new(model, "ekf", x0, &INITIAL_STD))),
            EstimatorKind::Ekf | EstimatorKind::EkfParams => Slot::Ekf(
                Box::new(DelayedEkf::new(
                    &params,
                    scenario.period,
                    x0,
                    &INITIAL_STD,
                    // Both estimate the mass and the roll bias (the model is only as good as they are:
                    // without them a 0.5 % mass error left a 3.5 mm altitude bias inside the sensor's
                    // noise); only `ekf-params` hands them to the controller.
                    EkfConfig {
                        parameters: true,
                        ..EkfConfig::default()
                    },
                )),
                kind == EstimatorKind::EkfParams,
            ),
            EstimatorKind::Pf => Slot::Full(Box::new(
                Particle::new(model, LOOP_PARTICLES, x0, &INITIAL_STD, est_seed).watching(scenario.period),
            )),
            EstimatorKind::Gf => Slot::Full(Box::new(GeneticFilter::new(
                model.with_consistent_noise(GF_ACCEL_NOISE),
                GeneticConfig::default(),
                x0,
                &INITIAL_STD,
                scenario.period,
                est_seed,
            ))),
            EstimatorKind::GfParams => Slot::GfParams {
                gf: Box::new(GeneticFilter::new(
                    model.clone().with_consistent_noise(GF_PARAMS_ACCEL_NOISE),
                    GeneticConfig::default(),
                    x0,
                    &INITIAL_STD,
                    scenario.period,
                    est_seed,
                )),
                parameters: Box::new(ParameterIndividuals::new(
                    model,
                    ParameterConfig::default(),
                    est_seed ^ 0x5041_5241,
                )),
            },
        };
        Self {
            slot,
            kind,
            horizon: Horizon::new(QuadModel::new(&params, scenario.period)),
            params,
            z: [0.0; MEAS_DIM],
            present: [false; MEAS_DIM],
            time: std::time::Duration::ZERO,
            updates: 0,
        }
    }

    /// What a snapshot is tagged with: the slot's estimator, by its command-line name.
    fn tag(&self) -> String {
        format!("estimator slot {}", self.kind.name())
    }

    /// Mean wall time per update, s (0 before the first), from every [`TIMED_EVERY`]-th update.
    /// Wall time is only reported, never used.
    pub fn seconds_per_update(&self) -> f64 {
        if self.updates == 0 {
            0.0
        } else {
            self.time.as_secs_f64() / self.updates as f64
        }
    }
}

impl EstimatorComponent for EstimatorSlot {
    /// Predict with the thrust applied over the last period, then update with y_k.
    fn estimate(&mut self, k: u64, m: &Measurement, u: &[f64; 4]) -> State {
        // Two clock reads per step were 4 % of a step without estimator (perf): a sample of the
        // updates is enough for a mean.
        let started = k.is_multiple_of(TIMED_EVERY).then(std::time::Instant::now);
        let first = k == 0;
        let x = match &mut self.slot {
            Slot::None(p) => p.update(m),
            Slot::Altitude { kf, raw } => {
                let mut s = raw.update(m);
                if !first {
                    // Vertical acceleration from the applied thrust and the measured attitude.
                    let p = &self.params;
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
            Slot::GfParams { gf, parameters } => {
                if self
                    .horizon
                    .step(&mut **gf, k, u, m, &mut self.z, &mut self.present)
                {
                    parameters.push(&self.horizon.before, gf.estimate(), &self.z, &self.present);
                    let [mass, bias] = parameters.estimate();
                    gf.model_mut().set_parameters(mass, bias);
                    self.horizon.model.set_parameters(mass, bias);
                }
                to_state(&self.horizon.now)
            }
            Slot::Full(f) => {
                self.horizon
                    .step(&mut **f, k, u, m, &mut self.z, &mut self.present);
                to_state(&self.horizon.now)
            }
            Slot::Ekf(f, _) => {
                // A refused sample (a stamp in the future or going backwards) is counted by the
                // filter and not fused; the run goes on on the prediction.
                let _ = f.step(k, m, u);
                to_state(&f.estimate())
            }
        };
        if let Some(started) = started {
            self.time += started.elapsed();
            self.updates += 1;
        }
        x
    }

    // The slot's kind as the tag, then each filter's own snapshot, then the measurement buffer.
    fn snapshot(&self) -> Option<Vec<u8>> {
        let mut w = Writer::new(&self.tag());
        match &self.slot {
            Slot::None(p) => w.bytes(&p.snapshot()),
            Slot::Altitude { kf, raw } => {
                w.bytes(&kf.snapshot());
                w.bytes(&raw.snapshot());
            }
            Slot::Full(f) => w.bytes(&f.snapshot()),
            Slot::Ekf(f, _) => w.bytes(&f.snapshot()),
            Slot::GfParams { gf, parameters } => {
                w.bytes(&gf.snapshot());
                w.bytes(&parameters.snapshot());
            }
        }
        w.f64s(&self.z);
        w.bools(&self.present);
        self.horizon.save(&mut w);
        Some(w.finish())
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<(), RestoreError> {
        let mut r = Reader::new(bytes, &self.tag())?;
        match &mut self.slot {
            Slot::None(p) => p.restore(r.bytes(MAX_PART)?)?,
            Slot::Altitude { kf, raw } => {
                kf.restore(r.bytes(MAX_PART)?)?;
                raw.restore(r.bytes(MAX_PART)?)?;
            }
            Slot::Full(f) => f.restore(r.bytes(MAX_PART)?)?,
            Slot::Ekf(f, _) => f.restore(r.bytes(MAX_PART)?)?,
            Slot::GfParams { gf, parameters } => {
                gf.restore(r.bytes(MAX_PART)?)?;
                parameters.restore(r.bytes(MAX_PART)?)?;
            }
        }
        r.f64s("measurement buffer", &mut self.z)?;
        r.bools("measurement flags", &mut self.present)?;
        self.horizon.load(&mut r)?;
        Ok(r.finish()?)
    }

    fn parameters(&self) -> Option<ParameterEstimate> {
        match &self.slot {
            Slot::GfParams { parameters, .. } => {
                let [mass, roll_bias] = parameters.estimate();
                Some(ParameterEstimate { mass, roll_bias })
            }
            Slot::Ekf(f, true) => f
                .parameters()
                .map(|([mass, roll_bias], _)| ParameterEstimate { mass, roll_bias }),
            _ => None,
        }
    }

    fn sigma(&self) -> Option<[f64; 12]> {
        match &self.slot {
            Slot::None(_) | Slot::Altitude { .. } => None,
            Slot::Ekf(f, _) => Some(f.sigma()),
            Slot::Full(_) | Slot::GfParams { .. } => Some(self.horizon.sigma),
        }
    }

    fn health(&self) -> Option<Health> {
        match &self.slot {
            Slot::None(_) | Slot::Altitude { .. } => None,
            Slot::Ekf(f, _) => Some(f.health()),
            Slot::Full(f) => f.health(),
            Slot::GfParams { gf, .. } => gf.health(),
        }
    }
}

/// Our controllers (any of the line-up), or the hover trim when the scenario flies open loop, as
/// one [`ControllerComponent`].
pub struct ControllerSlot {
    law: Option<FlightController>,
    trim: [f64; 4],
    period: f64,
    /// The parameters last taken ([`ControllerComponent::adapt`]): part of a snapshot, since the
    /// law keeps them (the hover feed-forward's mass, the roll bias).
    adapted: Option<ParameterEstimate>,
    /// Planned swaps not made yet (time, controller), earliest first; see [`Self::with_planned_swaps`].
    swaps: Vec<(f64, controller::ControllerKind)>,
    /// What a swapped-in law is built with.
    params: Params,
    estimates_velocity: bool,
}

impl ControllerSlot {
    /// The scenario's controller flown with `gains`, beside estimator `estimator` (the cascade and
    /// SE(3) laws take the estimate's velocities only from an estimator that estimates them).
    pub fn new(scenario: &Scenario, gains: &ControllerGains, estimator: EstimatorKind) -> Self {
        // The controller's model of the airframe, which may differ from the plant (a payload).
        let params = scenario.model_params();
        Self {
            law: match scenario.control {
                Control::None => None,
                Control::Pida => Some(FlightController::new(
                    gains,
                    &params,
                    estimator.estimates_velocity(),
                )),
            },
            trim: hover_trim(&params),
            period: scenario.period,
            adapted: None,
            swaps: Vec::new(),
            params,
            estimates_velocity: estimator.estimates_velocity(),
        }
    }

    /// Also makes the scenario's planned swaps (`swap = [...]`): at the first step with t ≥ `at` the
    /// law becomes that controller with its shipped gains, built afresh (the same controller goes
    /// on with its memory). The in-process loop's way; over zenoh the coordinator swaps peers
    /// instead, so a peer's slot never swaps itself.
    pub fn with_planned_swaps(mut self, scenario: &Scenario) -> Self {
        self.swaps = scenario.swap.iter().map(|s| (s.at, s.controller)).collect();
        self
    }

    /// The law flying, if the scenario has one (snapshot, restore, reset).
    pub fn law_mut(&mut self) -> Option<&mut FlightController> {
        self.law.as_mut()
    }
}

impl ControllerComponent for ControllerSlot {
    fn adapt(&mut self, p: &ParameterEstimate) {
        if let Some(law) = self.law.as_mut() {
            law.adapt(p.mass, p.roll_bias);
        }
        self.adapted = Some(*p);
    }

    // The law's memory (its own JSON snapshot, every f64 exact) and the parameters last taken.
    fn snapshot(&self) -> Option<Vec<u8>> {
        let mut w = Writer::new("controller slot");
        w.bytes(
            &self
                .law
                .as_ref()
                .map(FlightController::snapshot_bytes)
                .unwrap_or_default(),
        );
        w.u64(u64::from(self.adapted.is_some()));
        let a = self.adapted.map_or([0.0; 2], |p| [p.mass, p.roll_bias]);
        w.f64s(&a);
        Some(w.finish())
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<(), RestoreError> {
        let mut r = Reader::new(bytes, "controller slot")?;
        let law = r.bytes(MAX_PART)?;
        match (&mut self.law, law.is_empty()) {
            (Some(c), false) => c.restore_bytes(law).map_err(RestoreError::Controller)?,
            (None, true) => {}
            (Some(_), true) => {
                return Err(RestoreError::Mismatch(
                    "a snapshot of the open-loop trim, restored into a control law".into(),
                ));
            }
            (None, false) => {
                return Err(RestoreError::Mismatch(
                    "a snapshot of a control law, restored into the open-loop trim".into(),
                ));
            }
        }
        let has = r.u64()? == 1;
        let mut a = [0.0; 2];
        r.f64s("adapted parameters", &mut a)?;
        r.finish()?;
        self.adapted = None;
        if has {
            self.adapt(&ParameterEstimate {
                mass: a[0],
                roll_bias: a[1],
            });
        }
        Ok(())
    }

    fn control(&mut self, _k: u64, t: f64, setpoint: &Setpoint, estimate: &State) -> Decision {
        if let Some(&(at, kind)) = self.swaps.first()
            && t >= at
        {
            self.swaps.remove(0);
            if self.law.as_ref().is_some_and(|l| l.kind() != kind) {
                self.law = Some(FlightController::new(
                    &ControllerGains::shipped(kind),
                    &self.params,
                    self.estimates_velocity,
                ));
            }
        }
        let command = self.law.as_mut().map(|c| c.step(setpoint, estimate, self.period));
        Decision {
            thrust: command.map_or(self.trim, |c| c.thrust),
            command: command.as_ref().map(CommandRecord::from),
        }
    }
}

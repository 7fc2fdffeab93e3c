//! One slot type for our component or a hosted FMU, so that the loop, the peers and the handover
//! hold either without knowing which.

use super::*;

/// Our estimator or an FMU, in one slot type.
pub enum AnyEstimator {
    /// Ours.
    Native(Box<EstimatorSlot>),
    /// An FMU of ours, called inline.
    Fmu(Box<FmuEstimator>),
    /// An FMU another tool made, on a thread of its own with a time-out ([`crate::fmu_watch`]).
    Watched(Box<crate::fmu_watch::WatchedEstimator<FmuEstimator>>),
}

/// Our controller or an FMU, in one slot type.
pub enum AnyController {
    /// Ours.
    Native(Box<ControllerSlot>),
    /// An FMU of ours, called inline.
    Fmu(Box<FmuController>),
    /// An FMU another tool made, on a thread of its own with a time-out ([`crate::fmu_watch`]).
    Watched(Box<crate::fmu_watch::WatchedController<FmuController>>),
}

impl AnyEstimator {
    /// The slot a run of `scenario` (seed, estimator kind) gets under `fmus`.
    pub fn new(scenario: &Scenario, seed: u64, kind: EstimatorKind, fmus: &ComponentFmus) -> Result<Self> {
        Ok(match &fmus.estimator {
            Some(p) => {
                let e = FmuEstimator::open(p, &fmus.map.estimator, scenario, seed)?;
                match fmus.call_timeout.filter(|_| !e.made_by_us()) {
                    Some(timeout) => {
                        let label = e.label.clone();
                        Self::Watched(Box::new(
                            crate::fmu_watch::WatchedEstimator::new(e, &label, timeout)
                                .context(format!("starting the thread of {label}"))?,
                        ))
                    }
                    None => Self::Fmu(Box::new(e)),
                }
            }
            None => Self::Native(Box::new(EstimatorSlot::new(scenario, seed, kind))),
        })
    }

    /// Mean wall time per update of our estimator, s; None for an FMU.
    pub fn seconds_per_update(&self) -> Option<f64> {
        match self {
            Self::Native(e) => Some(e.seconds_per_update()),
            Self::Fmu(_) | Self::Watched(_) => None,
        }
    }
}

impl AnyController {
    /// The slot a run of `scenario` (gains, beside estimator `kind`) gets under `fmus`; `planned`
    /// makes the scenario's planned swaps (the in-process loop's way), which an FMU cannot.
    pub fn new(
        scenario: &Scenario,
        gains: &controller::ControllerGains,
        kind: EstimatorKind,
        fmus: &ComponentFmus,
        planned: bool,
    ) -> Result<Self> {
        Ok(match &fmus.controller {
            Some(p) => {
                if planned && !scenario.swap.is_empty() {
                    bail!(
                        "scenario {} plans controller swaps, which a controller FMU cannot make: fly it without --controller-fmu",
                        scenario.name
                    );
                }
                let c = FmuController::open(p, &fmus.map.controller, scenario)?;
                match fmus.call_timeout.filter(|_| !c.made_by_us()) {
                    Some(timeout) => {
                        let label = c.label.clone();
                        Self::Watched(Box::new(
                            crate::fmu_watch::WatchedController::new(c, &label, timeout)
                                .context(format!("starting the thread of {label}"))?,
                        ))
                    }
                    None => Self::Fmu(Box::new(c)),
                }
            }
            None => {
                let slot = ControllerSlot::new(scenario, gains, kind);
                Self::Native(Box::new(if planned {
                    slot.with_planned_swaps(scenario)
                } else {
                    slot
                }))
            }
        })
    }
}

impl EstimatorComponent for AnyEstimator {
    fn estimate(&mut self, k: u64, m: &Measurement, u: &[f64; 4]) -> State {
        match self {
            Self::Native(e) => e.estimate(k, m, u),
            Self::Fmu(e) => e.estimate(k, m, u),
            Self::Watched(e) => e.estimate(k, m, u),
        }
    }
    fn parameters(&self) -> Option<ParameterEstimate> {
        match self {
            Self::Native(e) => e.parameters(),
            Self::Fmu(e) => e.parameters(),
            Self::Watched(e) => e.parameters(),
        }
    }
    fn sigma(&self) -> Option<[f64; 12]> {
        match self {
            Self::Native(e) => e.sigma(),
            Self::Fmu(e) => e.sigma(),
            Self::Watched(e) => e.sigma(),
        }
    }
    fn health(&self) -> Option<Health> {
        match self {
            Self::Native(e) => e.health(),
            Self::Fmu(e) => e.health(),
            Self::Watched(e) => e.health(),
        }
    }
    fn fault(&self) -> Option<String> {
        match self {
            Self::Native(e) => e.fault(),
            Self::Fmu(e) => e.fault(),
            Self::Watched(e) => e.fault(),
        }
    }
    fn snapshot(&self) -> Option<Vec<u8>> {
        match self {
            Self::Native(e) => e.snapshot(),
            Self::Fmu(e) => e.snapshot(),
            Self::Watched(e) => e.snapshot(),
        }
    }
    fn restore(&mut self, bytes: &[u8]) -> std::result::Result<(), RestoreError> {
        match self {
            Self::Native(e) => e.restore(bytes),
            Self::Fmu(e) => e.restore(bytes),
            Self::Watched(e) => e.restore(bytes),
        }
    }
}

impl ControllerComponent for AnyController {
    fn control(&mut self, k: u64, t: f64, sp: &Setpoint, x: &State) -> Decision {
        match self {
            Self::Native(c) => c.control(k, t, sp, x),
            Self::Fmu(c) => c.control(k, t, sp, x),
            Self::Watched(c) => c.control(k, t, sp, x),
        }
    }
    fn adapt(&mut self, p: &ParameterEstimate) {
        match self {
            Self::Native(c) => c.adapt(p),
            Self::Fmu(c) => c.adapt(p),
            Self::Watched(c) => c.adapt(p),
        }
    }
    fn fault(&self) -> Option<String> {
        match self {
            Self::Native(c) => c.fault(),
            Self::Fmu(c) => c.fault(),
            Self::Watched(c) => c.fault(),
        }
    }
    fn snapshot(&self) -> Option<Vec<u8>> {
        match self {
            Self::Native(c) => c.snapshot(),
            Self::Fmu(c) => c.snapshot(),
            Self::Watched(c) => c.snapshot(),
        }
    }
    fn restore(&mut self, bytes: &[u8]) -> std::result::Result<(), RestoreError> {
        match self {
            Self::Native(c) => c.restore(bytes),
            Self::Fmu(c) => c.restore(bytes),
            Self::Watched(c) => c.restore(bytes),
        }
    }
}

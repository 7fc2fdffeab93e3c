//! The run's setup: what the coordinator hands every component at its join, and its one check.

use controller::ControllerGains;
use plant::Params;
use scenario::Scenario;
use serde::{Deserialize, Serialize};

/// Everything a component needs to configure itself, sent by the coordinator at the handshake (so a
/// peer needs no files of its own).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Setup {
    /// The scenario.
    pub scenario: Scenario,
    /// The seed of every draw; components derive their own streams from it.
    pub seed: u64,
    /// The controller and its gains: a JSON object tagged by `controller` (`pida`, `cascade`, `se3`)
    /// with the fields of the gains file (`gains/*.toml`).
    pub gains: ControllerGains,
    /// The estimator kind asked for, by its name on the wire (`none`, `kf`, `ekf`, `ekf-params`,
    /// `ekf-classic`, `pf`, `gf`, `gf-params`; another name is refused when the setup is read).
    pub estimator: component::EstimatorKind,
    /// The scenario's effective plant parameters (defaults, overrides and switches applied), for
    /// peers that build their own models.
    pub params: Params,
    /// The scenario's initial state x_0 = (x, y, z, u, v, w, φ, θ, ψ, p, q, r), for peers that do not
    /// read scenarios.
    pub initial_state: [f64; 12],
    /// Control period h, s.
    pub period: f64,
    /// Number of steps N: messages carry k = 0..=N (step N is decided but not applied).
    pub steps: u64,
    /// The order of the components within a period (absent: sequential, y_k → x̂_k → u_k). Under
    /// `jacobi` the controller decides u_k from r_k and x̂_{k-1} (the believed x₀ at k = 0), and the
    /// plant flies u_{k-1} (the hover trim at k = 0) over a step of the nanosecond clock, as a
    /// Jacobi master runs the loop's FMUs (docs/protocol.md). Only peers that declare it at their
    /// join (`jacobi`) are let into such a run.
    #[serde(default, skip_serializing_if = "component::Schedule::is_sequential")]
    pub schedule: component::Schedule,
}

impl Setup {
    /// The one check of a run's setup, wherever it comes from (a coordinator's options, a `Welcome`
    /// from the network, a recording's header): the scenario (with its step limit), the plant
    /// parameters, the gains, the estimator kind, and that period, steps and x₀ agree with the
    /// scenario. The error names the field.
    pub fn validate(&self) -> Result<(), String> {
        self.scenario
            .validate("setup.scenario")
            .map_err(|e| e.to_string())?;
        if self.period.to_bits() != self.scenario.period.to_bits() {
            return Err(format!(
                "setup.period {} differs from the scenario's period {}",
                self.period, self.scenario.period
            ));
        }
        if self.steps != self.scenario.steps() {
            return Err(format!(
                "setup.steps {} differs from the scenario's {} steps",
                self.steps,
                self.scenario.steps()
            ));
        }
        if let Some(i) = self.initial_state.iter().position(|v| !v.is_finite()) {
            return Err(format!("setup.initial_state[{i}] is not finite"));
        }
        self.params.validate().map_err(|e| format!("setup.params: {e}"))?;
        self.gains.validate("setup.gains").map_err(|e| e.to_string())?;
        Ok(())
    }

    /// The setup of a flight of `scenario` by `gains` with `estimator`, from `seed`: the plant's
    /// parameters, x₀, period and steps as the scenario says (so it validates).
    pub fn new(
        scenario: &scenario::Scenario,
        gains: &ControllerGains,
        seed: u64,
        estimator: component::EstimatorKind,
    ) -> Self {
        let mut initial_state = [0.0; 12];
        initial_state.copy_from_slice(scenario.initial_state().x.as_slice());
        Self {
            scenario: scenario.clone(),
            seed,
            gains: gains.clone(),
            estimator,
            params: scenario.plant_params(),
            initial_state,
            schedule: component::Schedule::Sequential,
            period: scenario.period,
            steps: scenario.steps(),
        }
    }
}

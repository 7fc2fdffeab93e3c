//! The options of one tuning run (`pida tune`'s arguments with the `cli` feature).

use std::path::PathBuf;

use controller::ControllerKind;
use sim::EstimatorKind;
use tuner::objective::ObjectiveKind;

/// The options of one tuning run (the `pida tune` arguments).
#[derive(Debug)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct TuneArgs {
    /// Scenario name or file, or several separated by commas (e.g. `step,spiral`): the costs are
    /// summed (the step objective on steps, position RMSE on trajectories, a saturation penalty on
    /// both; see --weights).
    #[cfg_attr(feature = "cli", arg(value_delimiter = ','))]
    pub scenario: Vec<String>,
    /// More scenarios (the same as listing them in the first argument).
    #[cfg_attr(feature = "cli", arg(long, value_delimiter = ','))]
    pub scenarios: Vec<String>,
    /// The live view: the best objective (`/tuning`) and one episode at a time as it flies.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub view: crate::live::LiveArgs,
    /// The controller to tune: pida (default), cascade, se3 (start gains: --gains, or its shipped ones).
    #[cfg_attr(feature = "cli", arg(long))]
    pub controller: Option<ControllerKind>,
    /// Weights of the scenarios' costs (default: the shipped gains/weights.toml).
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    pub weights: Option<PathBuf>,
    /// SDSA iterations (the paper's i_max).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 979))]
    pub iters: usize,
    /// Algorithm 1's inner loop: single (one operator pass per iteration, the default: better on
    /// `pida bench tuners`) or literal (reflect the new worst point again while it improves).
    #[cfg_attr(feature = "cli", arg(long, default_value = "single"))]
    pub sdsa_inner: tuner::sdsa::InnerLoop,
    /// Seed of the run (SDSA's draws and every candidate's episode).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 1))]
    pub seed: u64,
    /// Output folder.
    #[cfg_attr(feature = "cli", arg(long, default_value = "results/tune"))]
    pub out: PathBuf,
    /// Bounds file (default: the shipped gains/bounds.toml).
    #[cfg_attr(feature = "cli", arg(long))]
    pub bounds: Option<PathBuf>,
    /// Step objective: paper, one-sided, itae, targets (the flight targets: 2 s for roll and pitch,
    /// 1.5× and 2× the bang-bang bound for yaw and altitude).
    #[cfg_attr(feature = "cli", arg(long, default_value = "paper", value_parser = parse_objective))]
    pub objective: ObjectiveKind,
    /// Estimator in the loop: none, kf, ekf, pf, gf.
    #[cfg_attr(feature = "cli", arg(long, default_value = "none"))]
    pub estimator: EstimatorKind,
    /// Start gains (default: the shipped gains/paper.toml).
    #[cfg_attr(feature = "cli", arg(long))]
    pub gains: Option<PathBuf>,
    /// Continue from the checkpoint in the output folder.
    #[cfg_attr(feature = "cli", arg(long))]
    pub resume: bool,
    /// Spread each iteration's candidates over the local threads and the `pida worker`s on the zenoh
    /// network: `auto` (whoever is present at each iteration) or N (wait for N first). The result is
    /// bit-identical to a local run.
    #[cfg_attr(feature = "cli", arg(long))]
    pub workers: Option<bridge::workers::Workers>,
    /// Longest wait for one remote evaluation before it is given to someone else, s.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 30.0))]
    pub worker_timeout: f64,
    /// zenoh configuration (with --workers or --transport zenoh).
    #[cfg_attr(feature = "cli", command(flatten))]
    pub zenoh: crate::lockstep::ZenohArgs,
    /// in-process (default: the native loop, candidates in parallel) or zenoh: the tuner is a
    /// lockstep peer that sets the controller peer's parameters and asks the coordinator (hosting
    /// the FMU, restored to its initial state before every episode) for one episode per candidate.
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value = "in-process"))]
    pub transport: crate::lockstep::Transport,
    /// With --transport zenoh: wait for an external controller peer (`pida peer controller`, the
    /// Python controller) instead of starting ours.
    #[cfg_attr(feature = "cli", arg(long))]
    pub external_controller: bool,
    /// With --transport zenoh: wait for an external estimator peer instead of starting ours.
    #[cfg_attr(feature = "cli", arg(long))]
    pub external_estimator: bool,
    /// With --transport zenoh: the coordinator runs elsewhere (`pida bridge --episodes`, with the
    /// estimator and controller peers): only the tuner runs here and joins run --run-id.
    #[cfg_attr(feature = "cli", arg(long))]
    pub external_bridge: bool,
    /// With --transport zenoh: run id (default: tune-<process id>).
    #[cfg_attr(feature = "cli", arg(long))]
    pub run_id: Option<String>,
    /// With --transport zenoh: the plant FMU (default: the packaged quadcopter.fmu).
    #[cfg_attr(feature = "cli", arg(long, value_name = "FMU"))]
    pub fmu: Option<PathBuf>,
    /// With --transport zenoh: longest wait for any reply, s.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 5.0))]
    pub timeout: f64,
    /// With --transport zenoh: longest wait for the peers to join, s.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 30.0))]
    pub startup_timeout: f64,
    /// With --transport zenoh: longest wall time of one episode, s.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 600.0))]
    pub episode_timeout: f64,
    /// Set to stop (the binary gives its Ctrl-C flag).
    #[cfg_attr(feature = "cli", arg(skip))]
    pub cancel: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Default for TuneArgs {
    /// The command line's defaults (`pida tune` with nothing but a scenario; the binary's tests
    /// check that the two agree).
    fn default() -> Self {
        Self {
            scenario: Vec::new(),
            scenarios: Vec::new(),
            view: crate::live::LiveArgs::default(),
            controller: None,
            weights: None,
            iters: 979,
            sdsa_inner: tuner::sdsa::InnerLoop::Single,
            seed: 1,
            out: PathBuf::from("results/tune"),
            bounds: None,
            objective: ObjectiveKind::Paper,
            estimator: EstimatorKind::None,
            gains: None,
            resume: false,
            workers: None,
            worker_timeout: 30.0,
            zenoh: crate::lockstep::ZenohArgs::default(),
            transport: crate::lockstep::Transport::InProcess,
            external_controller: false,
            external_estimator: false,
            external_bridge: false,
            run_id: None,
            fmu: None,
            timeout: 5.0,
            startup_timeout: 30.0,
            episode_timeout: 600.0,
            cancel: std::sync::Arc::default(),
        }
    }
}

/// The objective by its serde (kebab-case) name, so the CLI and checkpoints spell it the same way.
#[cfg(feature = "cli")]
fn parse_objective(s: &str) -> Result<ObjectiveKind, String> {
    serde_json::from_value(serde_json::Value::String(s.to_owned()))
        .map_err(|_| format!("unknown objective `{s}`: one of paper, one-sided, itae, targets"))
}

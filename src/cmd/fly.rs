//! `pida fly` (every component in this process, over zenoh or the direct loop) and `pida bridge`
//! (the coordinator alone, the peers elsewhere): the flights into a results folder.

use std::path::PathBuf;

use anyhow::{Result, bail};
use controller::ControllerKind;
use flight::lockstep::{self, Transport};
use flight::results::{Who, fly_and_report};
use scenario::BUILTIN;
use sim::EstimatorKind;

/// What `fly` and `bridge` fly with, and where the results go.
#[derive(clap::Args)]
pub struct Choice {
    /// Gains file of any controller, its `controller` key saying which (default: the shipped gains
    /// of --controller: the paper's for pida, gains/<controller>-tuned.toml for cascade and se3).
    #[arg(long)]
    pub gains: Option<PathBuf>,
    /// The controller: pida (default, with the paper's gains), cascade, se3.
    #[arg(long)]
    pub controller: Option<ControllerKind>,
    /// Seed for every random draw (default: the scenario's own seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// The estimator between the sensors and the controller (with `bridge`: the one the estimator
    /// peer is asked to run): none, kf, ekf, ekf-params, ekf-classic, pf, gf, gf-params.
    #[arg(long, default_value = "none")]
    pub estimator: EstimatorKind,
    /// Results folder (created if missing).
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Fly on this airframe instead of each scenario's own: a name (paper, crazyflie,
    /// hummingbird) or an airframe file; the outputs are named <scenario>-<airframe>.
    #[arg(long, value_name = "NAME|FILE")]
    pub airframe: Option<String>,
}

/// `pida fly`'s arguments.
#[derive(clap::Args)]
pub struct FlyArgs {
    /// Scenario names or files.
    pub scenarios: Vec<String>,
    /// Fly all four built-in experiments.
    #[arg(long)]
    pub all: bool,
    /// Controller, estimator, seed, results folder.
    #[command(flatten)]
    pub choice: Choice,
    /// Transport and zenoh options.
    #[command(flatten)]
    pub lockstep: lockstep::LockstepArgs,
}

/// `pida bridge`'s arguments.
#[derive(clap::Args)]
pub struct BridgeArgs {
    /// Scenario name or file.
    pub scenario: String,
    /// Controller, estimator, seed, results folder.
    #[command(flatten)]
    pub choice: Choice,
    /// FMU, time-outs and zenoh options (--transport is ignored: always zenoh).
    #[command(flatten)]
    pub lockstep: lockstep::LockstepArgs,
    /// Episode mode: after the start-up, run one episode per request of a tuner
    /// (`pida tune --transport zenoh --external-bridge`), restoring the FMU state each time.
    #[arg(long)]
    pub episodes: bool,
}

/// Flies the scenarios named (or all four built-in ones) and writes their results.
pub fn fly(a: FlyArgs) -> Result<()> {
    let c = a.choice;
    let (gains, label) = flight::load_controller(c.controller, c.gains.as_deref())?;
    let names: Vec<String> = if a.all {
        BUILTIN.iter().map(|(n, _)| (*n).to_owned()).collect()
    } else if a.scenarios.is_empty() {
        bail!("name a scenario (hover, disturbance, step, spiral or a TOML file), or pass --all");
    } else {
        a.scenarios
    };
    let mut lockstep = a.lockstep;
    lockstep.cancel = crate::interrupt::flag();
    c.fly(&names, Who::new(&gains, &label), &lockstep)
}

impl Choice {
    /// Flies `names` as chosen and writes the results folder with its metrics.
    fn fly(&self, names: &[String], who: Who<'_>, lockstep: &lockstep::LockstepArgs) -> Result<()> {
        fly_and_report(
            names,
            who,
            self.seed,
            &self.out,
            self.estimator,
            lockstep,
            self.airframe.as_deref(),
        )?;
        Ok(())
    }
}

/// Hosts the FMU and coordinates one run whose peers join from elsewhere (or, with --episodes,
/// one episode per request of a tuner).
pub fn bridge(a: BridgeArgs) -> Result<()> {
    let c = a.choice;
    let (gains, label) = flight::load_controller(c.controller, c.gains.as_deref())?;
    let mut lockstep = a.lockstep;
    if lockstep.run_id.is_none() {
        bail!("pida bridge needs --run-id: the peers join by it");
    }
    lockstep.transport = Transport::Zenoh;
    lockstep.external_peers = true;
    lockstep.cancel = crate::interrupt::flag();
    if a.episodes {
        let mut sc = scenario::Scenario::load(&a.scenario)?;
        if let Some(af) = &c.airframe {
            sc = sc.with_airframe(&scenario::Airframe::load(af)?, "--airframe")?;
        }
        let setup = bridge::Setup::new(&sc, &gains, c.seed.unwrap_or(sc.seed), c.estimator);
        flight::tune_zenoh::bridge_episodes(&setup, &lockstep)?;
        return Ok(());
    }
    c.fly(&[a.scenario], Who::new(&gains, &label), &lockstep)
}

//! The components this workspace serves to someone else's run, and the replay of a recording
//! against one: `pida peer` (an estimator or a controller as a zenoh peer), `pida swap` (a standby
//! that takes over at a time it asks for) and `pida replay`.

use std::path::{Path, PathBuf};

use bridge::PeerOptions;
use sim::EstimatorKind;

use crate::lockstep::{LineupFactory, ZenohArgs, make_controller, make_estimator, secs};
use crate::{Context, Result, bail};

/// Which component `pida peer` serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum PeerRole {
    /// The estimator the run's setup asks for (none, kf, ekf, pf, gf, gf-params).
    Estimator,
    /// Our controller: the run's (controller and gains), or the one chosen with --controller/--gains.
    Controller,
}

/// `pida peer`'s options.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct PeerArgs {
    /// The component to serve.
    #[cfg_attr(feature = "cli", arg(value_enum))]
    pub role: PeerRole,
    /// Wait as the standby of the run's planned swap (the scenario's `swap`): the coordinator
    /// welcomes this peer at the swap and the old controller leaves. Give it the controller the
    /// swap names (`--controller`) and a `--startup-timeout` that covers the wait.
    #[cfg_attr(feature = "cli", arg(long))]
    pub standby: bool,
    /// Everything else.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub common: PeerCommon,
}

/// What `pida peer` and `pida swap` share.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct PeerCommon {
    /// Run id of the coordinator to join.
    #[cfg_attr(feature = "cli", arg(long))]
    pub run_id: String,
    /// Name shown in the coordinator's messages (default: role@host-pid).
    #[cfg_attr(feature = "cli", arg(long))]
    pub name: Option<String>,
    /// Longest wait for the next step, s.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 5.0))]
    pub timeout: f64,
    /// Longest wait for the coordinator, s.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 30.0))]
    pub startup_timeout: f64,
    /// Bounds of the PIDA controller's tunable parameters (default: the shipped gains/bounds.toml).
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    pub bounds: Option<PathBuf>,
    /// Fly this controller (pida, cascade, se3) with its shipped gains instead of the run's.
    #[cfg_attr(feature = "cli", arg(long))]
    pub controller: Option<controller::ControllerKind>,
    /// Fly these gains (any controller's file) instead of the run's.
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    pub gains: Option<PathBuf>,
    /// Serve this FMU (FMI 2.0 or 3.0 Co-Simulation: one of ours from `pida fmu --component`, or
    /// another tool's) as the component, its variables found by --component-config.
    #[cfg_attr(feature = "cli", arg(long, value_name = "FMU"))]
    pub fmu: Option<PathBuf>,
    /// Which variables of --fmu carry which signals (docs/fmi-components.md); default: ours.
    #[cfg_attr(feature = "cli", arg(long, value_name = "MAP.toml", requires = "fmu"))]
    pub component_config: Option<PathBuf>,
    /// Send the component's snapshot to the coordinator every N steps, so that a replacement of
    /// this peer continues it bit for bit; 0: never (a replacement then starts without state).
    #[cfg_attr(feature = "cli", arg(long, value_name = "N", default_value_t = bridge::peer::DEFAULT_CHECKPOINT_EVERY))]
    pub checkpoint_every: u64,
    /// zenoh configuration.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub zenoh: ZenohArgs,
    /// Set to stop (the binary gives its Ctrl-C flag).
    #[cfg_attr(feature = "cli", arg(skip))]
    pub cancel: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

/// `pida swap`'s options: a standby that asks the run for its own swap.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct SwapArgs {
    /// The role to swap (the controller: the only one).
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value = "controller"))]
    pub role: PeerRole,
    /// Simulation time of the swap, s (default, or a time already past: the next step).
    #[cfg_attr(feature = "cli", arg(long))]
    pub at: Option<f64>,
    /// The peer that takes over (`--controller`, `--gains`, time-outs, zenoh options as `pida peer`).
    #[cfg_attr(feature = "cli", command(flatten))]
    pub peer: PeerCommon,
}

/// Joins run `--run-id` as a standby and takes the role at the swap it asks for, then serves it
/// until the run ends (the old peer leaves at the swap).
pub fn swap(a: &SwapArgs) -> Result<()> {
    if a.role != PeerRole::Controller {
        bail!("--role: only the controller can be swapped");
    }
    peer_at(PeerRole::Controller, true, &a.peer, Some(a.at.unwrap_or(0.0)))
}

/// The bounds file, or the shipped one.
pub fn load_bounds(path: Option<&Path>) -> Result<sim::tuning::Bounds> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            sim::tuning::Bounds::from_toml_str(&text, &p.display().to_string()).map_err(crate::Error::msg)
        }
        None => sim::tuning::Bounds::from_toml_str(sim::tuning::DEFAULT_BOUNDS, "gains/bounds.toml")
            .map_err(crate::Error::msg),
    }
}

/// Serves one component until the run ends.
pub fn peer(a: &PeerArgs) -> Result<()> {
    peer_at(a.role, a.standby, &a.common, None)
}

/// As [`peer`]; a standby with `swap_at` asks for its swap at that time.
fn peer_at(role_served: PeerRole, standby: bool, a: &PeerCommon, swap_at: Option<f64>) -> Result<()> {
    let role = match role_served {
        PeerRole::Estimator => "estimator",
        PeerRole::Controller => "controller",
    };
    let name = a.name.clone().unwrap_or_else(|| {
        let base = format!("{role}@pid{}", std::process::id());
        // A hosted FMU is named by its file, so the coordinator's messages say which one.
        match a.fmu.as_ref().and_then(|p| p.file_name()) {
            Some(f) => format!("{base} ({})", f.to_string_lossy()),
            None => base,
        }
    });
    let mut opts = PeerOptions::new(&a.run_id, &name);
    // Ctrl-C: the peer leaves within 50 ms (its token goes, so the coordinator names it).
    opts.cancel = a.cancel.clone();
    opts.timeout = secs("--timeout", a.timeout)?;
    opts.startup_timeout = secs("--startup-timeout", a.startup_timeout)?;
    opts.checkpoint_every = a.checkpoint_every;
    opts.standby = standby;
    opts.swap_at = swap_at;
    opts.low_latency = a.zenoh.options().is_low_latency()?;
    if standby && role_served != PeerRole::Controller {
        bail!("--standby: only the controller can be swapped");
    }
    let session = a.zenoh.options().open()?;
    eprintln!(
        "peer: {role} `{name}` joining run `{}` (zenoh id {})",
        a.run_id,
        session.zid()
    );
    let report = match (role_served, &a.fmu) {
        (role, Some(path)) => {
            if !path.exists() {
                bail!("--fmu {}: not found", path.display());
            }
            if a.controller.is_some() || a.gains.is_some() {
                bail!("--fmu serves the FMU: --controller and --gains choose one of ours instead");
            }
            let map = match &a.component_config {
                Some(p) => crate::fmu_component::ComponentMap::load(p)?,
                None => crate::fmu_component::ComponentMap::default(),
            };
            let fmus = crate::fmu_component::ComponentFmus {
                controller: (role == PeerRole::Controller).then(|| path.clone()),
                estimator: (role == PeerRole::Estimator).then(|| path.clone()),
                map,
                call_timeout: Some(opts.timeout),
            };
            opts.implementation = Some(format!("fmu:{}", path.display()));
            match role {
                PeerRole::Estimator => {
                    bridge::serve_estimator(&session, &opts, move |s: &bridge::protocol::Setup| {
                        crate::fmu_component::AnyEstimator::new(&s.scenario, s.seed, s.estimator, &fmus)
                            .map_err(|e| -> bridge::BuildError { e.to_string().into() })
                    })?
                }
                PeerRole::Controller => {
                    bridge::serve_controller(&session, &opts, move |s: &bridge::protocol::Setup| {
                        crate::fmu_component::AnyController::new(
                            &s.scenario,
                            &s.gains,
                            s.estimator,
                            &fmus,
                            false,
                        )
                        .map_err(|e| -> bridge::BuildError { e.to_string().into() })
                    })?
                }
            }
        }
        (PeerRole::Estimator, None) => bridge::serve_estimator(&session, &opts, make_estimator)?,
        (PeerRole::Controller, None) => {
            let chosen = match (a.controller, &a.gains) {
                (None, None) => None,
                (kind, path) => Some(crate::load_controller(kind, path.as_deref())?.0),
            };
            opts.implementation = chosen.as_ref().map(|g| g.kind().name().to_owned());
            let factory = LineupFactory::new(load_bounds(a.bounds.as_deref())?, chosen);
            bridge::serve_tunable_controller(&session, &opts, factory)?
        }
    };
    println!(
        "peer: {role}: run `{}` ended after {} steps; refused {}",
        a.run_id, report.steps, report.rejected
    );
    Ok(())
}

/// `pida replay`'s options.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct ReplayArgs {
    /// The recording (.pidarec).
    pub recording: PathBuf,
    /// The component to replay.
    #[cfg_attr(feature = "cli", arg(long, value_enum))]
    pub component: PeerRole,
    /// Gains handed to the controller instead of the recorded ones.
    #[cfg_attr(feature = "cli", arg(long))]
    pub gains: Option<PathBuf>,
    /// Estimator kind asked for instead of the recorded one.
    #[cfg_attr(feature = "cli", arg(long))]
    pub estimator: Option<EstimatorKind>,
    /// Wait for an external peer (`pida peer`, a Python peer) to join instead of starting ours.
    #[cfg_attr(feature = "cli", arg(long))]
    pub external: bool,
    /// Run id of the replay (default: replay-<process id>).
    #[cfg_attr(feature = "cli", arg(long))]
    pub run_id: Option<String>,
    /// Longest wait for each answer, s.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 5.0))]
    pub timeout: f64,
    /// zenoh configuration.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub zenoh: ZenohArgs,
}

/// What a replay found: the component replayed and how its answers compared with the recording's.
#[derive(Debug, Clone)]
pub struct Replayed {
    /// The component replayed.
    pub role: bridge::Role,
    /// Steps replayed and where the live answers first differed (none: identical).
    pub report: bridge::record::ReplayReport,
    /// Whether the recording had its end line (false: an interrupted recording, replayed as far as
    /// it goes).
    pub complete: bool,
}

/// Replays a recording against a live component (ours in this process, or with `external` one
/// that joins), and reports how its answers compared; a difference is a report, not an error.
pub fn replay(a: &ReplayArgs) -> Result<Replayed> {
    let rec = bridge::record::Recording::load(&a.recording)?;
    let mut setup = rec.header.setup.clone();
    if let Some(g) = &a.gains {
        setup.gains = crate::load_controller(None, Some(g))?.0;
    }
    if let Some(e) = a.estimator {
        setup.estimator = e;
    }
    let run = a
        .run_id
        .clone()
        .unwrap_or_else(|| format!("replay-{}", std::process::id()));
    let timeout = secs("--timeout", a.timeout)?;
    let session = a.zenoh.options().open()?;
    let role = match a.component {
        PeerRole::Estimator => bridge::Role::Estimator,
        PeerRole::Controller => bridge::Role::Controller,
    };
    if a.external {
        eprintln!("replay: waiting for a {role} to join run `{run}`");
    }
    let mut popts = PeerOptions::new(&run, "replayed");
    popts.timeout = timeout;
    let report = std::thread::scope(|scope| {
        let peer = (!a.external).then(|| {
            let (s, o) = (session.clone(), popts.clone());
            scope.spawn(move || match role {
                bridge::Role::Estimator => bridge::serve_estimator(&s, &o, make_estimator).map(|_| ()),
                _ => bridge::serve_controller(&s, &o, make_controller).map(|_| ()),
            })
        });
        let r = bridge::record::replay(&session, &rec, role, &setup, &run, timeout);
        if r.is_err() {
            popts.cancel.store(true, std::sync::atomic::Ordering::Release);
        }
        if let Some(p) = peer {
            let _ = p.join();
        }
        r
    })?;
    Ok(Replayed {
        role,
        report,
        complete: rec.end.is_some(),
    })
}

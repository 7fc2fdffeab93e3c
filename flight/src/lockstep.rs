//! The zenoh side of the CLI: `pida fly`'s default transport (every component a zenoh peer in this
//! process), `pida bridge` (the coordinator alone) and `pida peer` (one component alone).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use crate::{Context, Result, bail, msg};
use bridge::{CoordinatorOptions, Mapping, PeerOptions, Report, Setup, ZenohOptions};
use controller::ControllerGains;
use scenario::Scenario;
use sim::{ControllerSlot, EstimatorKind, EstimatorSlot, Sample};

/// How the loop's components talk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Transport {
    /// Every component a zenoh peer of this process, the plant the packaged quadcopter.fmu hosted by
    /// the coordinator.
    #[default]
    Zenoh,
    /// Direct calls on the native plant (what the tuner uses).
    InProcess,
}

/// zenoh's own configuration, passed through.
#[derive(Debug, Clone, Default)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct ZenohArgs {
    /// zenoh configuration file (JSON5): endpoints, TLS, user/password, access control.
    #[cfg_attr(feature = "cli", arg(long = "zenoh-config", value_name = "FILE"))]
    pub zenoh_config: Option<PathBuf>,
    /// Endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[cfg_attr(feature = "cli", arg(long, value_name = "ENDPOINT"))]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[cfg_attr(feature = "cli", arg(long, value_name = "ENDPOINT"))]
    pub listen: Vec<String>,
}

impl ZenohArgs {
    /// As the bridge crate takes them.
    pub fn options(&self) -> ZenohOptions {
        ZenohOptions {
            config: self.zenoh_config.clone(),
            connect: self.connect.clone(),
            listen: self.listen.clone(),
        }
    }
}

/// Options of a lockstep run.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct LockstepArgs {
    /// zenoh lockstep (default) or the direct in-process loop.
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value = "zenoh"))]
    pub transport: Transport,
    /// The plant FMU (default: target/fmu/quadcopter.fmu, packaged from the built libfmu.so when
    /// missing or older than it).
    #[cfg_attr(feature = "cli", arg(long, value_name = "FMU"))]
    pub fmu: Option<PathBuf>,
    /// Run config (TOML, an `[fmu]` table) mapping another FMU's variables to the protocol's signals.
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    pub run_config: Option<PathBuf>,
    /// Run id: every key of the run lies under pida/<run-id>/ (default: pida-<process id>).
    #[cfg_attr(feature = "cli", arg(long))]
    pub run_id: Option<String>,
    /// Longest wait for any reply, s.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 5.0))]
    pub timeout: f64,
    /// Longest wait for the peers to join, s.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 30.0))]
    pub startup_timeout: f64,
    /// zenoh configuration.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub zenoh: ZenohArgs,
    /// Record every protocol message of the run (one scenario only) in FILE (.pidarec, see
    /// docs/protocol.md; or the same as MCAP when FILE ends in .mcap), for `pida replay`.
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    pub record: Option<PathBuf>,
    /// CSV, MCAP, live view and pace.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub output: crate::output::OutputArgs,
    /// How the step messages travel: json (every peer speaks it) or binary (a fixed layout, see
    /// docs/protocol.md; every peer must offer it at its join, as ours do).
    #[cfg_attr(
        feature = "cli",
        arg(long, default_value = "json", value_name = "json|binary")
    )]
    pub encoding: bridge::protocol::Encoding,
    /// When a peer's liveliness token goes mid-run, hold the plant at the awaited step this long
    /// for a replacement of the same role (`pida peer …` again), s; 0: abort at once.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 10.0))]
    pub grace: f64,
    /// The peers run elsewhere (`pida bridge`): host the FMU and coordinate only.
    #[cfg_attr(feature = "cli", arg(skip))]
    pub external_peers: bool,
    /// The checkpoint interval of the peers this process runs (`pida bench handover` varies it).
    #[cfg_attr(feature = "cli", arg(skip = bridge::peer::DEFAULT_CHECKPOINT_EVERY))]
    pub checkpoint_every: u64,
    /// Set to stop the flight at its next step (the binary gives its Ctrl-C flag).
    #[cfg_attr(feature = "cli", arg(skip))]
    pub cancel: Arc<AtomicBool>,
}

impl Default for LockstepArgs {
    fn default() -> Self {
        Self {
            transport: Transport::Zenoh,
            fmu: None,
            run_config: None,
            run_id: None,
            timeout: 5.0,
            startup_timeout: 30.0,
            zenoh: ZenohArgs::default(),
            record: None,
            output: crate::output::OutputArgs::default(),
            encoding: bridge::protocol::Encoding::Json,
            grace: 10.0,
            external_peers: false,
            checkpoint_every: bridge::peer::DEFAULT_CHECKPOINT_EVERY,
            cancel: Arc::default(),
        }
    }
}

/// `s` seconds as a duration, or an error naming the option `what` (negative, NaN, too large).
pub fn secs(what: &str, s: f64) -> Result<Duration> {
    Duration::try_from_secs_f64(s)
        .map_err(|_| msg!("{what} must be a non-negative number of seconds, not {s}"))
}

impl LockstepArgs {
    /// The coordinator's options for a run of `scenario`.
    pub fn coordinator(&self, scenario: &str) -> Result<CoordinatorOptions> {
        let run = match &self.run_id {
            // Several scenarios in one command get one run each.
            Some(id) if self.external_peers => id.clone(),
            Some(id) => format!("{id}-{scenario}"),
            None => {
                static RUNS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
                let n = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                format!("pida-{}-{n}-{scenario}", std::process::id())
            }
        };
        Ok(CoordinatorOptions {
            run,
            timeout: secs("--timeout", self.timeout)?,
            startup_timeout: secs("--startup-timeout", self.startup_timeout)?,
            telemetry: true,
            episodes: false,
            // Ctrl-C stops the run at its next step (the FMU terminated, the record kept).
            cancel: self.cancel.clone(),
            encoding: self.encoding,
            grace: secs("--grace", self.grace)?,
        })
    }

    /// The FMU and its mapping.
    pub fn plant(&self) -> Result<(PathBuf, Mapping)> {
        let mapping = match &self.run_config {
            Some(p) => bridge::RunConfig::load(p)?.fmu,
            None => Mapping::default(),
        };
        let path = match (&self.fmu, &mapping.path) {
            (Some(p), _) | (None, Some(p)) => p.clone(),
            (None, None) => packaged_fmu()?,
        };
        Ok((path, mapping))
    }
}

/// target/fmu/quadcopter.fmu next to this build, packaged from libfmu.so when missing or stale.
pub fn packaged_fmu() -> Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let dir = exe.parent().context("the executable has no folder")?;
    let out = dir.parent().unwrap_or(dir).join("fmu").join("quadcopter.fmu");
    let lib = fmu_host::package::built_library();
    let mtime = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    match lib {
        Some(lib) if !out.is_file() || mtime(&lib) > mtime(&out) => {
            // Atomically, so parallel runs never read a half-written archive.
            crate::written_atomically(&out, |tmp| Ok(fmu_host::package::write_fmu(&lib, tmp)?))?;
            Ok(out)
        }
        _ if out.is_file() => Ok(out),
        _ => bail!(
            "no FMU at {} and no built libfmu.so to package: run `bash scripts/fmu.sh` or pass --fmu",
            out.display()
        ),
    }
}

/// The run's setup as the coordinator hands it to the peers.
pub fn setup(scenario: &Scenario, gains: &ControllerGains, seed: u64, estimator: EstimatorKind) -> Setup {
    Setup::new(scenario, gains, seed, estimator)
}

/// Our estimator for a run's setup.
pub fn make_estimator(s: &Setup) -> Result<EstimatorSlot, bridge::BuildError> {
    Ok(EstimatorSlot::new(&s.scenario, s.seed, s.estimator))
}

/// Our controller for a run's setup.
pub fn make_controller(s: &Setup) -> Result<ControllerSlot, bridge::BuildError> {
    Ok(ControllerSlot::new(&s.scenario, &s.gains, s.estimator))
}

/// Our controller (any of the line-up) as a tunable peer: its parameters are the tuner's variables
/// (PIDA: `roll.kp` … `altitude.tf` within `bounds`; cascade and SE(3): their built-in tables); it
/// flies the run's gains, or `chosen` when the peer was started with its own controller.
pub struct LineupFactory {
    bounds: sim::tuning::Bounds,
    gains: Option<ControllerGains>,
}

impl LineupFactory {
    /// PIDA parameters bounded by `bounds`; `chosen` replaces the run's gains.
    pub fn new(bounds: sim::tuning::Bounds, chosen: Option<ControllerGains>) -> Self {
        Self {
            bounds,
            gains: chosen,
        }
    }
}

impl bridge::ControllerFactory for LineupFactory {
    type Component = ControllerSlot;

    fn build(&mut self, setup: &Setup) -> Result<ControllerSlot, bridge::BuildError> {
        let g = self.gains.get_or_insert_with(|| setup.gains.clone());
        Ok(ControllerSlot::new(&setup.scenario, g, setup.estimator))
    }

    fn parameters(&self) -> Vec<bridge::protocol::ParamSpec> {
        let Some(g) = &self.gains else {
            return Vec::new();
        };
        let (lo, hi) = sim::tuning::bounds_of(g.kind(), &self.bounds);
        sim::tuning::names_of(g, &self.bounds)
            .into_iter()
            .zip(sim::tuning::values_of(g, &self.bounds))
            .zip(lo.into_iter().zip(hi))
            .map(|((name, value), (lo, hi))| bridge::protocol::ParamSpec { name, value, lo, hi })
            .collect()
    }

    fn set_parameters(&mut self, values: &std::collections::BTreeMap<String, f64>) -> Result<(), String> {
        let Some(g) = &self.gains else {
            return Err("no gains yet".into());
        };
        let mut x = sim::tuning::values_of(g, &self.bounds);
        let names = sim::tuning::names_of(g, &self.bounds);
        let (lo, hi) = sim::tuning::bounds_of(g.kind(), &self.bounds);
        for (name, v) in values {
            let i = names.iter().position(|n| n == name).ok_or_else(|| {
                format!(
                    "no parameter `{name}` (the {} controller has {})",
                    g.kind().name(),
                    names.join(", ")
                )
            })?;
            if !(v.is_finite() && *v >= lo[i] && *v <= hi[i]) {
                return Err(format!("`{name}` = {v} is outside [{}, {}]", lo[i], hi[i]));
            }
            x[i] = *v;
        }
        let new = sim::tuning::with_values(g, &self.bounds, &x);
        new.validate("parameters").map_err(|e| e.to_string())?;
        self.gains = Some(new);
        Ok(())
    }
}

/// The coordinator, recording when asked: the header (scenario, seed, gains, FMU GUID) first, the
/// end line last, also when the run fails, so an interrupted run's record says so.
fn coordinate(
    session: &zenoh::Session,
    fmu_path: &Path,
    mapping: &Mapping,
    setup: &Setup,
    copts: &CoordinatorOptions,
    record: Option<&Path>,
    on_sample: impl FnMut(&Sample),
) -> Result<Report> {
    let Some(path) = record else {
        return Ok(bridge::coordinate(
            session, fmu_path, mapping, setup, copts, on_sample,
        )?);
    };
    let guid = fmu_host::Fmu::open(fmu_path)?.guid.clone();
    let header = bridge::record::Header {
        format: "pidarec".into(),
        version: bridge::record::FORMAT_VERSION,
        protocol: bridge::VERSION,
        run: copts.run.clone(),
        fmu_guid: guid,
        setup: setup.clone(),
    };
    let mut rec = bridge::record::Recorder::create(path, &header)?;
    let (mut on_sample, mut handed) = (on_sample, 0u64);
    let result = bridge::coordinate_recorded(
        session,
        fmu_path,
        mapping,
        setup,
        copts,
        |s| {
            handed += 1;
            on_sample(s)
        },
        |k, key, b| rec.message(k, key, b),
    );
    let end = match &result {
        Ok(r) => bridge::record::End {
            samples: r.samples,
            status: r.outcome.status(),
            handovers: r.handovers.clone(),
        },
        // The samples handed over before the failure: what the CSV beside it holds.
        Err(e) => bridge::record::End {
            samples: handed,
            status: format!("aborted: {e}"),
            handovers: Vec::new(),
        },
    };
    // Complete as the CSV is: an aborted run's recording goes beside it as `.incomplete`.
    let complete = matches!(&result, Ok(r) if !matches!(r.outcome, sim::Outcome::Aborted(_)));
    let written = rec.finish(&end, complete)?;
    if !complete {
        eprintln!(
            "the recording of the steps flown is in {} (marked incomplete)",
            written.display()
        );
    }
    Ok(result?)
}

/// A lockstep flight. With `args.external_peers` (`pida bridge`) only the coordinator runs here and
/// the peers join from anywhere on the zenoh network; otherwise every component runs in this process
/// on one zenoh session (components of one session talk through zenoh's local routing): the
/// estimator and controller served by the peer runtime on their own threads, the coordinator on this
/// one. Samples go to `on_sample` as they come, so an aborted run leaves what it recorded. Returns the
/// report and, for local peers, the estimator's mean time per update, µs.
pub fn fly_zenoh(
    scenario: &Scenario,
    gains: &ControllerGains,
    seed: u64,
    estimator: EstimatorKind,
    args: &LockstepArgs,
    on_sample: impl FnMut(&Sample),
) -> Result<(Report, Option<f64>)> {
    let (fmu_path, mapping) = args.plant()?;
    let copts = args.coordinator(&scenario.name)?;
    let session = args.zenoh.options().open()?;
    let setup = setup(scenario, gains, seed, estimator);
    let record = args.record.as_deref();
    if args.external_peers {
        eprintln!(
            "bridge: run `{}`, zenoh id {}, waiting up to {:?} for an estimator and a controller",
            copts.run,
            session.zid(),
            copts.startup_timeout
        );
        let report = coordinate(&session, &fmu_path, &mapping, &setup, &copts, record, on_sample)?;
        return Ok((report, None));
    }
    let mut popts = PeerOptions::new(&copts.run, "in-process");
    popts.timeout = copts.timeout;
    popts.startup_timeout = copts.startup_timeout;
    popts.checkpoint_every = args.checkpoint_every;
    let (report, peers) = std::thread::scope(|scope| {
        let (s1, o1) = (session.clone(), popts.clone());
        let est = scope.spawn(move || bridge::serve_estimator(&s1, &o1, make_estimator));
        let (s2, o2) = (session.clone(), popts.clone());
        let ctl = scope.spawn(move || bridge::serve_controller(&s2, &o2, make_controller));
        // The scenario's planned swaps: one standby per swap, each with the controller it names
        // and its shipped gains (as the in-process loop swaps); the coordinator gives each swap
        // the first standby of its controller.
        let swaps: Vec<controller::ControllerKind> = scenario.swap.iter().map(|s| s.controller).collect();
        let (s3, mut o3) = (session.clone(), popts.clone());
        let standbys = scope.spawn(move || -> Result<(), bridge::BridgeError> {
            o3.standby = true;
            o3.startup_timeout = o3.startup_timeout.max(Duration::from_secs(3600));
            let mut running = Vec::new();
            for (i, kind) in swaps.into_iter().enumerate() {
                let mut o = o3.clone();
                o.name = format!("in-process standby {}", i + 1);
                o.implementation = Some(kind.name().to_owned());
                let gains = ControllerGains::shipped(kind);
                let s = s3.clone();
                running.push(std::thread::spawn(move || {
                    bridge::serve_controller(&s, &o, move |st: &Setup| {
                        Ok(ControllerSlot::new(&st.scenario, &gains, st.estimator))
                    })
                }));
            }
            for t in running {
                t.join()
                    .map_err(|_| bridge::BridgeError::Peer("a standby panicked".into()))??;
            }
            Ok(())
        });
        let report = coordinate(&session, &fmu_path, &mapping, &setup, &copts, record, on_sample);
        if report.is_err() {
            popts.cancel.store(true, std::sync::atomic::Ordering::Release);
        }
        let _ = standbys.join();
        (report, [est.join(), ctl.join()])
    });
    let report = report?;
    let mut estimator_us = None;
    for p in peers {
        match p {
            Ok(Ok(p)) if p.role == bridge::Role::Estimator && p.steps > 0 => {
                estimator_us = Some(p.busy_s / p.steps as f64 * 1e6);
            }
            Ok(Ok(_)) => {}
            Ok(Err(e)) => bail!("after the run: {e}"),
            Err(_) => bail!("a peer thread panicked"),
        }
    }
    Ok((report, estimator_us))
}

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
    let name = a
        .name
        .clone()
        .unwrap_or_else(|| format!("{role}@pid{}", std::process::id()));
    let mut opts = PeerOptions::new(&a.run_id, &name);
    // Ctrl-C: the peer leaves within 50 ms (its token goes, so the coordinator names it).
    opts.cancel = a.cancel.clone();
    opts.timeout = secs("--timeout", a.timeout)?;
    opts.startup_timeout = secs("--startup-timeout", a.startup_timeout)?;
    opts.checkpoint_every = a.checkpoint_every;
    opts.standby = standby;
    opts.swap_at = swap_at;
    if standby && role_served != PeerRole::Controller {
        bail!("--standby: only the controller can be swapped");
    }
    let session = a.zenoh.options().open()?;
    eprintln!(
        "peer: {role} `{name}` joining run `{}` (zenoh id {})",
        a.run_id,
        session.zid()
    );
    let report = match role_served {
        PeerRole::Estimator => bridge::serve_estimator(&session, &opts, make_estimator)?,
        PeerRole::Controller => {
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

/// Replays a recording against a live component; an error when its outputs differ.
pub fn replay(a: &ReplayArgs) -> Result<()> {
    let rec = bridge::record::Recording::load(&a.recording)?;
    if rec.end.is_none() {
        eprintln!(
            "replay: {} has no end line (an interrupted recording)",
            a.recording.display()
        );
    }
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
    println!("replay of the {role} ({}): {report}", a.recording.display());
    if report.first.is_some() {
        bail!("the live {role} differs from the recording");
    }
    Ok(())
}

//! The zenoh lockstep: a flight's default transport (every component a zenoh peer of this process)
//! or the coordinator alone (`pida bridge`, the peers elsewhere); its options, the FMU it hosts,
//! and this workspace's components as the peers build them.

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
    /// zenoh's low-latency transport (QoS off): every process of the run must be started with it
    /// (or a zenoh config that sets transport.unicast.lowlatency); a peer in the other mode is
    /// refused at the join, naming both modes.
    #[cfg_attr(feature = "cli", arg(long))]
    pub zenoh_low_latency: bool,
}

impl ZenohArgs {
    /// As the bridge crate takes them.
    pub fn options(&self) -> ZenohOptions {
        ZenohOptions {
            config: self.zenoh_config.clone(),
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            low_latency: self.zenoh_low_latency,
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
    /// The plant FMU (default: quadcopter.fmu in the `fmu` folder beside the executable's folder,
    /// i.e. target/fmu/ for target/release/pida, packaged from the libfmu.so built beside the
    /// executable when missing or older than it; with neither, an error that says to run
    /// scripts/fmu.sh).
    #[cfg_attr(feature = "cli", arg(long, value_name = "FMU"))]
    pub fmu: Option<PathBuf>,
    /// Run config (TOML, an `[fmu]` table) mapping another FMU's variables to the protocol's signals.
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    pub run_config: Option<PathBuf>,
    /// An FMU (FMI 2.0 or 3.0 Co-Simulation) as the controller instead of ours: one of ours
    /// (`pida fmu --component controller`) or another tool's, its variables found by
    /// --component-config.
    #[cfg_attr(feature = "cli", arg(long, value_name = "FMU"))]
    pub controller_fmu: Option<PathBuf>,
    /// An FMU as the estimator instead of ours (`pida fmu --component estimator`, or another
    /// tool's).
    #[cfg_attr(feature = "cli", arg(long, value_name = "FMU"))]
    pub estimator_fmu: Option<PathBuf>,
    /// Which variables of --controller-fmu / --estimator-fmu carry which signals (TOML: a
    /// `[controller]` and/or `[estimator]` table, docs/fmi-components.md); default: our own
    /// component FMUs' names.
    #[cfg_attr(feature = "cli", arg(long, value_name = "MAP.toml"))]
    pub component_config: Option<PathBuf>,
    /// The order of the components within a period: sequential (y_k → x̂_k → u_k, our lockstep)
    /// or jacobi (every component steps on the others' outputs at t_k, as libcosim and FMPy's SSP
    /// runner do: x̂ and u each one period late). In process and over zenoh alike (the same bytes);
    /// over zenoh every peer must declare it at its join, and a peer that dies ends the run.
    #[cfg_attr(
        feature = "cli",
        arg(long, default_value = "sequential", value_name = "sequential|jacobi")
    )]
    pub schedule: sim::Schedule,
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
            controller_fmu: None,
            estimator_fmu: None,
            component_config: None,
            schedule: sim::Schedule::Sequential,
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
            low_latency: self.zenoh.options().is_low_latency()?,
        })
    }

    /// The component FMUs of the run, with their mapping (checked at load).
    pub fn component_fmus(&self) -> Result<crate::fmu_component::ComponentFmus> {
        let map = match &self.component_config {
            Some(p) => crate::fmu_component::ComponentMap::load(p)?,
            None => crate::fmu_component::ComponentMap::default(),
        };
        for p in [&self.controller_fmu, &self.estimator_fmu].into_iter().flatten() {
            if !p.exists() {
                bail!("component FMU {} not found", p.display());
            }
        }
        Ok(crate::fmu_component::ComponentFmus {
            controller: self.controller_fmu.clone(),
            estimator: self.estimator_fmu.clone(),
            map,
            // The coordinator's own bound on any reply bounds each call of another tool's FMU.
            call_timeout: Some(Duration::from_secs_f64(self.timeout.max(0.001))),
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
    let mut setup = setup(scenario, gains, seed, estimator);
    setup.schedule = args.schedule;
    let record = args.record.as_deref();
    let fmus = args.component_fmus()?;
    let mut popts = PeerOptions::new(&copts.run, "in-process");
    popts.timeout = copts.timeout;
    popts.startup_timeout = copts.startup_timeout;
    popts.checkpoint_every = args.checkpoint_every;
    popts.low_latency = copts.low_latency;
    if args.external_peers {
        eprintln!(
            "bridge: run `{}`, zenoh id {}, waiting up to {:?} for {}",
            copts.run,
            session.zid(),
            copts.startup_timeout,
            match (&fmus.estimator, &fmus.controller) {
                (None, None) => "an estimator and a controller",
                (Some(_), None) => "a controller (the estimator is the FMU this process hosts)",
                (None, Some(_)) => "an estimator (the controller is the FMU this process hosts)",
                (Some(_), Some(_)) => "nobody (both components are FMUs this process hosts)",
            }
        );
        // The component FMUs given are served by this process, as peers of its own session.
        return std::thread::scope(|scope| {
            let mut peers = Vec::new();
            if fmus.estimator.is_some() {
                let (s1, o1, f1) = (session.clone(), popts.clone(), fmus.clone());
                peers.push(scope.spawn(move || {
                    bridge::serve_estimator(&s1, &o1, move |s: &Setup| {
                        crate::fmu_component::AnyEstimator::new(&s.scenario, s.seed, s.estimator, &f1)
                            .map_err(|e| -> bridge::BuildError { e.to_string().into() })
                    })
                }));
            }
            if fmus.controller.is_some() {
                let (s2, o2, f2) = (session.clone(), popts.clone(), fmus.clone());
                peers.push(scope.spawn(move || {
                    bridge::serve_controller(&s2, &o2, move |s: &Setup| {
                        crate::fmu_component::AnyController::new(
                            &s.scenario,
                            &s.gains,
                            s.estimator,
                            &f2,
                            false,
                        )
                        .map_err(|e| -> bridge::BuildError { e.to_string().into() })
                    })
                }));
            }
            let report = coordinate(&session, &fmu_path, &mapping, &setup, &copts, record, on_sample);
            if report.is_err() {
                popts.cancel.store(true, std::sync::atomic::Ordering::Release);
            }
            for p in peers {
                let _ = p.join();
            }
            Ok((report?, None))
        });
    }
    let (report, peers) = std::thread::scope(|scope| {
        let (s1, o1) = (session.clone(), popts.clone());
        let f1 = fmus.clone();
        let est = scope.spawn(move || {
            bridge::serve_estimator(&s1, &o1, move |s: &Setup| {
                crate::fmu_component::AnyEstimator::new(&s.scenario, s.seed, s.estimator, &f1)
                    .map_err(|e| -> bridge::BuildError { e.to_string().into() })
            })
        });
        let (s2, o2) = (session.clone(), popts.clone());
        let f2 = fmus.clone();
        let ctl = scope.spawn(move || {
            bridge::serve_controller(&s2, &o2, move |s: &Setup| {
                crate::fmu_component::AnyController::new(&s.scenario, &s.gains, s.estimator, &f2, false)
                    .map_err(|e| -> bridge::BuildError { e.to_string().into() })
            })
        });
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

//! `pida tune --transport zenoh`: the tuner as a lockstep peer. It joins the run as `tuner`, reads
//! the controller peer's parameters (names, values, bounds) over `pida/<run>/params`, and for every
//! SDSA candidate sets them, asks the coordinator for an episode (the FMU restored to its initial
//! state with fmi2SetFMUstate, the peers reset) and scores the episode's telemetry with the same
//! objective the in-process tuner uses. Any controller peer that serves the parameter key can be
//! tuned this way, ours or an external one (the Python controller of examples/python).
//!
//! Every episode replays the scenario's own seed (restoring the FMU state restores its noise
//! generator), so the objective is deterministic: SDSA's per-candidate seeds are not used.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crate::{Context, Result, bail, msg};
use bridge::protocol::ParamSpec;
use bridge::tuning::Tuner;
use bridge::{CoordinatorOptions, PeerOptions};
use controller::ControllerGains;
use plant::{State, StateVector};
use scenario::Scenario;
use sim::tuning::{Bounds, StepTrace, TuningProblem, names_of, with_values};
use tuner::{Objective, Sdsa, SdsaConfig};

use crate::lockstep::{LineupFactory, LockstepArgs, make_estimator, secs};
use crate::tune::TuneArgs;

/// The controller peer's parameters as an objective: one lockstep episode per evaluation.
struct TuningRun<'a> {
    tuner: Mutex<Tuner>,
    specs: Vec<ParamSpec>,
    problem: &'a TuningProblem,
    /// The first failure (a peer died, a refusal): the search stops and the run reports it.
    error: Mutex<Option<String>>,
}

impl TuningRun<'_> {
    fn episode(&self, x: &[f64]) -> Result<f64, String> {
        let mut tuner = self.tuner.lock().map_err(|_| "tuner state poisoned".to_owned())?;
        let values: BTreeMap<String, f64> = self
            .specs
            .iter()
            .map(|s| s.name.clone())
            .zip(x.iter().copied())
            .collect();
        tuner.set(values).map_err(|e| e.to_string())?;
        let ep = tuner.episode().map_err(|e| e.to_string())?;
        let mut trace = StepTrace::with_capacity(ep.records.len());
        for r in &ep.records {
            let truth = r
                .truth
                .ok_or_else(|| format!("episode {}: step {} without the true state", ep.episode, r.k))?;
            let state = State {
                x: StateVector::from_column_slice(&truth),
            };
            trace.push(r.t, &state, r.saturated.unwrap_or(false));
        }
        trace.diverged = !ep.completed();
        Ok(self.problem.score(&trace))
    }

    fn failed(&self) -> bool {
        self.error.lock().map(|e| e.is_some()).unwrap_or(true)
    }
}

impl Objective for TuningRun<'_> {
    fn dim(&self) -> usize {
        self.specs.len()
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (
            self.specs.iter().map(|s| s.lo).collect(),
            self.specs.iter().map(|s| s.hi).collect(),
        )
    }
    fn eval(&self, x: &[f64], _seed: u64) -> f64 {
        if self.failed() {
            return f64::MAX;
        }
        match self.episode(x) {
            Ok(f) => f,
            Err(e) => {
                if let Ok(mut g) = self.error.lock() {
                    g.get_or_insert(e);
                }
                f64::MAX
            }
        }
    }
    /// One plant, one controller: the candidates fly one after the other.
    fn eval_batch(&self, jobs: &[(&[f64], u64)]) -> Vec<f64> {
        jobs.iter().map(|(x, seed)| self.eval(x, *seed)).collect()
    }
}

/// What the search found.
struct Found {
    specs: Vec<ParamSpec>,
    best: Vec<f64>,
    best_f: f64,
    initial_f: f64,
    sdsa: Sdsa,
    episodes: u64,
    secs: f64,
    /// What was scored: the scenario and gains of the bridge's setup.
    problem: TuningProblem,
    /// The run's seed (every episode replays it).
    seed: u64,
}

/// Runs the lockstep tuning: coordinator, our estimator and controller (unless external) on this
/// process's zenoh session, the tuner on this thread; with `--external-bridge` only the tuner, which
/// joins a `pida bridge --episodes` elsewhere.
pub fn run(
    a: &TuneArgs,
    scenario: &Scenario,
    bounds: Bounds,
    start: &ControllerGains,
    stop: &AtomicBool,
) -> Result<()> {
    if a.workers.is_some() || a.resume {
        bail!(
            "--transport zenoh tunes one controller peer episode by episode: --workers and --resume do not apply"
        );
    }
    let run_id = a
        .run_id
        .clone()
        .unwrap_or_else(|| format!("tune-{}", std::process::id()));
    bridge::protocol::check_run_id(&run_id).map_err(crate::Error::msg)?;
    let largs = LockstepArgs {
        fmu: a.fmu.clone(),
        ..Default::default()
    };
    let (fmu_path, mapping) = largs.plant()?;
    let copts = CoordinatorOptions {
        run: run_id.clone(),
        timeout: secs("--timeout", a.timeout)?,
        startup_timeout: secs("--startup-timeout", a.startup_timeout)?,
        telemetry: true,
        episodes: true,
        cancel: std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false)),
        encoding: bridge::protocol::Encoding::Json,
        // Episodes are not continued across a peer's death.
        grace: Duration::ZERO,
        low_latency: a.zenoh.options().is_low_latency()?,
    };
    let episode_timeout = secs("--episode-timeout", a.episode_timeout)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    if a.external_bridge {
        if a.run_id.is_none() {
            bail!("--external-bridge needs --run-id: the tuner joins the bridge's run by it");
        }
        let session = a.zenoh.options().open()?;
        let mut topts = PeerOptions::new(&run_id, "tuner");
        topts.timeout = copts.timeout;
        topts.startup_timeout = copts.startup_timeout;
        println!(
            "tuning over zenoh: joining run `{run_id}` (zenoh id {})",
            session.zid()
        );
        let found = search(&session, &topts, episode_timeout, scenario, a, stop)?;
        return write_outputs(a, start, &found, None);
    }
    let setup = crate::lockstep::setup(scenario, start, scenario.seed, a.estimator);
    let session = a.zenoh.options().open()?;
    let mut popts = PeerOptions::new(&run_id, "in-process");
    popts.timeout = copts.timeout;
    popts.startup_timeout = copts.startup_timeout;
    popts.low_latency = copts.low_latency;
    let mut topts = popts.clone();
    topts.name = "tuner".into();
    println!(
        "tuning over zenoh: run `{run_id}`, zenoh id {}; controller {}, estimator {} ({})",
        session.zid(),
        if a.external_controller {
            "external"
        } else {
            "ours (PIDA)"
        },
        if a.external_estimator { "external" } else { "ours" },
        a.estimator.name()
    );
    let (coord, peers, found) = std::thread::scope(|scope| {
        let (s0, cancel) = (session.clone(), popts.cancel.clone());
        let (fmu_path, mapping, setup, copts) = (&fmu_path, &mapping, &setup, &copts);
        let coord = scope.spawn(move || {
            let r = bridge::coordinate(&s0, fmu_path, mapping, setup, copts, |_| {});
            if r.is_err() {
                cancel.store(true, Ordering::Release);
            }
            r
        });
        let est = (!a.external_estimator).then(|| {
            let (s, o) = (session.clone(), popts.clone());
            scope.spawn(move || bridge::serve_estimator(&s, &o, make_estimator))
        });
        let ctl = (!a.external_controller).then(|| {
            let (s, o, b) = (session.clone(), popts.clone(), bounds.clone());
            scope.spawn(move || bridge::serve_tunable_controller(&s, &o, LineupFactory::new(b, None)))
        });
        let found = search(&session, &topts, episode_timeout, scenario, a, stop);
        if found.is_err() {
            popts.cancel.store(true, Ordering::Release);
        }
        let peers: Vec<_> = [est, ctl].into_iter().flatten().map(|h| h.join()).collect();
        (coord.join(), peers, found)
    });
    let report = match coord {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => {
            return Err(msg!("coordinator: {e}"))
                .context(found.err().map(|e| e.to_string()).unwrap_or_default());
        }
        Err(_) => bail!("the coordinator thread panicked"),
    };
    let found = found?;
    for p in peers {
        match p {
            Ok(Ok(_)) => {}
            Ok(Err(e)) => bail!("after the tuning: {e}"),
            Err(_) => bail!("a peer thread panicked"),
        }
    }
    write_outputs(a, start, &found, Some(&report))
}

/// `pida bridge --episodes`: the coordinator alone in episode mode, for a tuner elsewhere.
pub fn bridge_episodes(setup: &bridge::Setup, args: &LockstepArgs) -> Result<()> {
    if args.record.is_some() {
        bail!("--record keeps one run's messages for `pida replay`: not with --episodes");
    }
    if args.output.mcap.is_some() {
        bail!(
            "--mcap writes one flight: with --episodes the tuner keeps the episodes (watch them with --live)"
        );
    }
    let (fmu_path, mapping) = args.plant()?;
    let mut copts = args.coordinator(&setup.scenario.name)?;
    copts.episodes = true;
    let session = args.zenoh.options().open()?;
    eprintln!(
        "bridge: run `{}` in episode mode, zenoh id {}, waiting up to {:?} for an estimator and a controller",
        copts.run,
        session.zid(),
        copts.startup_timeout
    );
    let view = args
        .output
        .view
        .start(false, copts.startup_timeout, &args.cancel)?;
    let (live, period) = (view.as_ref(), setup.scenario.period);
    let r = bridge::coordinate(&session, &fmu_path, &mapping, setup, &copts, |s| {
        if let Some(l) = live {
            let f = crate::mcap_out::Frame::of(s);
            l.offer(f, f.ns(period));
        }
    })?;
    crate::live::report(live);
    println!(
        "bridge: run `{}`: {} episodes, {} samples in {:.1} s; peers {:?}; refused {}",
        r.run,
        r.episodes,
        r.samples,
        r.wall.as_secs_f64(),
        r.peers,
        r.rejected
    );
    Ok(())
}

/// The tuner's part: join, read the parameters, run SDSA over episodes, finish the run.
fn search(
    session: &zenoh::Session,
    opts: &PeerOptions,
    episode_timeout: Duration,
    scenario: &Scenario,
    a: &TuneArgs,
    stop: &AtomicBool,
) -> Result<Found> {
    // The live view: the episodes from the telemetry (a subscriber of this process beside the
    // tuner's), the progress from SDSA.
    let view = a.view.start(true, opts.startup_timeout, &a.cancel)?;
    let _feed = view
        .as_ref()
        .map(|l| crate::observe::feed_live(session, &opts.run, l))
        .transpose()?;
    let tuner = Tuner::join(session, opts, episode_timeout)?;
    // Scored on what the bridge flies, which must be the scenario asked for.
    let setup = tuner.setup().clone();
    if setup.scenario.name != scenario.name {
        bail!(
            "run `{}` flies scenario `{}`, not `{}`",
            opts.run,
            setup.scenario.name,
            scenario.name
        );
    }
    let problem = TuningProblem {
        scenario: setup.scenario.clone(),
        extra: Vec::new(),
        weights: crate::tune::load_weights(a.weights.as_deref())?,
        base: setup.gains.clone(),
        bounds: crate::peers::load_bounds(a.bounds.as_deref())?,
        kind: a.objective,
        estimator: setup.estimator,
    };
    let problem = &problem;
    let specs = tuner.describe()?;
    if specs.is_empty() {
        bail!("the controller of run `{}` has no tunable parameters", opts.run);
    }
    for s in &specs {
        if !(s.lo.is_finite() && s.hi.is_finite() && s.lo <= s.hi && s.value.is_finite()) {
            bail!(
                "the controller's parameter `{}` has value {} and bounds [{}, {}]: not a box",
                s.name,
                s.value,
                s.lo,
                s.hi
            );
        }
    }
    println!(
        "controller parameters: {}",
        specs
            .iter()
            .map(|s| format!("{} = {} in [{}, {}]", s.name, s.value, s.lo, s.hi))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let obj = TuningRun {
        tuner: Mutex::new(tuner),
        specs: specs.clone(),
        problem,
        error: Mutex::new(None),
    };
    let x0: Vec<f64> = specs.iter().map(|s| s.value.clamp(s.lo, s.hi)).collect();
    let started = std::time::Instant::now();
    let mut sdsa = Sdsa::new(
        &obj,
        SdsaConfig {
            max_iterations: a.iters,
            inner: a.sdsa_inner,
            ..SdsaConfig::default()
        },
        Some(&x0),
        a.seed,
    );
    let pb = crate::tune::progress_bar(a.iters);
    sdsa.run(
        &obj,
        |s| {
            pb.set_position(s.iteration as u64);
            pb.set_message(format!("{:.4}", s.best().1));
            view.as_ref()
                .inspect(|l| l.tuning(s.iteration, s.evaluations, s.best().1));
        },
        || stop.load(Ordering::SeqCst) || obj.failed(),
    );
    pb.finish();
    crate::live::report(view.as_ref());
    if let Some(e) = obj.error.lock().map_err(|_| msg!("tuner state poisoned"))?.take() {
        bail!(
            "tuning over zenoh failed after {} evaluations: {e}",
            sdsa.evaluations
        );
    }
    let (best, best_f) = sdsa.best();
    let best = best.to_vec();
    let initial_f = sdsa.history_evaluation.first().copied().unwrap_or(f64::NAN);
    let tuner = obj.tuner.into_inner().map_err(|_| msg!("tuner state poisoned"))?;
    // Leave the controller holding the best parameters, then end the run.
    tuner.set(
        specs
            .iter()
            .map(|s| s.name.clone())
            .zip(best.iter().copied())
            .collect(),
    )?;
    tuner.finish()?;
    Ok(Found {
        specs,
        best,
        best_f,
        initial_f,
        episodes: sdsa.evaluations,
        sdsa,
        secs: started.elapsed().as_secs_f64(),
        problem: TuningProblem {
            scenario: problem.scenario.clone(),
            extra: Vec::new(),
            weights: problem.weights,
            base: problem.base.clone(),
            bounds: problem.bounds.clone(),
            kind: problem.kind,
            estimator: problem.estimator,
        },
        seed: setup.seed,
    })
}

fn write_outputs(
    a: &TuneArgs,
    start: &ControllerGains,
    f: &Found,
    report: Option<&bridge::Report>,
) -> Result<()> {
    let (problem, scenario) = (&f.problem, &f.problem.scenario);
    let tuned: BTreeMap<&str, f64> = f
        .specs
        .iter()
        .map(|s| s.name.as_str())
        .zip(f.best.iter().copied())
        .collect();
    let path = a.out.join("tuned.json");
    crate::write_atomic(&path, serde_json::to_string_pretty(&tuned)?)?;
    let mut csv = String::from("iteration,best objective\n");
    for (i, v) in f.sdsa.history_iteration.iter().enumerate() {
        let _ = writeln!(csv, "{},{v}", i + 1);
    }
    crate::write_atomic(&a.out.join("convergence.csv"), csv)?;
    let mut csv = String::from("evaluation,best objective\n");
    for (i, v) in f.sdsa.history_evaluation.iter().enumerate() {
        let _ = writeln!(csv, "{},{v}", i + 1);
    }
    crate::write_atomic(&a.out.join("convergence_evaluations.csv"), csv)?;
    let bridge = match report {
        Some(r) => format!("run `{}`, {} samples, FMU {}", r.run, r.samples, r.guid),
        None => "external bridge".to_owned(),
    };
    let mut table = format!(
        "Tuned over zenoh ({bridge}; {} iterations, {} episodes in {:.1} s, {:.1} episodes/s).\n\n\
         Objective of the controller's own parameters: {}\nBest objective: {}\n",
        f.sdsa.iteration,
        f.episodes,
        f.secs,
        f.episodes as f64 / f.secs.max(1e-9),
        f.initial_f,
        f.best_f
    );
    // Our PIDA controller: the tuned gains as a gains file, and the in-process objective of the same
    // gains on the same seed, which must be the same number.
    let names: Vec<&str> = f.specs.iter().map(|s| s.name.as_str()).collect();
    if names
        == names_of(start, &problem.bounds)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>()
    {
        let gains = with_values(start, &problem.bounds, &f.best);
        let text = format!(
            "# Tuned by `pida tune {} --transport zenoh` (SDSA, {} iterations, seed {}, objective {:?}, estimator {}).\n# Best objective {}.\n{}",
            scenario.name,
            f.sdsa.iteration,
            a.seed,
            a.objective,
            a.estimator.name(),
            f.best_f,
            gains.to_toml_string()
        );
        crate::write_atomic(&a.out.join("tuned.toml"), text)?;
        let direct = problem.cost(&gains, f.seed);
        let _ = writeln!(
            table,
            "In-process objective of the tuned gains on seed {}: {direct} ({})",
            f.seed,
            if direct.to_bits() == f.best_f.to_bits() {
                "identical"
            } else {
                "DIFFERS"
            }
        );
    }
    table.push_str("\n| parameter | start | tuned | bounds |\n|---|---|---|---|\n");
    for (s, t) in f.specs.iter().zip(&f.best) {
        let _ = writeln!(table, "| {} | {} | {t} | [{}, {}] |", s.name, s.value, s.lo, s.hi);
    }
    println!("{table}");
    crate::write_atomic(&a.out.join("tune_metrics.md"), &table)?;
    println!("tuned parameters: {}", a.out.join("tuned.json").display());
    Ok(())
}

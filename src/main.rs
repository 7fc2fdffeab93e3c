//! # pida: the command line of pida-cosim
//!
//! Job: turn scenario and gains files into runs and results folders. It is the only place that wires
//! the algorithm crates, the bridge and the FMU packaging together, and the only place that uses
//! `anyhow`.
//!
//! May depend on: every workspace crate. Nothing depends on it.

mod bench;
mod bench_estimators;
mod bench_handover;
mod bench_live;
mod bench_lockstep;
mod bench_soak;
mod claims;
mod interrupt;
mod live;
mod lockstep;
mod mcap_out;
mod observe;
mod output;
mod paper;
mod plots;
mod run;
mod stability;
mod sweep;
mod tune;
mod tune_zenoh;
mod worker;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use controller::{ControllerGains, ControllerKind};
use scenario::{BUILTIN, Scenario};
use sim::EstimatorKind;
use sim::report::RunMetrics;

/// Co-simulation of the PIDA quadcopter flight stack.
#[derive(Parser)]
#[command(name = "pida", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the paper's experiments (hover, disturbance, step, spiral, the missing-measurement
    /// sweep) and ours; write every figure of the paper (fig02…fig12), ours, the metrics and the
    /// claims table (paper.md) into one folder.
    Paper(paper::PaperArgs),
    /// Package the plant as an FMU: FMI 2.0 Co-Simulation and Model Exchange (`--fmi 2`, the
    /// default) or FMI 3.0 Co-Simulation (`--fmi 3`), from the same library
    /// (`cargo build --release -p fmu` first, or use scripts/fmu.sh which does both).
    Fmu {
        /// The built cdylib (default: libfmu.so next to this executable).
        #[arg(long)]
        lib: Option<PathBuf>,
        /// The archive to write (default: quadcopter.fmu, or quadcopter-fmi3.fmu with --fmi 3).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The FMI version: 2 or 3.
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
        fmi: u8,
        /// Write instead the fmi-cross-check layouts under DIR, fmus/2.0/cs/linux64/… and
        /// fmus/3.0/cs/x86_64-linux/… (pida-cosim/<version>/quadcopter/), each with the FMU, an input
        /// signal, the reference result produced by running the FMU, the experiment (_ref.opt) and a
        /// ReadMe.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "fmi"])]
        cross_check: Option<PathBuf>,
    },
    /// Linearise about hover (or a state file), and report closed-loop eigenvalues, per-channel margins
    /// and the Lyapunov certificate AᵀP + PA = −I.
    Stability {
        /// Gains file of any controller (default: the shipped gains of --controller: the paper's for pida, gains/<controller>-tuned.toml for cascade and se3).
        #[arg(long)]
        gains: Option<PathBuf>,
        /// The controller: pida (default, the paper's gains), cascade, se3.
        #[arg(long)]
        controller: Option<ControllerKind>,
        /// `hover` (50 m, level) or a TOML file with an `[initial]`-style state (position, altitude,
        /// attitude_deg, body_velocity, body_rates).
        #[arg(long, default_value = "hover")]
        at: String,
        /// Folder for stability.json (created if missing).
        #[arg(long, default_value = "results")]
        out: PathBuf,
    },
    /// Fly scenarios: built-in names (hover, disturbance, step, spiral) or TOML files.
    Fly {
        /// Scenario names or files.
        scenarios: Vec<String>,
        /// Fly all four built-in experiments.
        #[arg(long)]
        all: bool,
        /// Gains file of any controller (default: the shipped gains of --controller: the paper's for pida, gains/<controller>-tuned.toml for cascade and se3).
        #[arg(long)]
        gains: Option<PathBuf>,
        /// The controller: pida (default, with the paper's gains), cascade, se3.
        #[arg(long)]
        controller: Option<ControllerKind>,
        /// Seed for every random draw (default: the scenario's own seed).
        #[arg(long)]
        seed: Option<u64>,
        /// The estimator between the sensors and the controller: none, kf, ekf, pf, gf, gf-params.
        #[arg(long, default_value = "none")]
        estimator: EstimatorKind,
        /// Results folder (created if missing).
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Transport and zenoh options.
        #[command(flatten)]
        lockstep: lockstep::LockstepArgs,
    },
    /// Host the plant FMU and coordinate one lockstep run whose estimator and controller are zenoh
    /// peers elsewhere (`pida peer`, a Python peer, another machine). Writes what `fly` writes.
    Bridge {
        /// Scenario name or file.
        scenario: String,
        /// Gains file handed to the controller (default: the shipped gains of --controller: the paper's for pida, gains/<controller>-tuned.toml for cascade and se3).
        #[arg(long)]
        gains: Option<PathBuf>,
        /// The controller the run asks for: pida (default, the paper's gains), cascade, se3.
        #[arg(long)]
        controller: Option<ControllerKind>,
        /// Seed for every random draw (default: the scenario's own seed).
        #[arg(long)]
        seed: Option<u64>,
        /// The estimator the estimator peer is asked to run: none, kf, ekf, pf, gf, gf-params.
        #[arg(long, default_value = "none")]
        estimator: EstimatorKind,
        /// Results folder (created if missing).
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// FMU, time-outs and zenoh options (--transport is ignored: always zenoh).
        #[command(flatten)]
        lockstep: lockstep::LockstepArgs,
        /// Episode mode: after the start-up, run one episode per request of a tuner
        /// (`pida tune --transport zenoh --external-bridge`), restoring the FMU state each time.
        #[arg(long)]
        episodes: bool,
    },
    /// Serve one component (estimator or controller) of a lockstep run as a zenoh peer.
    Peer(lockstep::PeerArgs),
    /// Swap a running run's controller: this process joins as a standby, asks for the swap at
    /// `--at` (simulation time), takes the role there (with the old one's state when it runs the
    /// same controller), and serves it to the end.
    Swap(lockstep::SwapArgs),
    /// Watch a running run from anywhere on the zenoh network: its telemetry as MCAP (--mcap) and/or
    /// live (--live); marked partial when started mid-run.
    Observe(observe::ObserveArgs),
    /// Serve tuning evaluations to `pida tune --workers` over zenoh (until Ctrl-C).
    Worker(worker::WorkerArgs),
    /// Feed a recording's inputs to a live component and report the first step where its outputs
    /// differ from the recorded ones (or "identical, N steps").
    Replay(lockstep::ReplayArgs),
    /// The far end of `pida bench lockstep`'s raw round trip (echoes pings).
    #[command(hide = true)]
    BenchPong {
        /// Endpoint to listen on.
        #[arg(long)]
        listen: String,
        /// Key namespace.
        #[arg(long)]
        run_id: String,
        /// Pings to answer before leaving.
        #[arg(long)]
        rounds: usize,
    },
    /// Tune any controller's gains (PIDA, cascade, SE(3)) with SDSA on one or more scenarios, in
    /// process or over zenoh workers (Ctrl-C writes a checkpoint; --resume continues it).
    Tune(tune::TuneArgs),
    /// Benchmarks: `estimators`, `tuners`, `lockstep`, `controllers`, `soak`, `handover`, `live`.
    Bench {
        /// What to benchmark.
        what: BenchWhat,
        /// Folder for the JSON (created if missing).
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// `controllers`, `estimators`: seeds 1..=N per row.
        #[arg(long, default_value_t = 5)]
        seeds: u64,
        /// `soak`: steps of the run (the spiral, lengthened).
        #[arg(long, default_value_t = 1_000_000)]
        steps: u64,
        /// `handover`: how many kills (and replacements) to time.
        #[arg(long, default_value_t = 10)]
        kills: usize,
        /// `live`: flights with and without the viewer, alternated (medians).
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// `estimators`: the estimators of the in-loop grid (comma-separated).
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "none,kf,ekf,ekf-params,ekf-classic,pf,gf,gf-params"
        )]
        estimators: Vec<sim::EstimatorKind>,
        /// `estimators`: the controllers of the in-loop grid (pida-tuned, cascade, se3; the tuned gains).
        #[arg(long, value_delimiter = ',', default_value = "pida-tuned,cascade,se3")]
        controllers: Vec<String>,
        /// `estimators`: the axes of the in-loop grid: scenarios (step, spiral, step-payload,
        /// step_dropout), latency (step at 0/20/50/100 ms), mass (step, plant ±0.5/1/2/5/15 % off).
        #[arg(long, value_delimiter = ',', default_value = "scenarios,latency,mass")]
        axes: Vec<String>,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum BenchWhat {
    /// Every estimator on UNGM (50 runs), then in the loop: every estimator × {step, spiral,
    /// step-payload, step_dropout, latency 0/20/50/100 ms, model mass ±0.5/1/2/5/15 %} ×
    /// controllers × seeds 1..=--seeds, against the truth and its own σ (NEES).
    Estimators,
    /// SDSA, Nelder-Mead, CMA-ES and random search on Sphere, Rosenbrock, Rastrigin and Ackley.
    Tuners,
    /// The 60 s spiral over zenoh (one process; three processes pinned and unpinned) against
    /// zenoh's raw round trip.
    Lockstep,
    /// Every controller × {step, spiral, hold-disturbance, hold-noise} × estimator {none, ekf, gf}.
    Controllers,
    /// Three processes over TCP for --steps steps with a rogue publishing garbage on every key at
    /// 1 kHz: CSV against the in-process run, refusals, RSS of each process at start and end.
    Soak,
    /// Checkpoints' cost per step (one process, GF, every 1,000 steps against never) and the pause
    /// of --kills handovers (three processes, the controller killed at a different step each time,
    /// every CSV checked against the in-process run).
    Handover,
    /// The step time with the live view and one viewer connected against without (the 60 s
    /// spiral with the GF, in process and over zenoh), samples checked identical.
    Live,
}

fn main() -> std::process::ExitCode {
    // zenoh tells refused connections (authentication, TLS, access control) only in its log.
    bridge::net::install_diagnostics();
    match run_cli(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}` prints the whole context chain on one line; no backtrace noise for user errors.
            eprintln!("error: {e:#}");
            if e.downcast_ref::<interrupt::Interrupted>().is_some() || interrupt::requested() {
                std::process::ExitCode::from(interrupt::EXIT_CODE)
            } else {
                std::process::ExitCode::FAILURE
            }
        }
    }
}

/// A temporary name beside `path` that keeps its extension (`step.tmp-123.csv`: plotters picks the
/// image format from it), unique to this process.
pub(crate) fn temporary_beside(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(|| "out".into(), |s| s.to_string_lossy().into_owned());
    let name = match path.extension() {
        Some(ext) => format!("{stem}.tmp-{}.{}", std::process::id(), ext.to_string_lossy()),
        None => format!("{stem}.tmp-{}", std::process::id()),
    };
    path.with_file_name(name)
}

/// The one atomic write of every whole result file (CSV, JSON, Markdown, figures, the packaged FMU):
/// `write` fills a temporary file beside `path` ([`temporary_beside`]), which is renamed into place
/// when it succeeded and removed when not, so that a reader never sees half a file and a failure
/// never destroys an earlier complete one. (The recordings and the MCAP, written while a run goes,
/// keep their temporary file open for the run and rename it the same way when it ends.)
pub(crate) fn written_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = temporary_beside(path);
    let result = write(&tmp)
        .with_context(|| format!("writing {}", tmp.display()))
        .and_then(|()| std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display())));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes `bytes` to `path` atomically ([`written_atomically`]).
pub(crate) fn write_atomic(path: &Path, bytes: impl AsRef<[u8]>) -> Result<()> {
    written_atomically(path, |tmp| Ok(std::fs::write(tmp, bytes)?))
}

/// The controller and gains a command flies: a gains file (of any controller: its `controller` key
/// says which), or the shipped gains of `kind` (default PIDA with the paper's gains; the tuned files
/// for the cascade and SE(3)). Both given: the file must be for that controller. Returns them with a label for output names.
pub(crate) fn load_controller(
    kind: Option<ControllerKind>,
    path: Option<&Path>,
) -> Result<(ControllerGains, String)> {
    match path {
        None => {
            let kind = kind.unwrap_or_default();
            let label = match kind {
                ControllerKind::Pida => "paper".to_owned(),
                k => k.name().to_owned(),
            };
            Ok((ControllerGains::shipped(kind), label))
        }
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let label = p
                .file_stem()
                .map_or_else(|| "gains".into(), |s| s.to_string_lossy().into_owned());
            let g = ControllerGains::from_toml_str(&text, &p.display().to_string())?;
            if let Some(k) = kind
                && k != g.kind()
            {
                bail!(
                    "--controller {} but {} holds gains of controller `{}`",
                    k.name(),
                    p.display(),
                    g.kind().name()
                );
            }
            Ok((g, label))
        }
    }
}

fn run_cli(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Paper(args) => paper::run(&args)?,
        Command::Stability {
            gains,
            controller,
            at,
            out,
        } => {
            let (gains, _) = load_controller(controller, gains.as_deref())?;
            stability::run(&gains, &at, &out)?;
        }
        Command::Fmu {
            lib,
            out,
            fmi,
            cross_check,
        } => {
            let lib = match lib {
                Some(l) => l,
                // Where `cargo build` puts it (beside `pida`) or, under `cargo test`, in deps.
                None => fmu_host::package::built_library().context(
                    "no built libfmu.so beside this executable: build it with `cargo build --release -p fmu` or pass --lib",
                )?,
            };
            if let Some(dir) = cross_check {
                for model in fmu_host::cross_check::write_layouts(&lib, &dir)? {
                    println!(
                        "wrote the cross-check layout {} (GUID {})",
                        model.display(),
                        fmu::xml::guid()
                    );
                }
                return Ok(());
            }
            let (version, default) = if fmi == 3 {
                (fmu_host::package::FmiVersion::Three, fmu::fmi3::xml::ARCHIVE)
            } else {
                (fmu_host::package::FmiVersion::Two, "quadcopter.fmu")
            };
            let out = out.unwrap_or_else(|| PathBuf::from(default));
            fmu_host::package::write_fmu_version(&lib, &out, version)?;
            println!("wrote {} (FMI {fmi}, GUID {})", out.display(), fmu::xml::guid());
        }
        Command::Bench {
            what,
            out,
            seeds,
            steps,
            kills,
            rounds,
            estimators,
            controllers,
            axes,
        } => match what {
            BenchWhat::Estimators => {
                bench::estimators(&out)?;
                bench_estimators::run(
                    &out,
                    &bench_estimators::Grid {
                        estimators,
                        controllers,
                        seeds,
                        axes,
                    },
                )?;
            }
            BenchWhat::Tuners => bench::tuners(&out)?,
            BenchWhat::Lockstep => bench_lockstep::run(&out)?,
            BenchWhat::Controllers => bench::controllers(&out, seeds)?,
            BenchWhat::Soak => bench_soak::run(&out, steps)?,
            BenchWhat::Handover => bench_handover::run(&out, kills)?,
            BenchWhat::Live => bench_live::run(&out, rounds)?,
        },
        Command::BenchPong {
            listen,
            run_id,
            rounds,
        } => bench_lockstep::pong(&listen, &run_id, rounds)?,
        Command::Tune(args) => tune::run(args)?,
        Command::Peer(args) => lockstep::peer(&args)?,
        Command::Swap(args) => lockstep::swap(&args)?,
        Command::Replay(args) => lockstep::replay(&args)?,
        Command::Observe(args) => observe::run(&args)?,
        Command::Worker(args) => worker::worker(&args)?,
        Command::Bridge {
            scenario,
            gains,
            controller,
            seed,
            estimator,
            out,
            mut lockstep,
            episodes,
        } => {
            let (gains, label) = load_controller(controller, gains.as_deref())?;
            if lockstep.run_id.is_none() {
                bail!("pida bridge needs --run-id: the peers join by it");
            }
            lockstep.transport = lockstep::Transport::Zenoh;
            lockstep.external_peers = true;
            if episodes {
                let sc = scenario::Scenario::load(&scenario)?;
                let setup = lockstep::setup(&sc, &gains, seed.unwrap_or(sc.seed), estimator);
                return tune_zenoh::bridge_episodes(&setup, &lockstep);
            }
            let who = Who::new(&gains, &label);
            fly_and_report(&[scenario], who, seed, &out, estimator, &lockstep)?;
        }
        Command::Fly {
            scenarios,
            all,
            gains,
            controller,
            seed,
            estimator,
            out,
            lockstep,
        } => {
            let (gains, label) = load_controller(controller, gains.as_deref())?;
            let names: Vec<String> = if all {
                BUILTIN.iter().map(|(n, _)| (*n).to_owned()).collect()
            } else if scenarios.is_empty() {
                bail!("name a scenario (hover, disturbance, step, spiral or a TOML file), or pass --all");
            } else {
                scenarios
            };
            let who = Who::new(&gains, &label);
            fly_and_report(&names, who, seed, &out, estimator, &lockstep)?;
        }
    }
    Ok(())
}

/// `<name>_overlay_<tag>.png` of `runs`, and for the spiral also the 2D trajectory overlay.
fn overlay_figures(
    out: &Path,
    name: &str,
    tag: &str,
    title: &str,
    runs: &[(&str, &[sim::Sample])],
) -> Result<Vec<PathBuf>> {
    let f = out.join(format!("{name}_overlay_{tag}.png"));
    plots::overlay(&f, &format!("{name}: {title}"), runs)?;
    let mut files = vec![f];
    if name == "spiral" {
        let f = out.join(format!("spiral_overlay_{tag}_trajectory.png"));
        plots::trajectory_overlay(&f, &format!("spiral: 2D trajectory, {title}"), runs)?;
        files.push(f);
    }
    Ok(files)
}

/// Who flies: the gains, their label (metrics, output names), and an optional tag for output names.
#[derive(Clone, Copy)]
struct Who<'a> {
    gains: &'a ControllerGains,
    label: &'a str,
    tag: Option<&'a str>,
}

impl<'a> Who<'a> {
    fn new(gains: &'a ControllerGains, label: &'a str) -> Self {
        Self {
            gains,
            label,
            tag: None,
        }
    }
}

/// The samples of the flights a caller asked [`fly_many`] to keep, by scenario name.
type Kept = std::collections::HashMap<String, Vec<sim::Sample>>;

/// Loads every scenario first (so a bad file fails before anything is written), then flies each,
/// writing its results as it lands; returns the metrics, and the samples of the scenarios in `keep`.
fn fly_many(
    names: &[String],
    who: Who<'_>,
    seed: Option<u64>,
    out: &Path,
    estimator: EstimatorKind,
    lockstep: &lockstep::LockstepArgs,
    keep: &[String],
) -> Result<(Vec<RunMetrics>, Kept)> {
    let Who { gains, label, tag } = who;
    let scenarios = names
        .iter()
        .map(|n| Scenario::load(n))
        .collect::<Result<Vec<_>, _>>()?;
    if lockstep.record.is_some() && (scenarios.len() != 1 || lockstep.transport != lockstep::Transport::Zenoh)
    {
        bail!("--record records one scenario flown over zenoh");
    }
    if lockstep.output.mcap.is_some() && scenarios.len() != 1 {
        bail!("--mcap writes one scenario's flight");
    }
    let files = lockstep.output.files();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    lockstep.output.view.start(
        false,
        lockstep::secs("--startup-timeout", lockstep.startup_timeout)?,
    )?;
    let (mut all, mut kept) = (Vec::new(), Kept::new());
    for scenario in &scenarios {
        let seed = seed.unwrap_or(scenario.seed);
        // Runs with an estimator are named after it too (step_gf.csv next to step.csv), and so are
        // runs of another controller than PIDA (spiral_se3.csv, after its gains' label) and tagged
        // runs (step_pida-tuned.csv), so that a comparison in one folder overwrites nothing.
        let base = match tag {
            Some(t) => format!("{}_{t}", scenario.name),
            None if gains.kind() == ControllerKind::Pida => scenario.name.clone(),
            None => format!("{}_{label}", scenario.name),
        };
        let (stem, variant) = match estimator {
            EstimatorKind::None => (base, label.to_owned()),
            e => (format!("{base}_{}", e.name()), format!("{label}+{}", e.name())),
        };
        let flight = run::fly(scenario, gains, &variant, seed, estimator, lockstep)?;
        let (csv_name, other) = files.csv_names(&stem);
        let csv = out.join(csv_name);
        let partial = out.join(files.csv_names(&format!("{stem}.incomplete")).0);
        let why = out.join(format!("{stem}.incomplete.txt"));
        if let sim::Outcome::Aborted(e) = &flight.end {
            // Keep what was recorded, under a name no one mistakes for a finished run. The rule for
            // an earlier complete result of the same name: it stays, whole (CSV, figures, metrics),
            // beside the incomplete one; a failure never destroys a good result.
            run::write_csv(&partial, &flight.samples, files)?;
            write_atomic(
                &why,
                format!(
                    "incomplete: {} of {} samples\n{e}\n",
                    flight.samples.len(),
                    scenario.steps() + 1
                ),
            )?;
            let kept = if csv.exists() {
                format!("; the earlier complete {} is untouched", csv.display())
            } else {
                String::new()
            };
            bail!(
                "{}: {e}; the {} samples recorded are in {} (marked incomplete){kept}",
                scenario.name,
                flight.samples.len(),
                partial.display()
            );
        }
        let _ = std::fs::remove_file(&partial);
        let _ = std::fs::remove_file(&why);
        run::write_csv(&csv, &flight.samples, files)?;
        let _ = std::fs::remove_file(out.join(other));
        let mcap = match &lockstep.output.mcap {
            Some(p) => Some(p.clone()),
            None => files.mcap_per_flight.then(|| out.join(format!("{stem}.mcap"))),
        };
        if let Some(path) = &mcap {
            let mut setup = std::collections::BTreeMap::new();
            setup.insert("scenario".to_owned(), scenario.name.clone());
            setup.insert("seed".to_owned(), seed.to_string());
            setup.insert("controller".to_owned(), variant.clone());
            setup.insert("estimator".to_owned(), estimator.name().to_owned());
            setup.insert("period_s".to_owned(), scenario.period.to_string());
            setup.insert("csv".to_owned(), csv.display().to_string());
            setup.insert("every".to_owned(), files.every.to_string());
            if let Some(r) = &flight.lockstep {
                setup.insert("fmu_guid".to_owned(), r.guid.clone());
                setup.insert("run".to_owned(), r.run.clone());
            }
            mcap_out::write(
                path,
                &flight.samples,
                scenario.period,
                (files.every, files.mcap_per_flight),
                &setup,
            )?;
        }
        let figures = plots::flight_figures(out, &stem, &stem, &flight.samples)?;
        let json = out.join(format!("{stem}_metrics.json"));
        write_atomic(&json, serde_json::to_string_pretty(&flight.metrics)?)?;
        if let Some(r) = &flight.lockstep {
            // The CSV's companion: which steps came from a replacement, and whether with the dead
            // peer's memory ("handed over without state at step k" otherwise).
            let handovers = out.join(format!("{stem}_handovers.txt"));
            if r.handovers.is_empty() {
                let _ = std::fs::remove_file(&handovers);
            } else {
                let mut text = String::new();
                for h in &r.handovers {
                    eprintln!("bridge: {}", h.line());
                    if !h.with_state {
                        text.push_str(&format!("handed over without state at step {}: ", h.k));
                    }
                    text.push_str(&h.line());
                    text.push('\n');
                }
                write_atomic(&handovers, text)?;
            }
            let summary = bench_lockstep::LockstepSummary::from(r);
            write_atomic(
                &out.join(format!("{stem}_lockstep.json")),
                serde_json::to_string_pretty(&summary)?,
            )?;
        }
        let via = match &flight.lockstep {
            Some(r) => format!(
                " (zenoh lockstep, run {}, {:.2} s wall, {} refused)",
                r.run,
                r.wall.as_secs_f64(),
                r.rejected.total()
            ),
            None => " (in-process)".to_owned(),
        };
        match &flight.end {
            sim::Outcome::Completed => println!(
                "{}: {} steps, seed {seed}{via}: {}",
                scenario.name,
                scenario.steps(),
                csv.display()
            ),
            sim::Outcome::Stopped { t, reason } => {
                println!(
                    "{}: stopped at t = {t} s ({reason}){via}; the record up to there is kept: {}",
                    scenario.name,
                    csv.display()
                )
            }
            sim::Outcome::Aborted(_) => {}
        }
        println!("  figures: {}", figures.join(", "));
        all.push(flight.metrics);
        if keep.contains(&scenario.name) {
            kept.insert(scenario.name.clone(), flight.samples);
        }
    }
    Ok((all, kept))
}

/// `pida fly` and `pida bridge`: the flights, then the metrics table of all of them.
fn fly_and_report(
    names: &[String],
    who: Who<'_>,
    seed: Option<u64>,
    out: &Path,
    estimator: EstimatorKind,
    lockstep: &lockstep::LockstepArgs,
) -> Result<()> {
    let (metrics, _) = fly_many(names, who, seed, out, estimator, lockstep, &[])?;
    write_metrics(out, &metrics)?;
    live::report();
    println!("results written to {}", out.display());
    Ok(())
}

fn write_metrics(out: &Path, metrics: &[RunMetrics]) -> Result<()> {
    let refs: Vec<&RunMetrics> = metrics.iter().collect();
    let table = run::metrics_table(&refs);
    println!("{table}");
    write_atomic(&out.join("metrics.md"), &table)?;
    write_atomic(&out.join("metrics.json"), serde_json::to_string_pretty(metrics)?)?;
    Ok(())
}

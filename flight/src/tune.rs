//! `pida tune`: SDSA on any controller's gains over one or more scenarios, with a progress bar,
//! Ctrl-C checkpoints and `--resume`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use crate::{Context, Result, bail};
use controller::{ControllerGains, ControllerKind};
use indicatif::{ProgressBar, ProgressStyle};
use scenario::{Reference, Scenario};
use serde::{Deserialize, Serialize};
use sim::EstimatorKind;
use sim::tuning::{Bounds, Provenance, TuningProblem, Weights, names_of, values_of, with_values};
use tuner::objective::ObjectiveKind;
use tuner::{Objective, Sdsa, SdsaConfig};

/// A tuning problem as it travels to `pida worker`s.
#[derive(Serialize, Deserialize)]
pub struct ProblemSpec {
    /// The first scenario.
    pub scenario: Scenario,
    /// More scenarios.
    #[serde(default)]
    pub extra: Vec<Scenario>,
    /// Their weights.
    #[serde(default)]
    pub weights: Weights,
    /// Gains the vector is applied to.
    pub base: ControllerGains,
    /// Variable bounds.
    pub bounds: Bounds,
    /// Objective.
    pub kind: ObjectiveKind,
    /// Estimator name.
    pub estimator: String,
}

impl ProblemSpec {
    fn of(p: &TuningProblem) -> Self {
        Self {
            scenario: p.scenario.clone(),
            extra: p.extra.clone(),
            weights: p.weights,
            base: p.base.clone(),
            bounds: p.bounds.clone(),
            kind: p.kind,
            estimator: p.estimator.name().to_owned(),
        }
    }

    /// The problem a worker evaluates, its scenarios and gains checked first (they come from the
    /// network: a 10¹² s duration would size a trace beyond memory, a zero period loop forever).
    pub fn problem(self) -> Result<TuningProblem, String> {
        for sc in std::iter::once(&self.scenario).chain(&self.extra) {
            sc.validate("problem").map_err(|e| e.to_string())?;
        }
        self.base.validate("problem").map_err(|e| e.to_string())?;
        Ok(TuningProblem {
            estimator: self.estimator.parse()?,
            scenario: self.scenario,
            extra: self.extra,
            weights: self.weights,
            base: self.base,
            bounds: self.bounds,
            kind: self.kind,
        })
    }
}

/// The problem with its batches spread over a worker pool.
struct Distributed<'a> {
    inner: &'a TuningProblem,
    pool: bridge::workers::Pool,
}

impl Objective for Distributed<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.inner.bounds()
    }
    fn eval(&self, x: &[f64], seed: u64) -> f64 {
        self.inner.eval(x, seed)
    }
    fn eval_batch(&self, jobs: &[(&[f64], u64)]) -> Vec<f64> {
        self.pool.eval_batch(jobs, &|x, seed| self.inner.eval(x, seed))
    }
}

/// What `--resume` needs to continue exactly where a run stopped.
#[derive(Serialize, Deserialize)]
struct Checkpoint {
    /// Which run this is: a resume must be the same run.
    #[serde(flatten)]
    run: RunIdentity,
    sdsa: Sdsa,
}

/// Everything that makes two tuning runs the same search.
#[derive(Serialize, Deserialize)]
struct RunIdentity {
    scenario: String,
    #[serde(default)]
    controller: ControllerKind,
    objective: ObjectiveKind,
    estimator: String,
    seed: u64,
    bounds: Bounds,
    base: String,
    /// The scenarios as flown (not only their names: a file edited between the runs is another run).
    /// Absent in checkpoints of earlier builds, which therefore cannot be resumed.
    #[serde(default)]
    definitions: Vec<Scenario>,
    /// How the scenarios are weighed.
    #[serde(default)]
    weights: Option<Weights>,
}

impl RunIdentity {
    /// What differs between this checkpoint and the run asked for, one phrase per field; empty when
    /// the run may resume from it.
    fn differences(&self, now: &RunIdentity) -> Vec<String> {
        let mut d = Vec::new();
        let mut differ = |what: &str, same: bool, was: String, is: String| {
            if !same {
                d.push(format!("{what} (checkpoint: {was}; now: {is})"));
            }
        };
        differ(
            "scenarios",
            self.scenario == now.scenario,
            self.scenario.clone(),
            now.scenario.clone(),
        );
        differ(
            "scenario definitions",
            self.definitions == now.definitions,
            format!("{} definitions", self.definitions.len()),
            "a scenario file changed, or the checkpoint predates this check".into(),
        );
        differ(
            "controller",
            self.controller == now.controller,
            self.controller.name().into(),
            now.controller.name().into(),
        );
        differ(
            "objective",
            self.objective == now.objective,
            format!("{:?}", self.objective),
            format!("{:?}", now.objective),
        );
        differ(
            "estimator",
            self.estimator == now.estimator,
            self.estimator.clone(),
            now.estimator.clone(),
        );
        differ(
            "seed",
            self.seed == now.seed,
            self.seed.to_string(),
            now.seed.to_string(),
        );
        differ(
            "bounds",
            self.bounds == now.bounds,
            "other bounds".into(),
            "--bounds".into(),
        );
        differ(
            "base gains",
            self.base == now.base,
            "other gains".into(),
            "--gains".into(),
        );
        differ(
            "weights",
            self.weights == now.weights,
            format!("{:?}", self.weights),
            format!("{:?}", now.weights),
        );
        d
    }
}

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

/// The tuning progress bar: iterations, best value, ETA.
pub fn progress_bar(iters: usize) -> ProgressBar {
    let pb = ProgressBar::new(iters as u64);
    pb.set_style(
        ProgressStyle::with_template(
            "{bar:40} {pos}/{len} iterations, best {msg}, {elapsed} elapsed, ETA {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

/// The objective by its serde (kebab-case) name, so the CLI and checkpoints spell it the same way.
#[cfg(feature = "cli")]
fn parse_objective(s: &str) -> Result<ObjectiveKind, String> {
    serde_json::from_value(serde_json::Value::String(s.to_owned()))
        .map_err(|_| format!("unknown objective `{s}`: one of paper, one-sided, itae, targets"))
}

fn write_checkpoint(path: &Path, c: &Checkpoint) -> Result<()> {
    crate::write_atomic(path, serde_json::to_vec(c)?)?;
    Ok(())
}

/// The `pida tune` command that reproduces a result: every option the result depends on, none of
/// those it does not (--out, --resume, --workers, threads), so the same tuning records the same text.
fn canonical_command(a: &TuneArgs, scenarios: &[String], kind: ControllerKind) -> String {
    let path = |p: &Option<PathBuf>| p.as_ref().map(|p| p.display().to_string());
    let mut c = format!(
        "pida tune {} --controller {} --iters {} --seed {} --objective {} --estimator {}",
        scenarios.join(","),
        kind.name(),
        a.iters,
        a.seed,
        serde_json::to_value(a.objective)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned))
            .unwrap_or_default(),
        a.estimator.name()
    );
    for (flag, v) in [
        ("--gains", path(&a.gains)),
        ("--bounds", path(&a.bounds)),
        ("--weights", path(&a.weights)),
    ] {
        if let Some(v) = v {
            c.push_str(&format!(" {flag} {v}"));
        }
    }
    if a.sdsa_inner != tuner::sdsa::InnerLoop::Single {
        c.push_str(&format!(" --sdsa-inner {}", a.sdsa_inner.name()));
    }
    c
}

/// The weights file, or the shipped one.
pub fn load_weights(path: Option<&Path>) -> Result<Weights> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            Weights::from_toml_str(&text, &p.display().to_string()).map_err(crate::Error::msg)
        }
        None => Weights::from_toml_str(sim::tuning::DEFAULT_WEIGHTS, "gains/weights.toml")
            .map_err(crate::Error::msg),
    }
}

/// Runs the tuning.
pub fn run(a: TuneArgs) -> Result<()> {
    // First of all, so that Ctrl-C during the set-up also ends cleanly.
    let stop = a.cancel.clone();
    let names: Vec<&String> = a.scenario.iter().chain(&a.scenarios).collect();
    let Some((first, more)) = names.split_first() else {
        bail!("name a scenario to tune on (e.g. `step`, or `step,spiral`)");
    };
    let scenario = Scenario::load(first)?;
    let extra = more
        .iter()
        .map(|n| Scenario::load(n))
        .collect::<Result<Vec<_>, _>>()?;
    for sc in std::iter::once(&scenario).chain(&extra) {
        if sc.control == scenario::Control::None {
            bail!(
                "scenario `{}` flies without a controller: there is nothing to tune",
                sc.name
            );
        }
    }
    let weights = load_weights(a.weights.as_deref())?;
    let bounds = crate::lockstep::load_bounds(a.bounds.as_deref())?;
    let (start_gains, label) = crate::load_controller(a.controller, a.gains.as_deref())?;
    if a.transport == crate::lockstep::Transport::Zenoh {
        if !extra.is_empty() {
            bail!("--transport zenoh tunes on one scenario (episodes of one run); fly several in process");
        }
        if !matches!(scenario.reference, Reference::Step { .. }) {
            bail!(
                "--transport zenoh scores step responses; `{}` has no step",
                scenario.name
            );
        }
        crate::tune_zenoh::run(&a, &scenario, bounds, &start_gains, &stop)?;
        if stop.load(Ordering::SeqCst) {
            return Err(crate::Error::Interrupted(
                "tuning over zenoh stopped early".into(),
            ));
        }
        return Ok(());
    }
    let scenario_list: Vec<String> = std::iter::once(&scenario)
        .chain(&extra)
        .map(|s| s.name.clone())
        .collect();
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let ckpt_path = a.out.join("checkpoint.json");
    let problem = TuningProblem {
        scenario: scenario.clone(),
        extra: extra.clone(),
        weights,
        base: start_gains.clone(),
        bounds: bounds.clone(),
        kind: a.objective,
        estimator: a.estimator,
    };
    let (lo, hi) = problem.bounds();
    let definitions: Vec<Scenario> = std::iter::once(&scenario).chain(&extra).cloned().collect();
    let identity = || RunIdentity {
        scenario: scenario_list.join(","),
        controller: start_gains.kind(),
        objective: a.objective,
        estimator: a.estimator.name().to_owned(),
        seed: a.seed,
        bounds: bounds.clone(),
        base: start_gains.to_toml_string(),
        definitions: definitions.clone(),
        weights: Some(weights),
    };
    let mut sdsa = if a.resume {
        let bytes = std::fs::read(&ckpt_path)
            .with_context(|| format!("--resume: no checkpoint at {}", ckpt_path.display()))?;
        let c: Checkpoint = serde_json::from_slice(&bytes)
            .with_context(|| format!("{}: not a tuning checkpoint", ckpt_path.display()))?;
        let differences = c.run.differences(&identity());
        if !differences.is_empty() {
            bail!(
                "{}: the checkpoint is of another run: {}; pass the same options and files to resume it",
                ckpt_path.display(),
                differences.join(", ")
            );
        }
        println!(
            "resuming at iteration {} ({} evaluations)",
            c.sdsa.iteration, c.sdsa.evaluations
        );
        let mut s = c.sdsa;
        s.set_max_iterations(a.iters);
        s
    } else {
        let x0: Vec<f64> = values_of(&start_gains, &bounds)
            .iter()
            .zip(lo.iter().zip(&hi))
            .map(|(v, (l, h))| v.clamp(*l, *h))
            .collect();
        Sdsa::new(
            &problem,
            SdsaConfig {
                max_iterations: a.iters,
                inner: a.sdsa_inner,
                ..SdsaConfig::default()
            },
            Some(&x0),
            a.seed,
        )
    };
    let pb = progress_bar(a.iters);
    pb.set_position(sdsa.iteration as u64);
    let started = std::time::Instant::now();
    let evals_before = sdsa.evaluations;
    let checkpoint = |s: &Sdsa| Checkpoint {
        run: identity(),
        sdsa: s.clone(),
    };
    // A checkpoint right away, so even a run stopped in its first iterations can be resumed.
    write_checkpoint(&ckpt_path, &checkpoint(&sdsa))?;
    let mut io_error = None;
    let distributed = match a.workers {
        None => None,
        Some(w) => {
            let session = a.zenoh.options().open()?;
            let timeout = std::time::Duration::try_from_secs_f64(a.worker_timeout)
                .map_err(|_| crate::msg!("--worker-timeout must be a non-negative number of seconds"))?;
            let pool = bridge::workers::Pool::new(
                session,
                serde_json::to_value(ProblemSpec::of(&problem))?,
                rayon::current_num_threads(),
                w,
                timeout,
            )?;
            println!("workers present: {:?}", pool.present()?);
            Some(Distributed {
                inner: &problem,
                pool,
            })
        }
    };
    let objective: &dyn Objective = match &distributed {
        Some(d) => d,
        None => &problem,
    };
    let view = a
        .view
        .start(true, std::time::Duration::from_secs(60), &a.cancel)?;
    let watched = view.as_ref().map(|live| crate::live::Watched {
        problem: &problem,
        batches: distributed.as_ref().map(|d| d as &dyn Objective),
        live,
    });
    let objective: &dyn Objective = watched.as_ref().map_or(objective, |w| w as &dyn Objective);
    sdsa.run(
        objective,
        |s| {
            pb.set_position(s.iteration as u64);
            pb.set_message(format!("{:.4}", s.best().1));
            view.as_ref()
                .inspect(|l| l.tuning(s.iteration, s.evaluations, s.best().1));
            if s.iteration % 25 == 0
                && let Err(e) = write_checkpoint(&ckpt_path, &checkpoint(s))
            {
                io_error = Some(e);
            }
        },
        || stop.load(Ordering::SeqCst),
    );
    pb.finish();
    crate::live::report(view.as_ref());
    if let Some(d) = &distributed
        && let Ok(st) = d.pool.stats.lock()
    {
        println!(
            "evaluations: {} local, {} by workers, {} re-dispatched after a worker failed",
            st.local, st.remote, st.redispatched
        );
    }
    if let Some(e) = io_error {
        return Err(e);
    }
    write_checkpoint(&ckpt_path, &checkpoint(&sdsa))?;
    let secs = started.elapsed().as_secs_f64();
    let evals = sdsa.evaluations - evals_before;
    if stop.load(Ordering::SeqCst) {
        println!(
            "stopped at iteration {}: checkpoint {} (continue with --resume)",
            sdsa.iteration,
            ckpt_path.display()
        );
    }
    println!(
        "{evals} evaluations in {secs:.1} s ({:.1} evaluations/s)",
        evals as f64 / secs.max(1e-9)
    );

    // Outputs: gains, convergence, before/after.
    let (best_x, best_f) = sdsa.best();
    let tuned = with_values(&start_gains, &bounds, best_x);
    let gains_path = a.out.join("tuned.toml");
    // The recorded objective is the tuned gains' cost on a fixed seed (the first scenario's), so that
    // anyone can re-evaluate it: SDSA's own best value was drawn on that candidate's episode seed.
    let eval_seed = scenario.seed;
    let objective = problem.cost(&tuned, eval_seed);
    let provenance = Provenance {
        command: canonical_command(&a, &scenario_list, start_gains.kind()),
        controller: tuned.kind().name().to_owned(),
        scenarios: scenario_list.clone(),
        estimator: a.estimator.name().to_owned(),
        objective_kind: a.objective,
        weights: problem.weights,
        tuning_seed: a.seed,
        iterations: sdsa.iteration as u64,
        evaluations: sdsa.evaluations as u64,
        best_found: best_f,
        evaluation_seed: eval_seed,
        objective,
    };
    let text = format!(
        "# Tuned by `{}` (SDSA, {} iterations, {} evaluations, seed {}).\n# Objective on seed {eval_seed}: {objective} (SDSA's best, on its own episode seed: {best_f}).\n{}\n{}",
        provenance.command,
        sdsa.iteration,
        sdsa.evaluations,
        a.seed,
        tuned.to_toml_string(),
        provenance.to_toml_string()
    );
    crate::write_atomic(&gains_path, text)?;
    let mut csv = String::from("iteration,best objective\n");
    for (i, v) in sdsa.history_iteration.iter().enumerate() {
        let _ = writeln!(csv, "{},{v}", i + 1);
    }
    crate::write_atomic(&a.out.join("convergence.csv"), csv)?;
    let mut csv = String::from("evaluation,best objective\n");
    for (i, v) in sdsa.history_evaluation.iter().enumerate() {
        let _ = writeln!(csv, "{},{v}", i + 1);
    }
    crate::write_atomic(&a.out.join("convergence_evaluations.csv"), csv)?;
    let record: Vec<(f64, f64)> = sdsa
        .history_iteration
        .iter()
        .enumerate()
        .map(|(i, v)| ((i + 1) as f64, *v))
        .collect();
    crate::figures::convergence(
        &a.out.join("convergence.png"),
        "Performance of SDSA versus iteration",
        "SDSA",
        &record,
    )?;
    // The tuner's own transport: the same in-process loop it scored the candidates with.
    let direct = crate::lockstep::LockstepArgs {
        transport: crate::lockstep::Transport::InProcess,
        ..Default::default()
    };
    let spec = |gains, label| crate::FlightSpec {
        scenario: &scenario,
        gains,
        label,
        seed: scenario.seed,
        estimator: a.estimator,
        lockstep: &direct,
    };
    let before = crate::fly(&spec(&start_gains, &label), crate::Sinks::default())?;
    let after = crate::fly(&spec(&tuned, "tuned"), crate::Sinks::default())?;
    let f_before = problem.cost(&start_gains, scenario.seed);
    let f_after = problem.cost(&tuned, scenario.seed);
    let mut table =
        format!("Objective on the scenario's own seed: {label} {f_before:.4}, tuned {f_after:.4}\n\n");
    table.push_str(&crate::fly::metrics_table(&[&before.metrics, &after.metrics]));
    let names = names_of(&start_gains, &bounds);
    table.push_str("\n| variable | before | tuned |\n|---|---|---|\n");
    for ((n, b), t) in names.iter().zip(values_of(&start_gains, &bounds)).zip(best_x) {
        let _ = writeln!(table, "| {n} | {b} | {t} |");
    }
    println!("{table}");
    crate::write_atomic(&a.out.join("tune_metrics.md"), &table)?;
    println!(
        "tuned gains: {} (pida fly {} --gains {})",
        gains_path.display(),
        scenario.name,
        gains_path.display()
    );
    if stop.load(Ordering::SeqCst) {
        // Everything above was written (the best so far, its provenance says how many iterations):
        // the exit code still tells a script that the search did not run its course.
        return Err(crate::Error::Interrupted(format!(
            "tuning stopped at iteration {} (continue with --resume)",
            sdsa.iteration
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(duration: f64, period: f64) -> ProblemSpec {
        let mut scenario = Scenario::load("step").expect("the built-in step");
        scenario.duration = duration;
        scenario.period = period;
        ProblemSpec {
            scenario,
            extra: Vec::new(),
            weights: Weights::default(),
            base: ControllerGains::shipped(ControllerKind::Pida),
            bounds: Bounds::from_toml_str(sim::tuning::DEFAULT_BOUNDS, "bounds").expect("shipped bounds"),
            kind: ObjectiveKind::Paper,
            estimator: "none".into(),
        }
    }

    /// What a worker is sent is checked before it sizes anything: before this, a 10¹² s duration
    /// aborted the worker in `StepTrace::with_capacity`, and a zero period looped forever.
    #[test]
    fn a_worker_refuses_problems_it_cannot_size() {
        for (d, p, key) in [
            (1e12, 1e-3, "duration"),
            (40.0, 0.0, "period"),
            (f64::NAN, 1e-3, "duration"),
        ] {
            let e = match spec(d, p).problem() {
                Ok(_) => panic!("accepted duration {d}, period {p}"),
                Err(e) => e,
            };
            assert!(e.contains(key) && e.contains("problem"), "{e}");
        }
        assert!(spec(40.0, 1e-3).problem().is_ok());
    }
}

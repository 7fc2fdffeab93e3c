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
use sim::tuning::checkpoint::{Checkpoint, RunIdentity};
use sim::tuning::{Bounds, Provenance, TuningProblem, Weights, names_of, values_of, with_values};
use tuner::objective::ObjectiveKind;
use tuner::{Objective, Sdsa, SdsaConfig};

mod args;
pub use args::TuneArgs;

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
    let bounds = crate::peers::load_bounds(a.bounds.as_deref())?;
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
        crate::tune_zenoh::run(&a, &scenario, bounds, &start_gains, &a.cancel)?;
        if a.cancel.load(Ordering::SeqCst) {
            return Err(crate::Error::Interrupted(
                "tuning over zenoh stopped early".into(),
            ));
        }
        return Ok(());
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let run = Tuning {
        scenario_list: std::iter::once(&scenario)
            .chain(&extra)
            .map(|s| s.name.clone())
            .collect(),
        ckpt_path: a.out.join("checkpoint.json"),
        problem: TuningProblem {
            scenario: scenario.clone(),
            extra,
            weights,
            base: start_gains.clone(),
            bounds,
            kind: a.objective,
            estimator: a.estimator,
        },
        start_gains,
        label,
        a: &a,
    };
    let mut sdsa = run.start()?;
    run.search(&mut sdsa)?;
    run.write_results(&sdsa)?;
    if a.cancel.load(Ordering::SeqCst) {
        // Everything was written (the best so far, its provenance says how many iterations): the
        // exit code still tells a script that the search did not run its course.
        return Err(crate::Error::Interrupted(format!(
            "tuning stopped at iteration {} (continue with --resume)",
            sdsa.iteration
        )));
    }
    Ok(())
}

/// One in-process tuning run: its problem, where it checkpoints, what it starts from.
struct Tuning<'a> {
    a: &'a TuneArgs,
    problem: TuningProblem,
    scenario_list: Vec<String>,
    start_gains: ControllerGains,
    label: String,
    ckpt_path: PathBuf,
}

impl Tuning<'_> {
    /// Everything that makes this run the one a checkpoint may continue.
    fn identity(&self) -> RunIdentity {
        let p = &self.problem;
        RunIdentity {
            scenario: self.scenario_list.join(","),
            controller: self.start_gains.kind(),
            objective: self.a.objective,
            estimator: self.a.estimator.name().to_owned(),
            seed: self.a.seed,
            bounds: p.bounds.clone(),
            base: self.start_gains.to_toml_string(),
            definitions: std::iter::once(&p.scenario).chain(&p.extra).cloned().collect(),
            weights: Some(p.weights),
        }
    }

    fn checkpoint(&self, s: &Sdsa) -> Result<()> {
        let c = Checkpoint {
            run: self.identity(),
            sdsa: s.clone(),
        };
        crate::write_atomic(&self.ckpt_path, serde_json::to_vec(&c)?)
    }

    /// The search: resumed from the checkpoint (which must be of this very run), or new from the
    /// start gains (clamped into the bounds).
    fn start(&self) -> Result<Sdsa> {
        let (a, path) = (self.a, &self.ckpt_path);
        if a.resume {
            let bytes = std::fs::read(path)
                .with_context(|| format!("--resume: no checkpoint at {}", path.display()))?;
            let c: Checkpoint = serde_json::from_slice(&bytes)
                .with_context(|| format!("{}: not a tuning checkpoint", path.display()))?;
            let differences = c.run.differences(&self.identity());
            if !differences.is_empty() {
                bail!(
                    "{}: the checkpoint is of another run: {}; pass the same options and files to resume it",
                    path.display(),
                    differences.join(", ")
                );
            }
            println!(
                "resuming at iteration {} ({} evaluations)",
                c.sdsa.iteration, c.sdsa.evaluations
            );
            let mut s = c.sdsa;
            s.set_max_iterations(a.iters);
            return Ok(s);
        }
        let (lo, hi) = self.problem.bounds();
        let x0: Vec<f64> = values_of(&self.start_gains, &self.problem.bounds)
            .iter()
            .zip(lo.iter().zip(&hi))
            .map(|(v, (l, h))| v.clamp(*l, *h))
            .collect();
        let config = SdsaConfig {
            max_iterations: a.iters,
            inner: a.sdsa_inner,
            ..SdsaConfig::default()
        };
        Ok(Sdsa::new(&self.problem, config, Some(&x0), a.seed))
    }

    /// The batches spread over `--workers`, when asked.
    fn distributed(&self) -> Result<Option<Distributed<'_>>> {
        let Some(w) = self.a.workers else {
            return Ok(None);
        };
        let session = self.a.zenoh.options().open()?;
        let timeout = std::time::Duration::try_from_secs_f64(self.a.worker_timeout)
            .map_err(|_| crate::msg!("--worker-timeout must be a non-negative number of seconds"))?;
        let pool = bridge::workers::Pool::new(
            session,
            serde_json::to_value(ProblemSpec::of(&self.problem))?,
            rayon::current_num_threads(),
            w,
            timeout,
        )?;
        println!("workers present: {:?}", pool.present()?);
        Ok(Some(Distributed {
            inner: &self.problem,
            pool,
        }))
    }

    /// Runs SDSA to its budget or the cancel flag, checkpointing every 25 iterations and at the end,
    /// shown on the progress bar and the live view.
    fn search(&self, sdsa: &mut Sdsa) -> Result<()> {
        let a = self.a;
        let pb = progress_bar(a.iters);
        pb.set_position(sdsa.iteration as u64);
        let (started, evals_before) = (std::time::Instant::now(), sdsa.evaluations);
        // A checkpoint right away, so even a run stopped in its first iterations can be resumed.
        self.checkpoint(sdsa)?;
        let mut io_error = None;
        let distributed = self.distributed()?;
        let objective: &dyn Objective = match &distributed {
            Some(d) => d,
            None => &self.problem,
        };
        let view = a
            .view
            .start(true, std::time::Duration::from_secs(60), &a.cancel)?;
        let watched = view.as_ref().map(|live| crate::live::Watched {
            problem: &self.problem,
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
                    && let Err(e) = self.checkpoint(s)
                {
                    io_error = Some(e);
                }
            },
            || a.cancel.load(Ordering::SeqCst),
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
        self.checkpoint(sdsa)?;
        let secs = started.elapsed().as_secs_f64();
        let evals = sdsa.evaluations - evals_before;
        if a.cancel.load(Ordering::SeqCst) {
            println!(
                "stopped at iteration {}: checkpoint {} (continue with --resume)",
                sdsa.iteration,
                self.ckpt_path.display()
            );
        }
        println!(
            "{evals} evaluations in {secs:.1} s ({:.1} evaluations/s)",
            evals as f64 / secs.max(1e-9)
        );
        Ok(())
    }

    /// The tuned gains with their provenance, the convergence records and figure, and the
    /// before/after table.
    fn write_results(&self, sdsa: &Sdsa) -> Result<()> {
        let (a, problem, scenario) = (self.a, &self.problem, &self.problem.scenario);
        let (best_x, best_f) = sdsa.best();
        let tuned = with_values(&self.start_gains, &problem.bounds, best_x);
        let gains_path = a.out.join("tuned.toml");
        // The recorded objective is the tuned gains' cost on a fixed seed (the first scenario's), so
        // that anyone can re-evaluate it: SDSA's own best value was drawn on that candidate's seed.
        let eval_seed = scenario.seed;
        let objective = problem.cost(&tuned, eval_seed);
        let provenance = Provenance {
            command: canonical_command(a, &self.scenario_list, self.start_gains.kind()),
            controller: tuned.kind().name().to_owned(),
            scenarios: self.scenario_list.clone(),
            estimator: a.estimator.name().to_owned(),
            objective_kind: a.objective,
            weights: problem.weights,
            tuning_seed: a.seed,
            iterations: sdsa.iteration as u64,
            evaluations: sdsa.evaluations,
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
        write_convergence(&a.out, sdsa)?;
        self.write_comparison(&tuned, best_x)?;
        println!(
            "tuned gains: {} (pida fly {} --gains {})",
            gains_path.display(),
            scenario.name,
            gains_path.display()
        );
        Ok(())
    }

    /// tune_metrics.md: the start and the tuned gains flown on the scenario's own seed, in the
    /// in-process loop the candidates were scored with, and the variables before and after.
    fn write_comparison(&self, tuned: &ControllerGains, best_x: &[f64]) -> Result<()> {
        let (a, problem, scenario) = (self.a, &self.problem, &self.problem.scenario);
        let direct = crate::lockstep::LockstepArgs {
            transport: crate::lockstep::Transport::InProcess,
            ..Default::default()
        };
        let spec = |gains, label| crate::FlightSpec {
            scenario,
            gains,
            label,
            seed: scenario.seed,
            estimator: a.estimator,
            lockstep: &direct,
        };
        let (start, label) = (&self.start_gains, &self.label);
        let before = crate::fly(&spec(start, label), crate::Sinks::default())?;
        let after = crate::fly(&spec(tuned, "tuned"), crate::Sinks::default())?;
        let f_before = problem.cost(start, scenario.seed);
        let f_after = problem.cost(tuned, scenario.seed);
        let mut table =
            format!("Objective on the scenario's own seed: {label} {f_before:.4}, tuned {f_after:.4}\n\n");
        table.push_str(&crate::fly::metrics_table(&[&before.metrics, &after.metrics]));
        let names = names_of(start, &problem.bounds);
        table.push_str("\n| variable | before | tuned |\n|---|---|---|\n");
        for ((n, b), t) in names.iter().zip(values_of(start, &problem.bounds)).zip(best_x) {
            let _ = writeln!(table, "| {n} | {b} | {t} |");
        }
        println!("{table}");
        crate::write_atomic(&a.out.join("tune_metrics.md"), &table)
    }
}

/// convergence.csv (best objective per iteration), convergence_evaluations.csv (per evaluation)
/// and convergence.png.
fn write_convergence(out: &Path, sdsa: &Sdsa) -> Result<()> {
    let mut csv = String::from("iteration,best objective\n");
    for (i, v) in sdsa.history_iteration.iter().enumerate() {
        let _ = writeln!(csv, "{},{v}", i + 1);
    }
    crate::write_atomic(&out.join("convergence.csv"), csv)?;
    let mut csv = String::from("evaluation,best objective\n");
    for (i, v) in sdsa.history_evaluation.iter().enumerate() {
        let _ = writeln!(csv, "{},{v}", i + 1);
    }
    crate::write_atomic(&out.join("convergence_evaluations.csv"), csv)?;
    let record: Vec<(f64, f64)> = sdsa
        .history_iteration
        .iter()
        .enumerate()
        .map(|(i, v)| ((i + 1) as f64, *v))
        .collect();
    crate::figures::convergence(
        &out.join("convergence.png"),
        "Performance of SDSA versus iteration",
        "SDSA",
        &record,
    )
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

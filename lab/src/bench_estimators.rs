//! `pida bench estimators`, in the loop: every estimator × scenario variants × controllers × seeds,
//! each flight read against the truth and the estimator's own σ (`sim::estimation`).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use controller::ControllerGains;
use flight::{Context, Result, bail};
use rayon::prelude::*;
use scenario::Scenario;
use serde::Serialize;
use sim::EstimatorKind;
use sim::estimation::EstimatorFlight;

/// What the grid spans; every list non-empty.
#[derive(Debug, Clone)]
pub struct Grid {
    /// Estimators.
    pub estimators: Vec<EstimatorKind>,
    /// Controllers by name (`pida-tuned`, `cascade`, `se3`).
    pub controllers: Vec<String>,
    /// Seeds 1..=N.
    pub seeds: u64,
    /// Axes: `scenarios` (step, spiral, step-payload, step_dropout), `latency` (step at 0, 20, 50,
    /// 100 ms), `mass` (step with the plant ±0.5, 1, 2, 5, 15 % off the model).
    pub axes: Vec<String>,
}

/// The controllers the bench flies: the tuned gains of each law.
fn controller(name: &str) -> Result<ControllerGains> {
    let (text, file) = match name {
        "pida-tuned" => (
            include_str!("../../gains/pida-tuned.toml"),
            "gains/pida-tuned.toml",
        ),
        "cascade" => (
            include_str!("../../gains/cascade-tuned.toml"),
            "gains/cascade-tuned.toml",
        ),
        "se3" => (include_str!("../../gains/se3-tuned.toml"), "gains/se3-tuned.toml"),
        other => bail!("unknown controller `{other}` for the bench: one of pida-tuned, cascade, se3"),
    };
    Ok(ControllerGains::from_toml_str(text, file)?)
}

/// The scenario variants of the axes, each with its label.
fn cases(axes: &[String]) -> Result<Vec<(String, Scenario)>> {
    let mut out = Vec::new();
    for axis in axes {
        match axis.as_str() {
            "scenarios" => {
                for name in ["step", "spiral", "step-payload", "step_dropout"] {
                    out.push((name.to_owned(), Scenario::load(name)?));
                }
            }
            "latency" => {
                for ms in [0u32, 20, 50, 100] {
                    let mut sc = Scenario::load("step")?;
                    sc.plant.latency_periods = (f64::from(ms) * 1e-3 / sc.period).round() as u32;
                    out.push((format!("step latency {ms} ms"), sc));
                }
            }
            "mass" => {
                for pct in [-15.0, -5.0, -2.0, -1.0, -0.5, 0.5, 1.0, 2.0, 5.0, 15.0] {
                    let mut sc = Scenario::load("step")?;
                    let m = sc.model_params().mass;
                    sc.model.mass = Some(m);
                    sc.plant.mass = m * (1.0 + pct / 100.0);
                    out.push((format!("step mass {pct:+} %"), sc));
                }
            }
            other => bail!("unknown axis `{other}`: one of scenarios, latency, mass"),
        }
    }
    Ok(out)
}

#[derive(Serialize)]
struct Row {
    case: String,
    estimator: &'static str,
    controller: String,
    seed: u64,
    #[serde(flatten)]
    flight: EstimatorFlight,
}

/// Runs the grid across the cores, prints and writes `<out>/bench_estimators_loop.{json,md}`.
pub fn run(out: &Path, grid: &Grid) -> Result<()> {
    if grid.estimators.is_empty() || grid.controllers.is_empty() || grid.seeds == 0 || grid.axes.is_empty() {
        bail!("the grid is empty: give at least one estimator, controller, seed and axis");
    }
    let cases = cases(&grid.axes)?;
    let mut jobs = Vec::new();
    for (label, sc) in &cases {
        for c in &grid.controllers {
            let gains = controller(c)?;
            for &e in &grid.estimators {
                for seed in 1..=grid.seeds {
                    jobs.push((label.clone(), sc.clone(), c.clone(), gains.clone(), e, seed));
                }
            }
        }
    }
    eprintln!(
        "bench estimators: {} flights on {} threads",
        jobs.len(),
        rayon::current_num_threads()
    );
    let rows: Vec<Row> = jobs
        .into_par_iter()
        .map(|(case, sc, controller, gains, e, seed)| {
            let flight = sim::estimation::fly(&sc, &gains, e, seed)
                .with_context(|| format!("{case} with {} and {controller}", e.name()))?;
            Ok(Row {
                case,
                estimator: e.name(),
                controller,
                seed,
                flight,
            })
        })
        .collect::<Result<_>>()?;
    let md = markdown(&rows);
    println!("{md}");
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let json = out.join("bench_estimators_loop.json");
    flight::write_atomic(&json, serde_json::to_string_pretty(&rows)?)?;
    flight::write_atomic(&out.join("bench_estimators_loop.md"), &md)?;
    println!("written: {}", json.display());
    Ok(())
}

/// One line per (case, controller, estimator), worst over the seeds.
fn markdown(rows: &[Row]) -> String {
    let mut groups: BTreeMap<(String, String, &str), Vec<&Row>> = BTreeMap::new();
    for r in rows {
        groups
            .entry((r.case.clone(), r.controller.clone(), r.estimator))
            .or_default()
            .push(r);
    }
    let mut s = String::from(
        "Worst over the seeds. NEES: time-averaged diagonal Σ(error/σ)² from t = 1 s (12 when the \
         stated σ are honest; band: the χ² 95 % band of a white error's time average, the strictest \
         reading); (e/σ)²: the smallest and largest per-state mean; lag: the roll estimate's best \
         shift against the truth.\n\n\
         | case | controller | estimator | held | NEES [band] | (e/σ)² min–max | RMSE altitude [m] | RMSE roll [rad] | RMSE velocity [m/s] | RMSE p [rad/s] | lag [ms] | saturated [s] | diverged [s] | mass [kg] | µs / update |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let worst = |v: &[&Row], f: &dyn Fn(&Row) -> f64| v.iter().map(|r| f(r)).fold(f64::NAN, f64::max);
    for ((case, controller, est), v) in &groups {
        let held = v.iter().filter(|r| r.flight.held).count();
        let nees = v
            .iter()
            .filter_map(|r| r.flight.consistency.nees)
            .fold(f64::NAN, f64::max);
        let band = v[0].flight.consistency.nees_band;
        let norm: Vec<f64> = v
            .iter()
            .filter_map(|r| r.flight.consistency.normalised)
            .flat_map(|n| n.into_iter())
            .collect();
        let (lo, hi) = norm
            .iter()
            .fold((f64::NAN, f64::NAN), |(a, b), x| (a.min(*x), b.max(*x)));
        let rm = |i: usize| worst(v, &|r: &Row| r.flight.consistency.rmse[i]);
        let vel = worst(v, &|r: &Row| {
            let e = &r.flight.consistency.rmse;
            (e[3].powi(2) + e[4].powi(2) + e[5].powi(2)).sqrt()
        });
        let lag = v
            .iter()
            .map(|r| r.flight.roll_lag)
            .fold(0.0_f64, |m, x| if x.abs() > m.abs() { x } else { m });
        let diverged = v
            .iter()
            .filter_map(|r| r.flight.diverged)
            .fold(f64::NAN, f64::max);
        let mass = v
            .iter()
            .filter_map(|r| r.flight.mass.map(|(_, avg)| avg))
            .map(|m| format!("{m:.4}"))
            .collect::<Vec<_>>()
            .join(", ");
        let num = |x: f64, p: usize| {
            if x.is_nan() {
                "–".to_owned()
            } else {
                format!("{x:.p$}")
            }
        };
        let sci = |x: f64| {
            if x.is_nan() {
                "–".to_owned()
            } else {
                format!("{x:.2e}")
            }
        };
        let _ = writeln!(
            s,
            "| {case} | {controller} | {est} | {held}/{} | {} [{:.2}, {:.2}] | {}–{} | {} | {} | {} | {} | {:.0} | {:.3} | {} | {} | {:.1} |",
            v.len(),
            num(nees, 1),
            band.0,
            band.1,
            num(lo, 2),
            num(hi, 2),
            sci(rm(2)),
            sci(rm(6)),
            sci(vel),
            sci(rm(9)),
            lag * 1e3,
            worst(v, &|r: &Row| r.flight.saturated),
            num(diverged, 3),
            if mass.is_empty() { "–".to_owned() } else { mass },
            worst(v, &|r: &Row| r.flight.us_per_update),
        );
    }
    s
}

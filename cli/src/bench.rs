//! `pida bench estimators`: every estimator on UNGM and on the noisy quadcopter experiments.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use controller::Gains;
use estimator::bench::{Kind, UNGM_GF, UNGM_PARTICLES, ungm_rmse};
use scenario::Scenario;
use serde::Serialize;
use sim::{EstimatorKind, LOOP_PARTICLES};

#[derive(Serialize)]
struct UngmRow {
    estimator: &'static str,
    model_evaluations_per_step: usize,
    mean_rmse: f64,
    median_rmse: f64,
    us_per_step: f64,
}

#[derive(Serialize)]
struct QuadRow {
    scenario: String,
    estimator: &'static str,
    model_evaluations_per_step: usize,
    rmse_altitude: f64,
    rmse_vertical_speed: f64,
    rmse_attitude: f64,
    us_per_update: f64,
    realtime_factor_at_1khz: f64,
}

/// Runs the benchmark, prints the tables, writes `<out>/bench_estimators.json`.
pub fn estimators(out: &Path) -> Result<()> {
    let runs = 50;
    let mut ungm = Vec::new();
    for (kind, name, evals) in [
        (Kind::Ekf, "ekf", 1),
        (Kind::Pf, "pf", UNGM_PARTICLES),
        (Kind::Gf, "gf", UNGM_GF.population),
    ] {
        let t = Instant::now();
        let mut r: Vec<f64> = (0..runs).map(|s| ungm_rmse(kind, s)).collect();
        let elapsed = t.elapsed().as_secs_f64();
        r.sort_by(f64::total_cmp);
        ungm.push(UngmRow {
            estimator: name,
            model_evaluations_per_step: evals,
            mean_rmse: r.iter().sum::<f64>() / runs as f64,
            median_rmse: (r[runs as usize / 2 - 1] + r[runs as usize / 2]) / 2.0,
            us_per_step: elapsed / (runs as f64 * 100.0) * 1e6,
        });
    }
    let gains = controller::ControllerGains::Pida(Gains::paper());
    let in_process = crate::lockstep::LockstepArgs {
        transport: crate::lockstep::Transport::InProcess,
        ..Default::default()
    };
    let mut quad = Vec::new();
    for name in ["step", "spiral"] {
        let sc = Scenario::load(name)?;
        for kind in EstimatorKind::ALL {
            let f = crate::run::fly(&sc, &gains, kind.name(), sc.seed, kind, &in_process)?;
            let rm = |g: &dyn Fn(&sim::Sample) -> f64| {
                (f.samples.iter().map(|s| g(s).powi(2)).sum::<f64>() / f.samples.len() as f64).sqrt()
            };
            use plant::state::{PHI, PSI, THETA, W};
            let us = f.metrics.estimator_us_per_update.unwrap_or(0.0);
            quad.push(QuadRow {
                scenario: name.to_owned(),
                estimator: kind.name(),
                model_evaluations_per_step: match kind {
                    EstimatorKind::None => 0,
                    EstimatorKind::Kf => 1,
                    EstimatorKind::EkfClassic => 25,
                    EstimatorKind::Ekf | EstimatorKind::EkfParams => 1,
                    EstimatorKind::Pf => LOOP_PARTICLES,
                    EstimatorKind::Gf | EstimatorKind::GfParams => estimator::GfConfig::default().population,
                },
                rmse_altitude: rm(&|s| s.estimate.altitude() - s.truth.altitude()),
                rmse_vertical_speed: rm(&|s| s.estimate.x[W] - s.truth.x[W]),
                rmse_attitude: rm(&|s| {
                    ((s.estimate.x[PHI] - s.truth.x[PHI]).powi(2)
                        + (s.estimate.x[THETA] - s.truth.x[THETA]).powi(2)
                        + (s.estimate.x[PSI] - s.truth.x[PSI]).powi(2))
                    .sqrt()
                }),
                us_per_update: us,
                realtime_factor_at_1khz: if us > 0.0 { 1000.0 / us } else { f64::INFINITY },
            });
        }
    }
    let mut s = String::from(
        "## UNGM (100 steps, 50 runs, seeds 0..49)\n\n| estimator | model evaluations / step | mean RMSE | median RMSE | µs / step |\n|---|---|---|---|---|\n",
    );
    for r in &ungm {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} | {:.3} | {:.2} |",
            r.estimator, r.model_evaluations_per_step, r.mean_rmse, r.median_rmse, r.us_per_step
        );
    }
    s.push_str("\n## Quadcopter, noisy experiments, in the loop\n\n| scenario | estimator | model evaluations / step | RMSE altitude [m] | RMSE w [m/s] | RMSE attitude [rad] | µs / update | real-time factor at 1 kHz |\n|---|---|---|---|---|---|---|---|\n");
    for r in &quad {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3e} | {:.3e} | {:.3e} | {:.2} | {:.0} |",
            r.scenario,
            r.estimator,
            r.model_evaluations_per_step,
            r.rmse_altitude,
            r.rmse_vertical_speed,
            r.rmse_attitude,
            r.us_per_update,
            r.realtime_factor_at_1khz
        );
    }
    println!("{s}");
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    #[derive(Serialize)]
    struct All<'a> {
        ungm: &'a [UngmRow],
        quadcopter: &'a [QuadRow],
    }
    let json = out.join("bench_estimators.json");
    crate::write_atomic(
        &json,
        serde_json::to_string_pretty(&All {
            ungm: &ungm,
            quadcopter: &quad,
        })?,
    )?;
    crate::write_atomic(&out.join("bench_estimators.md"), &s)?;
    println!("written: {}", json.display());
    Ok(())
}

#[derive(Serialize)]
struct TunerRow {
    function: &'static str,
    dimensions: usize,
    optimiser: &'static str,
    success_rate: f64,
    median_evaluations_to_success: Option<u64>,
    median_best: f64,
}

/// `pida bench tuners`: 4 functions × {4, 20} dimensions × 20 seeds × 20 000 evaluations.
pub fn tuners(out: &Path) -> Result<()> {
    use tuner::baselines::{Optimiser, run};
    use tuner::benchmarks::{Kind as F, TestFunction};
    let (seeds, budget, target) = (20u64, 20_000u64, 1e-6);
    let mut rows = Vec::new();
    for f in F::ALL {
        for n in [4, 20] {
            let tf = TestFunction { kind: f, n };
            for opt in Optimiser::ALL {
                let outs: Vec<tuner::baselines::Outcome> =
                    (0..seeds).map(|s| run(opt, &tf, budget, target, s)).collect();
                let mut best: Vec<f64> = outs.iter().map(|o| o.best).collect();
                best.sort_by(f64::total_cmp);
                let mut evals: Vec<u64> = outs.iter().filter_map(|o| o.evaluations_to_target).collect();
                evals.sort_unstable();
                rows.push(TunerRow {
                    function: f.name(),
                    dimensions: n,
                    optimiser: opt.name(),
                    success_rate: evals.len() as f64 / seeds as f64,
                    median_evaluations_to_success: evals.get(evals.len() / 2).copied(),
                    median_best: (best[seeds as usize / 2 - 1] + best[seeds as usize / 2]) / 2.0,
                });
            }
        }
    }
    let mut s = String::from(
        "| function | n | optimiser | success (f < 1e-6) | median evaluations to success | median best |\n|---|---|---|---|---|---|\n",
    );
    for r in &rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.0} % | {} | {:.3e} |",
            r.function,
            r.dimensions,
            r.optimiser,
            100.0 * r.success_rate,
            r.median_evaluations_to_success
                .map_or("-".into(), |e| e.to_string()),
            r.median_best
        );
    }
    println!("{s}");
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    crate::write_atomic(
        &out.join("bench_tuners.json"),
        serde_json::to_string_pretty(&rows)?,
    )?;
    crate::write_atomic(&out.join("bench_tuners.md"), &s)?;
    Ok(())
}

/// The gains sets `pida bench controllers` flies: PIDA with the paper's and with its tuned gains,
/// the cascade and SE(3) with their hand-designed and their tuned gains.
pub fn lineup() -> Result<Vec<(String, controller::ControllerGains)>> {
    use controller::ControllerGains;
    use controller::lineup::{
        CASCADE_GAINS, CASCADE_TUNED_GAINS, PIDA_TUNED_GAINS, SE3_GAINS, SE3_TUNED_GAINS,
    };
    let mut v = vec![("paper.toml".to_owned(), ControllerGains::Pida(Gains::paper()))];
    for (name, text) in [
        ("pida-tuned.toml", PIDA_TUNED_GAINS),
        ("cascade.toml", CASCADE_GAINS),
        ("cascade-tuned.toml", CASCADE_TUNED_GAINS),
        ("se3.toml", SE3_GAINS),
        ("se3-tuned.toml", SE3_TUNED_GAINS),
    ] {
        v.push((
            name.to_owned(),
            ControllerGains::from_toml_str(text, &format!("gains/{name}"))?,
        ));
    }
    Ok(v)
}

/// `pida bench controllers`: every controller × {step, spiral, hold-disturbance, hold-noise, and the
/// step on a realistic yaw coefficient} ×
/// estimator {none, ekf, gf}, seeds 1..=`seeds`, medians; `<out>/bench_controllers.{json,md}`.
/// Flights run one after the other so that µs/step is measured on an otherwise idle loop.
pub fn controllers(out: &Path, seeds: u64) -> Result<()> {
    anyhow::ensure!((1..=1000).contains(&seeds), "--seeds must be in 1..=1000");
    let scenarios = [
        "step",
        "spiral",
        "hold-disturbance",
        "hold-noise",
        "step-realistic-c",
    ]
    .iter()
    .map(|n| Scenario::load(n))
    .collect::<Result<Vec<_>, _>>()?;
    let mut rows = Vec::new();
    for (name, gains) in lineup()? {
        for sc in &scenarios {
            for est in [EstimatorKind::None, EstimatorKind::Ekf, EstimatorKind::Gf] {
                let row = sim::lineup::bench_row(sc, &gains, &name, est, seeds)?;
                eprintln!(
                    "{:8} {:16} {:17} {:4}: rmse {:>8} sat {:.4}",
                    row.controller,
                    row.gains,
                    row.scenario,
                    row.estimator,
                    row.position_rmse_m.map_or("-".into(), |v| format!("{v:.4}")),
                    row.time_saturated_fraction
                );
                rows.push(row);
            }
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let md = controllers_table(&rows, seeds);
    println!("{md}");
    for (file, body) in [
        ("bench_controllers.json", serde_json::to_string_pretty(&rows)?),
        ("bench_controllers.md", md),
    ] {
        crate::write_atomic(&out.join(file), body)?;
    }
    Ok(())
}

fn controllers_table(rows: &[sim::lineup::BenchRow], seeds: u64) -> String {
    let f = |v: Option<f64>, d: usize| v.map_or("-".to_owned(), |x| format!("{x:.d$}"));
    let mut s = format!(
        "# Controllers: medians over seeds 1..={seeds}\n\nSaturated: the fraction of the flight with the mixer cutting the demand. Per channel: overshoot % / 2 % settling s (bang-bang bound s).\n\n| controller | gains | scenario | estimator | position RMSE m | max m | saturated % | roll | pitch | yaw | altitude | µs/step |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    );
    for r in rows {
        let ch = |c: &sim::lineup::ChannelRow| {
            if c.bound_s.is_none() && c.overshoot_pct.is_none() {
                "-".to_owned()
            } else {
                format!(
                    "{} / {} ({})",
                    f(c.overshoot_pct, 1),
                    f(c.settling_s, 2),
                    f(c.bound_s, 2)
                )
            }
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.3} | {:.2} | {} | {} | {} | {} | {:.2} |",
            r.controller,
            r.gains,
            r.scenario,
            r.estimator,
            f(r.position_rmse_m, 4),
            r.position_max_m,
            100.0 * r.time_saturated_fraction,
            ch(&r.channels[0]),
            ch(&r.channels[1]),
            ch(&r.channels[2]),
            ch(&r.channels[3]),
            r.us_per_step
        );
    }
    s
}

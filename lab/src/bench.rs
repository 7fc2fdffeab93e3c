//! The benchmarks of `pida bench`: the estimators on UNGM (the in-loop quadcopter grid is
//! `bench_estimators`), the tuners, the controllers.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use controller::PidaGains;
use estimator::bench::{Kind, UNGM_GF, UNGM_PARTICLES, ungm_rmse};
use flight::{Context, Result};
use scenario::Scenario;
use serde::Serialize;
use sim::EstimatorKind;

#[derive(Serialize)]
struct UngmRow {
    estimator: &'static str,
    model_evaluations_per_step: usize,
    mean_rmse: f64,
    median_rmse: f64,
    us_per_step: f64,
}

/// The estimators on UNGM: prints the table, writes `<out>/bench_estimators.json` and `.md`.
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
    let delayed = delayed_ekf_rows();
    s.push_str(
        "\n## Delayed EKF: the present carried (default) against re-propagated from the horizon every step\n\n\
         The same 10 s attitude-held flight, samples every step arriving late, the two alternated in blocks of 500 steps.\n\n\
         | latency [ms] | carried [µs / update] | re-propagated [µs / update] | ratio |\n|---|---|---|---|\n",
    );
    for r in &delayed {
        let _ = writeln!(
            s,
            "| {} | {:.2} | {:.2} | {:.2} |",
            r.latency_ms,
            r.carried_us,
            r.re_propagated_us,
            r.re_propagated_us / r.carried_us
        );
    }
    let gf = gf_rows();
    s.push_str(
        "\n## The GF: seeded at the linearised mode (default) against issue 28's GF and the paper's literal reading\n\n\
         The same 6 s attitude-held flight (the loop's model), the three alternated in blocks of 500 steps; errors and \
         NEES against the truth from t = 1 s.\n\n\
         | GF | individuals × generations | µs / update | ratio to the default | diagonal NEES | altitude RMSE [m] | roll RMSE [rad] |\n|---|---|---|---|---|---|---|\n",
    );
    for r in &gf {
        let _ = writeln!(
            s,
            "| {} | {} × {} | {:.1} | {:.1} | {:.1} | {:.2e} | {:.2e} |",
            r.gf,
            r.population,
            r.generations,
            r.cost.us_per_update,
            r.cost.us_per_update / gf[0].cost.us_per_update,
            r.cost.nees,
            r.cost.altitude_rmse,
            r.cost.roll_rmse
        );
    }
    println!("{s}");
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    #[derive(Serialize)]
    struct All<'a> {
        ungm: &'a [UngmRow],
        delayed_ekf: &'a [DelayedEkfRow],
        gf: &'a [GfRow],
    }
    let json = out.join("bench_estimators.json");
    flight::write_atomic(
        &json,
        serde_json::to_string_pretty(&All {
            ungm: &ungm,
            delayed_ekf: &delayed,
            gf: &gf,
        })?,
    )?;
    flight::write_atomic(&out.join("bench_estimators.md"), &s)?;
    println!("written: {}", json.display());
    Ok(())
}

#[derive(Serialize)]
struct GfRow {
    gf: &'static str,
    population: usize,
    generations: usize,
    #[serde(flatten)]
    cost: GfCostRow,
}

#[derive(Serialize)]
struct GfCostRow {
    us_per_update: f64,
    nees: f64,
    altitude_rmse: f64,
    roll_rmse: f64,
}

/// The default GF, issue 28's (seeded at the prior, every generation) and the literal reading
/// (every individual drawn and propagated), on one flight, alternated.
fn gf_rows() -> Vec<GfRow> {
    use estimator::{GeneticConfig, Regeneration};
    // Each with the white acceleration its model was tuned with: the loop's for the default, 1e-3
    // (the margin its search noise needed) for issue 28's GF and the literal reading.
    let configs = [
        (
            "linearised seed (default)",
            GeneticConfig::default(),
            sim::GF_ACCEL_NOISE,
        ),
        ("prior seed (issue 28)", GeneticConfig::prior_seeded(), 1e-3),
        (
            "literal (every draw propagated)",
            GeneticConfig {
                regeneration: Regeneration::Random,
                ..GeneticConfig::prior_seeded()
            },
            1e-3,
        ),
    ];
    let cfgs: Vec<(GeneticConfig, f64)> = configs.iter().map(|(_, c, a)| (*c, *a)).collect();
    configs
        .iter()
        .zip(estimator::bench::gf_cost(&cfgs, 6_000))
        .map(|((name, c, _), r)| GfRow {
            gf: name,
            population: c.population,
            generations: c.generations,
            cost: GfCostRow {
                us_per_update: r.us_per_update,
                nees: r.nees,
                altitude_rmse: r.altitude_rmse,
                roll_rmse: r.roll_rmse,
            },
        })
        .collect()
}

#[derive(Serialize)]
struct DelayedEkfRow {
    latency_ms: usize,
    carried_us: f64,
    re_propagated_us: f64,
}

/// The delayed EKF's update cost at 0, 20, 50 and 100 ms of latency, both ways of bringing the
/// horizon to the present.
fn delayed_ekf_rows() -> Vec<DelayedEkfRow> {
    [0, 20, 50, 100]
        .into_iter()
        .map(|latency_ms| {
            let (carried_us, re_propagated_us) = estimator::bench::delayed_ekf_cost(latency_ms, 10_000);
            DelayedEkfRow {
                latency_ms,
                carried_us,
                re_propagated_us,
            }
        })
        .collect()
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
    flight::write_atomic(
        &out.join("bench_tuners.json"),
        serde_json::to_string_pretty(&rows)?,
    )?;
    flight::write_atomic(&out.join("bench_tuners.md"), &s)?;
    Ok(())
}

/// The gains sets `pida bench controllers` flies: PIDA with the paper's and with its tuned gains,
/// the cascade and SE(3) with their hand-designed and their tuned gains.
pub fn lineup() -> Result<Vec<(String, controller::ControllerGains)>> {
    use controller::ControllerGains;
    use controller::lineup::{
        CASCADE_GAINS, CASCADE_TUNED_GAINS, PIDA_TUNED_GAINS, SE3_GAINS, SE3_TUNED_GAINS,
    };
    let mut v = vec![("paper.toml".to_owned(), ControllerGains::Pida(PidaGains::paper()))];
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

/// `pida bench controllers`: every controller × {step, spiral, hold-disturbance, hold-noise, the
/// step on a realistic yaw coefficient, the spiral in wind and the step with a gust} ×
/// estimator {none, ekf, gf}, seeds 1..=`seeds`, medians; `<out>/bench_controllers.{json,md}`.
/// Flights run one after the other so that µs/step is measured on an otherwise idle loop.
/// `duration` (s) cuts every scenario that is longer to that length: a quick look at the whole
/// table (the table's title says so), not the numbers of record.
pub fn controllers(out: &Path, seeds: u64, duration: Option<f64>) -> Result<()> {
    flight::ensure!((1..=1000).contains(&seeds), "--seeds must be in 1..=1000");
    if let Some(d) = duration {
        flight::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be a positive number of seconds, not {d}"
        );
    }
    let mut scenarios = [
        "step",
        "spiral",
        "hold-disturbance",
        "hold-noise",
        "step-realistic-c",
        "spiral-wind",
        "step-gust",
    ]
    .iter()
    .map(|n| Scenario::load(n))
    .collect::<Result<Vec<_>, _>>()?;
    if let Some(d) = duration {
        for sc in &mut scenarios {
            sc.duration = sc.duration.min(d);
            sc.validate("bench controllers --duration")?;
        }
    }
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
    let md = controllers_table(&rows, seeds, duration);
    println!("{md}");
    for (file, body) in [
        ("bench_controllers.json", serde_json::to_string_pretty(&rows)?),
        ("bench_controllers.md", md),
    ] {
        flight::write_atomic(&out.join(file), body)?;
    }
    Ok(())
}

fn controllers_table(rows: &[sim::lineup::BenchRow], seeds: u64, duration: Option<f64>) -> String {
    let f = |v: Option<f64>, d: usize| v.map_or("-".to_owned(), |x| format!("{x:.d$}"));
    let cut = duration.map_or(String::new(), |d| {
        format!(", every scenario cut to at most {d} s (a quick look, not the numbers of record)")
    });
    let mut s = format!(
        "# Controllers: medians over seeds 1..={seeds}{cut}\n\nSaturated: the fraction of the flight with the mixer cutting the demand. Per channel: overshoot % / 2 % settling s (bang-bang bound s).\n\n| controller | gains | scenario | estimator | position RMSE m | max m | saturated % | roll | pitch | yaw | altitude | µs/step |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n"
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

//! `pida bench air`: what the air and the powertrain cost a step. The in-process loop (the cascade
//! controller, no estimator: the cheapest loop, where the plant's share is largest) flies the 60 s
//! spiral on the paper's plant and `spiral-wind` with everything on (frame and rotor drag, a
//! steady wind, Dryden turbulence, a gust, 20 ms motor lag, a 3-cell battery), alternated, medians
//! of `rounds` pairs; then the plant alone, stepped with the same commands in both settings. The
//! ratios are read within one run (the machine is shared: absolute times drift, ratios less).

use std::path::Path;
use std::time::Instant;

use flight::Result;
use plant::wind::{Gust, WindSettings};
use plant::{Params, Plant, State};
use scenario::Scenario;
use sim::EstimatorKind;
use sim::lineup::median;

/// The "everything on" flight: the spiral of `spiral-wind` (its drag, battery, steady wind and
/// Dryden turbulence) with 20 ms motor lag and a gust blowing at 20 s as well.
fn everything() -> Result<Scenario> {
    let mut sc = Scenario::load("spiral-wind")?;
    sc.name = "spiral-air".into();
    sc.plant.motor_time_constant = 0.02;
    sc.wind.gusts.push(Gust {
        start: 20.0,
        length: 1.0,
        velocity: [0.0, 4.0, 0.0],
        returns: true,
    });
    sc.validate("bench air")?;
    Ok(sc)
}

/// One measured pair of settings.
#[derive(serde::Serialize)]
struct Pair {
    what: String,
    off_us_per_step: f64,
    on_us_per_step: f64,
    ratio: f64,
}

/// Runs the benchmark and writes `<out>/bench_air.{json,md}`.
pub fn run(out: &Path, rounds: usize) -> Result<()> {
    flight::ensure!((1..=100).contains(&rounds), "--rounds must be in 1..=100");
    let off = Scenario::load("spiral")?;
    let on = everything()?;
    let gains = controller::ControllerGains::shipped(controller::ControllerKind::Cascade);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        a.push(sim::lineup::bench_row(&off, &gains, "cascade", EstimatorKind::None, 1)?.us_per_step);
        b.push(sim::lineup::bench_row(&on, &gains, "cascade", EstimatorKind::None, 1)?.us_per_step);
    }
    let mut pairs = vec![pair("closed loop (cascade, no estimator), 60 s spiral", a, b)];

    let steps = 200_000;
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        a.push(plant_alone(&off.plant_params(), &WindSettings::default(), steps)?);
        b.push(plant_alone(&on.plant_params(), &on.wind, steps)?);
    }
    pairs.push(pair("plant alone (Plant::step, 1 ms), 200,000 steps", a, b));

    let mut md = format!(
        "# The air's cost: everything on (drag, steady wind, Dryden, a gust, 20 ms motor lag, a 3-cell battery) against the paper's plant\n\nMedians of {rounds} alternated rounds, in one run.\n\n| what | off µs/step | on µs/step | ratio |\n|---|---|---|---|\n"
    );
    for p in &pairs {
        md.push_str(&format!(
            "| {} | {:.3} | {:.3} | {:.3} |\n",
            p.what, p.off_us_per_step, p.on_us_per_step, p.ratio
        ));
    }
    println!("{md}");
    std::fs::create_dir_all(out)?;
    flight::write_atomic(&out.join("bench_air.json"), serde_json::to_string_pretty(&pairs)?)?;
    flight::write_atomic(&out.join("bench_air.md"), md)?;
    Ok(())
}

fn pair(what: &str, off: Vec<f64>, on: Vec<f64>) -> Pair {
    let (off, on) = (median(off), median(on));
    Pair {
        what: what.to_owned(),
        off_us_per_step: off,
        on_us_per_step: on,
        ratio: on / off,
    }
}

/// µs per `Plant::step` of 1 ms with slowly varying commands near hover.
fn plant_alone(params: &Params, wind: &WindSettings, steps: u64) -> Result<f64> {
    let mut p =
        Plant::new(params.clone(), State::hover(0.0, 0.0, 50.0, 0.0), 1)?.with_wind(wind.clone(), 1)?;
    let hover = params.hover_thrust_per_rotor();
    let start = Instant::now();
    for k in 0..steps {
        let d = 0.01 * ((k as f64) * 1e-3).sin();
        p.step([hover + d, hover - d, hover + d, hover - d], 1e-3)?;
    }
    Ok(start.elapsed().as_secs_f64() * 1e6 / steps as f64)
}

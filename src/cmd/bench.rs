//! `pida bench`: the benchmarks, each writing its JSON and Markdown into a folder.

use std::path::PathBuf;

use anyhow::Result;
use lab::{
    bench, bench_air, bench_components, bench_estimators, bench_handover, bench_live, bench_lockstep,
    bench_soak,
};

/// `pida bench`'s arguments.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// What to benchmark.
    pub what: BenchWhat,
    /// Folder for the JSON (created if missing).
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// `controllers`, `estimators`: seeds 1..=N per row.
    #[arg(long, default_value_t = 5)]
    pub seeds: u64,
    /// `controllers`: cut every scenario longer than S seconds to S (a quick look at the table).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// `soak`: steps of the run (the spiral, lengthened).
    #[arg(long, default_value_t = 1_000_000)]
    pub steps: u64,
    /// `handover`: how many kills (and replacements) to time.
    #[arg(long, default_value_t = 10)]
    pub kills: usize,
    /// `live`, `air`: flights with and without the viewer (the air), alternated (medians).
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// `lockstep`: also trace every three-process run (send and receive marks of each step in
    /// each process, on one clock) and say where a step's time goes, segment by segment.
    #[arg(long)]
    pub trace: bool,
    /// `estimators`: the estimators of the in-loop grid (comma-separated).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "none,kf,ekf,ekf-params,ekf-classic,pf,gf,gf-params"
    )]
    pub estimators: Vec<sim::EstimatorKind>,
    /// `estimators`: the controllers of the in-loop grid (pida-tuned, cascade, se3; the tuned gains).
    #[arg(long, value_delimiter = ',', default_value = "pida-tuned,cascade,se3")]
    pub controllers: Vec<String>,
    /// `estimators`: the axes of the in-loop grid: scenarios (step, spiral, step-payload,
    /// step_dropout), latency (step at 0/20/50/100 ms), mass (step, plant ±0.5/1/2/5/15 % off).
    #[arg(long, value_delimiter = ',', default_value = "scenarios,latency,mass")]
    pub axes: Vec<String>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum BenchWhat {
    /// Every estimator on UNGM (50 runs), then in the loop: every estimator × {step, spiral,
    /// step-payload, step_dropout, latency 0/20/50/100 ms, model mass ±0.5/1/2/5/15 %} ×
    /// controllers × seeds 1..=--seeds, against the truth and its own σ (NEES).
    Estimators,
    /// SDSA, Nelder-Mead, CMA-ES and random search on Sphere, Rosenbrock, Rastrigin and Ackley.
    Tuners,
    /// The 60 s spiral over zenoh (one process; three processes pinned and unpinned) against
    /// zenoh's raw round trip.
    Lockstep,
    /// Every controller × {step, spiral, hold-disturbance, hold-noise, step-realistic-c,
    /// spiral-wind, step-gust} × estimator {none, ekf, gf}.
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
    /// Each controller of the line-up and the none, EKF and PF estimators, native and as our own
    /// component FMU hosted through fmu-host, on the same inputs (the spiral's), alternated in
    /// blocks of 2,000 steps: µs a step, the FMU's overhead and the ratio; every answer checked
    /// equal to the bit.
    Components,
    /// The step with the air and the powertrain on (drag, wind, Dryden, a gust, motor lag, a
    /// battery) against the paper's plant: the in-process loop and the plant alone, ratios.
    Air,
}

/// `pida bench-pong`'s arguments.
#[derive(clap::Args)]
pub struct PongArgs {
    /// Endpoint to listen on.
    #[arg(long)]
    pub listen: String,
    /// Key namespace.
    #[arg(long)]
    pub run_id: String,
    /// Pings to answer before leaving.
    #[arg(long)]
    pub rounds: usize,
    /// zenoh's low-latency transport (QoS off).
    #[arg(long)]
    pub zenoh_low_latency: bool,
}

/// Runs one benchmark.
pub fn run(a: BenchArgs) -> Result<()> {
    let out = &a.out;
    match a.what {
        BenchWhat::Estimators => {
            bench::estimators(out)?;
            bench_estimators::run(
                out,
                &bench_estimators::Grid {
                    estimators: a.estimators,
                    controllers: a.controllers,
                    seeds: a.seeds,
                    axes: a.axes,
                },
            )?;
        }
        BenchWhat::Tuners => bench::tuners(out)?,
        BenchWhat::Lockstep => bench_lockstep::run(out, a.trace)?,
        BenchWhat::Controllers => bench::controllers(out, a.seeds, a.duration)?,
        BenchWhat::Soak => bench_soak::run(out, a.steps)?,
        BenchWhat::Handover => bench_handover::run(out, a.kills)?,
        BenchWhat::Live => bench_live::run(out, a.rounds)?,
        BenchWhat::Air => bench_air::run(out, a.rounds)?,
        BenchWhat::Components => {
            bench_components::run(out)?;
        }
    }
    Ok(())
}

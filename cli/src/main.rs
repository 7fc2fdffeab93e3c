//! # pida: the command line of pida-cosim
//!
//! Job: turn scenario and gains files into runs and results folders. It is the only place that wires
//! the algorithm crates, the bridge and the FMU packaging together, and the only place that uses
//! `anyhow`.
//!
//! May depend on: every workspace crate. Nothing depends on it.

mod plots;
mod run;
mod stability;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use controller::Gains;
use scenario::{BUILTIN, Scenario};
use sim::Outcome;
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
    /// Run the paper's experiments (hover, disturbance, step, spiral) and the derivative-mode
    /// comparison; every result goes into one folder.
    Paper {
        /// Results folder (created if missing).
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Seed for every random draw (default: each scenario's own seed).
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Package the plant as an FMI 2.0 Co-Simulation FMU (`cargo build --release -p fmu` first, or
    /// use scripts/fmu.sh which does both).
    Fmu {
        /// The built cdylib (default: libfmu.so next to this executable).
        #[arg(long)]
        lib: Option<PathBuf>,
        /// The archive to write.
        #[arg(long, default_value = "quadcopter.fmu")]
        out: PathBuf,
    },
    /// Linearise about hover (or a state file), and report closed-loop eigenvalues, per-channel margins
    /// and the Lyapunov certificate AᵀP + PA = −I.
    Stability {
        /// Gains file (default: the shipped gains/paper.toml).
        #[arg(long)]
        gains: Option<PathBuf>,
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
        /// Gains file (default: the shipped gains/paper.toml).
        #[arg(long)]
        gains: Option<PathBuf>,
        /// Seed for every random draw (default: the scenario's own seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Results folder (created if missing).
        #[arg(long, default_value = "results")]
        out: PathBuf,
    },
}

fn main() -> std::process::ExitCode {
    match run_cli(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}` prints the whole context chain on one line; no backtrace noise for user errors.
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn load_gains(path: Option<&Path>) -> Result<(Gains, String)> {
    match path {
        None => Ok((Gains::paper(), "paper".to_owned())),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let label = p
                .file_stem()
                .map_or_else(|| "gains".into(), |s| s.to_string_lossy().into_owned());
            Ok((Gains::from_toml_str(&text, &p.display().to_string())?, label))
        }
    }
}

fn run_cli(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Paper { out, seed } => {
            let (gains, label) = load_gains(None)?;
            let all: Vec<String> = BUILTIN.iter().map(|(n, _)| (*n).to_owned()).collect();
            let mut metrics = fly_many(&all, &gains, &label, seed, &out)?;
            // The paper's literal law (derivative and acceleration on the error) against ours.
            let step = Scenario::load("step")?;
            let seed_step = seed.unwrap_or(step.seed);
            let literal_gains = Gains::paper_literal();
            let ours = run::fly(&step, &gains, &label, seed_step)?;
            let literal = run::fly(&step, &literal_gains, "paper-literal", seed_step)?;
            let f = out.join("step_overlay_derivative_mode.png");
            plots::overlay(
                &f,
                "step: D/A terms on the measurement (paper.toml) vs on the error (the paper's literal law)",
                &[
                    ("on the measurement", &ours.samples),
                    ("on the error (literal)", &literal.samples),
                ],
            )?;
            run::write_csv(&out.join("step_paper-literal.csv"), &literal.samples)?;
            metrics.push(literal.metrics);
            write_metrics(&out, &metrics)?;
            println!("overlay: {}", f.display());
            println!("results written to {}", out.display());
        }
        Command::Stability { gains, at, out } => {
            let (gains, _) = load_gains(gains.as_deref())?;
            stability::run(&gains, &at, &out)?;
        }
        Command::Fmu { lib, out } => {
            let lib = match lib {
                Some(l) => l,
                None => std::env::current_exe()?.with_file_name("libfmu.so"),
            };
            fmu::package::write_fmu(&lib, &out)?;
            println!("wrote {} (GUID {})", out.display(), fmu::xml::guid());
        }
        Command::Fly {
            scenarios,
            all,
            gains,
            seed,
            out,
        } => {
            let (gains, label) = load_gains(gains.as_deref())?;
            let names: Vec<String> = if all {
                BUILTIN.iter().map(|(n, _)| (*n).to_owned()).collect()
            } else if scenarios.is_empty() {
                bail!("name a scenario (hover, disturbance, step, spiral or a TOML file), or pass --all");
            } else {
                scenarios
            };
            let metrics = fly_many(&names, &gains, &label, seed, &out)?;
            write_metrics(&out, &metrics)?;
            println!("results written to {}", out.display());
        }
    }
    Ok(())
}

/// Loads every scenario first (so a bad file fails before anything is written), then flies each.
fn fly_many(
    names: &[String],
    gains: &Gains,
    label: &str,
    seed: Option<u64>,
    out: &Path,
) -> Result<Vec<RunMetrics>> {
    let scenarios = names
        .iter()
        .map(|n| Scenario::load(n))
        .collect::<Result<Vec<_>, _>>()?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut all = Vec::new();
    for scenario in &scenarios {
        let seed = seed.unwrap_or(scenario.seed);
        let flight = run::fly(scenario, gains, label, seed)?;
        let csv = out.join(format!("{}.csv", scenario.name));
        run::write_csv(&csv, &flight.samples)?;
        let figures = plots::flight_figures(out, &scenario.name, &scenario.name, &flight.samples)?;
        let json = out.join(format!("{}_metrics.json", scenario.name));
        std::fs::write(&json, serde_json::to_string_pretty(&flight.metrics)?)
            .with_context(|| format!("writing {}", json.display()))?;
        match &flight.outcome {
            Outcome::Completed => println!(
                "{}: {} steps, seed {seed}: {}",
                scenario.name,
                scenario.steps(),
                csv.display()
            ),
            Outcome::Stopped { t, reason } => {
                println!(
                    "{}: stopped at t = {t} s ({reason}); the record up to there is kept: {}",
                    scenario.name,
                    csv.display()
                )
            }
        }
        println!("  figures: {}", figures.join(", "));
        all.push(flight.metrics);
    }
    Ok(all)
}

fn write_metrics(out: &Path, metrics: &[RunMetrics]) -> Result<()> {
    let refs: Vec<&RunMetrics> = metrics.iter().collect();
    let table = run::metrics_table(&refs);
    println!("{table}");
    std::fs::write(out.join("metrics.md"), &table).context("writing metrics.md")?;
    std::fs::write(out.join("metrics.json"), serde_json::to_string_pretty(metrics)?)
        .context("writing metrics.json")?;
    Ok(())
}

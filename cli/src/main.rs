//! # pida: the command line of pida-cosim
//!
//! Job: turn scenario files into runs and results folders. It is the only place that wires the
//! algorithm crates, the bridge and the FMU packaging together, and the only place that uses `anyhow`.
//!
//! May depend on: every workspace crate. Nothing depends on it.

mod open_loop;

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use scenario::{Control, Scenario};

/// Co-simulation of the PIDA quadcopter flight stack.
#[derive(Parser)]
#[command(name = "pida", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the paper's experiments and write every result into one folder.
    Paper {
        /// Results folder (created if missing).
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Seed for every random draw (default: each scenario's own seed).
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Fly one scenario: a built-in name (hover, disturbance, step, spiral) or a path to a TOML file.
    Fly {
        /// Scenario name or file.
        scenario: String,
        /// Seed for every random draw (default: the scenario's own seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Results folder (created if missing).
        #[arg(long, default_value = "results")]
        out: PathBuf,
    },
}

fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}` prints the whole context chain on one line; no backtrace noise for user errors.
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Paper { out, seed } => {
            // The closed-loop experiments (step, spiral) join this list when the controller lands.
            let mut summaries = Vec::new();
            for name in ["hover", "disturbance"] {
                let scenario = Scenario::load(name)?;
                summaries.push(fly(&scenario, seed, &out)?);
            }
            let table = open_loop::summary_table(&summaries);
            std::fs::write(out.join("summary.md"), &table)
                .with_context(|| format!("writing {}", out.join("summary.md").display()))?;
            println!("{table}");
            println!("results written to {}", out.display());
        }
        Command::Fly { scenario, seed, out } => {
            let scenario = Scenario::load(&scenario)?;
            let summary = fly(&scenario, seed, &out)?;
            println!("{}", open_loop::summary_table(std::slice::from_ref(&summary)));
        }
    }
    Ok(())
}

fn fly(scenario: &Scenario, seed: Option<u64>, out: &std::path::Path) -> Result<open_loop::Summary> {
    match scenario.control {
        Control::None => open_loop::run(scenario, seed.unwrap_or(scenario.seed), out),
        Control::Pida => bail!(
            "scenario `{}` needs the PIDA controller, which this build does not have yet (it lands with \
             the controller issue); open-loop scenarios (control = \"none\") run today",
            scenario.name
        ),
    }
}

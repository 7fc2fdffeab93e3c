//! # pida: the command line of pida-cosim
//!
//! Job: command-line arguments into the libraries' options, and their errors into exit codes (130
//! for Ctrl-C). What a command does lives in the libraries: `flight` (a flight, its results folder,
//! the peers, tuning) and `lab` (the paper and the benchmarks). The only crate that uses `anyhow`.
//!
//! May depend on: every workspace crate. Nothing depends on it.

mod cmd;
mod interrupt;

use clap::Parser;

/// Co-simulation of the PIDA quadcopter flight stack.
#[derive(Parser)]
#[command(name = "pida", version, about)]
struct Cli {
    #[command(subcommand)]
    command: cmd::Command,
}

/// The command line's definitions (what `--help` and docs/commands.md say).
fn cli() -> clap::Command {
    <Cli as clap::CommandFactory>::command()
}

fn main() -> std::process::ExitCode {
    // zenoh tells refused connections (authentication, TLS, access control) only in its log.
    bridge::net::install_diagnostics();
    match cmd::run(Cli::parse().command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}` prints the whole context chain on one line; no backtrace noise for user errors.
            eprintln!("error: {e:#}");
            let interrupted = e.chain().any(|c| {
                c.downcast_ref::<flight::Error>()
                    .is_some_and(flight::Error::is_interrupted)
            });
            if interrupted || interrupt::requested() {
                std::process::ExitCode::from(interrupt::EXIT_CODE)
            } else {
                std::process::ExitCode::FAILURE
            }
        }
    }
}

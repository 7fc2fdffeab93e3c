//! One module per verb whose arguments are the binary's own; the others take the library's option
//! types as they are (their clap form is the libraries' `cli` feature).

pub mod bench;
pub mod campaign;
pub mod docs;
pub mod fly;
pub mod fmu;
pub mod ssp;
pub mod stability;

use anyhow::Result;

use crate::interrupt;
use clap::Subcommand;

/// The verbs.
#[derive(Subcommand)]
pub enum Command {
    /// Run the paper's experiments (hover, disturbance, step, spiral, the missing-measurement
    /// sweep) and ours; write every figure of the paper (fig02…fig12), ours, the metrics and the
    /// claims table (paper.md) into one folder.
    Paper(lab::paper::PaperArgs),
    /// Package the plant as an FMU: FMI 2.0 Co-Simulation and Model Exchange (`--fmi 2`, the
    /// default) or FMI 3.0 Co-Simulation (`--fmi 3`), from the same library
    /// (`cargo build --release -p fmu` first, or use scripts/fmu.sh which does both).
    Fmu(fmu::FmuArgs),
    /// Write the closed loop of a scenario as a system for other masters: an SSP 1.0 package (its
    /// SystemStructure.ssd, the plant, estimator, controller and reference FMUs under resources/)
    /// and libcosim's OspSystemStructure.xml. They are Jacobi masters: compare with
    /// `pida fly --schedule jacobi --transport in-process`.
    Ssp(ssp::SspArgs),
    /// Linearise about hover (or a state file), and report closed-loop eigenvalues, per-channel margins
    /// and the Lyapunov certificate AᵀP + PA = −I.
    Stability(stability::StabilityArgs),
    /// Fly scenarios: built-in names (hover, disturbance, step, spiral) or TOML files.
    Fly(fly::FlyArgs),
    /// Host the plant FMU and coordinate one lockstep run whose estimator and controller are zenoh
    /// peers elsewhere (`pida peer`, a Python peer, another machine). Writes what `fly` writes.
    Bridge(fly::BridgeArgs),
    /// Serve one component (estimator or controller) of a lockstep run as a zenoh peer.
    Peer(flight::peers::PeerArgs),
    /// Swap a running run's controller: this process joins as a standby, asks for the swap at
    /// `--at` (simulation time), takes the role there (with the old one's state when it runs the
    /// same controller), and serves it to the end.
    Swap(flight::peers::SwapArgs),
    /// Watch a running run from anywhere on the zenoh network: its telemetry as MCAP (--mcap) and/or
    /// live (--live); marked partial when started mid-run.
    Observe(flight::observe::ObserveArgs),
    /// Serve tuning evaluations to `pida tune --workers` and campaign runs to `pida campaign run
    /// --workers` over zenoh (until Ctrl-C).
    Worker(flight::worker::WorkerArgs),
    /// Feed a recording's inputs to a live component and report the first step where its outputs
    /// differ from the recorded ones (or "identical, N steps").
    Replay(flight::peers::ReplayArgs),
    /// The far end of `pida bench lockstep`'s raw round trip (echoes pings).
    #[command(hide = true)]
    BenchPong(bench::PongArgs),
    /// Tune any controller's gains (PIDA, cascade, SE(3)) with SDSA on one or more scenarios, in
    /// process or over zenoh workers (Ctrl-C writes a checkpoint; --resume continues it).
    Tune(flight::tune::TuneArgs),
    /// Campaigns: a grid of flights (scenarios × controllers × estimators × seeds × plant
    /// perturbations) in a file, planned with stable ids, run as shards locally, on Slurm or
    /// Kubernetes, resumed after a kill, merged into one table (Parquet, CSV, a Markdown summary).
    #[command(subcommand)]
    Campaign(campaign::CampaignCommand),
    /// Benchmarks: `estimators`, `tuners`, `lockstep`, `controllers`, `soak`, `handover`, `live`.
    Bench(bench::BenchArgs),
    /// Print docs/commands.md: every verb and option, from these definitions.
    CommandsMd,
}

/// Runs one verb; the long ones stop cleanly at Ctrl-C (their cancel flag is the handler's).
pub fn run(command: Command) -> Result<()> {
    match command {
        Command::Paper(mut a) => {
            a.lockstep.cancel = interrupt::flag();
            lab::paper::run(&a)?
        }
        Command::Fmu(a) => fmu::run(a)?,
        Command::Ssp(a) => ssp::run(a)?,
        Command::Stability(a) => stability::run(a)?,
        Command::Fly(a) => fly::fly(a)?,
        Command::Bridge(a) => fly::bridge(a)?,
        Command::Peer(mut a) => {
            a.common.cancel = interrupt::flag();
            flight::peers::peer(&a)?
        }
        Command::Swap(mut a) => {
            a.peer.cancel = interrupt::flag();
            flight::peers::swap(&a)?
        }
        Command::Observe(mut a) => {
            a.cancel = interrupt::flag();
            flight::observe::run(&a)?
        }
        Command::Worker(mut a) => {
            a.cancel = interrupt::flag();
            flight::worker::worker(&a)?
        }
        Command::Replay(a) => replay(&a)?,
        Command::BenchPong(a) => {
            lab::bench_lockstep::pong(&a.listen, &a.run_id, a.rounds, a.zenoh_low_latency)?
        }
        Command::Tune(mut a) => {
            a.cancel = interrupt::flag();
            flight::tune::run(a)?
        }
        Command::Campaign(c) => campaign::run(c)?,
        Command::Bench(a) => bench::run(a)?,
        Command::CommandsMd => print!("{}", docs::markdown(&crate::cli())),
    }
    Ok(())
}

/// `pida replay`: the report on stdout, an error (exit 1) when the live component differs.
fn replay(a: &flight::peers::ReplayArgs) -> anyhow::Result<()> {
    let r = flight::peers::replay(a)?;
    if !r.complete {
        eprintln!(
            "replay: {} has no end line (an interrupted recording)",
            a.recording.display()
        );
    }
    println!(
        "replay of the {} ({}): {}",
        r.role,
        a.recording.display(),
        r.report
    );
    if r.report.first.is_some() {
        anyhow::bail!("the live {} differs from the recording", r.role);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::Parser as _;

    fn parse(args: &[&str]) -> super::Command {
        crate::Cli::try_parse_from(std::iter::once("pida").chain(args.iter().copied()))
            .unwrap_or_else(|e| panic!("{e}"))
            .command
    }

    /// The options' `Default` is what the command line means with no option given: the library's
    /// tests (the paper's, the transports') fly with `Default`, so they test what a user runs.
    #[test]
    fn the_libraries_defaults_are_the_command_lines() {
        let super::Command::Paper(p) = parse(&["paper"]) else {
            unreachable!("`pida paper` parses as the paper")
        };
        assert_eq!(p.out, std::path::PathBuf::from("results"));
        assert_eq!((p.seed, p.tune), (None, false));
        assert_eq!(
            format!("{:?}", p.lockstep),
            format!("{:?}", flight::LockstepArgs::default())
        );
        let super::Command::Tune(t) = parse(&["tune"]) else {
            unreachable!("`pida tune` parses as tuning")
        };
        assert_eq!(
            format!("{t:?}"),
            format!("{:?}", flight::tune::TuneArgs::default())
        );
    }
}

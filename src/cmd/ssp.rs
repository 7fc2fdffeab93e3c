//! `pida ssp`: the closed loop of a scenario as a system for other masters (SSP 1.0 and libcosim's
//! OSP system structure), the four FMUs beside it.

use std::path::PathBuf;

use anyhow::{Context, Result};

/// `pida ssp`'s arguments.
#[derive(clap::Args)]
pub struct SspArgs {
    /// The scenario (a built-in name or a TOML file).
    pub scenario: String,
    /// The folder to write: SystemStructure.ssd, resources/{plant,estimator,controller,reference}.fmu,
    /// OspSystemStructure.xml and <scenario>.ssp (the same package zipped).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// The controller (default pida with the paper's gains).
    #[arg(long)]
    pub controller: Option<controller::ControllerKind>,
    /// The controller's gains file (any controller's).
    #[arg(long, value_name = "FILE")]
    pub gains: Option<PathBuf>,
    /// The estimator.
    #[arg(long, default_value = "none")]
    pub estimator: sim::EstimatorKind,
    /// The seed of every random draw (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// The plant FMU (default: the packaged quadcopter.fmu).
    #[arg(long, value_name = "FMU")]
    pub fmu: Option<PathBuf>,
}

/// Writes the system.
pub fn run(a: SspArgs) -> Result<()> {
    let scenario = scenario::Scenario::load(&a.scenario)?;
    let (gains, _) = flight::load_controller(a.controller, a.gains.as_deref())?;
    let plant = match a.fmu {
        Some(p) => p,
        None => flight::lockstep::packaged_fmu()?,
    };
    let library = flight::fmu_component::built_library().context(
        "no built libcomponent_fmu.so beside this executable: build it with `cargo build --release -p component-fmu`",
    )?;
    let seed = a.seed.unwrap_or(scenario.seed);
    let files = flight::ssp::write_ssp(&a.out, &scenario, &gains, a.estimator, seed, &plant, &library)?;
    println!(
        "wrote {} and {} (the FMUs under {}), and {}",
        files.ssd.display(),
        files.osp.display(),
        files.dir.join("resources").display(),
        files.archive.display()
    );
    Ok(())
}

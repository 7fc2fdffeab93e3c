//! `pida stability`: the closed loop linearised, its eigenvalues, margins and Lyapunov certificate.

use std::path::PathBuf;

use anyhow::Result;
use controller::ControllerKind;

/// `pida stability`'s arguments.
#[derive(clap::Args)]
pub struct StabilityArgs {
    /// Gains file of any controller (default: the shipped gains of --controller: the paper's for pida, gains/<controller>-tuned.toml for cascade and se3).
    #[arg(long)]
    pub gains: Option<PathBuf>,
    /// The controller: pida (default, the paper's gains), cascade, se3.
    #[arg(long)]
    pub controller: Option<ControllerKind>,
    /// `hover` (50 m, level) or a TOML file with an `[initial]`-style state (position, altitude,
    /// attitude_deg, body_velocity, body_rates).
    #[arg(long, default_value = "hover")]
    pub at: String,
    /// Folder for stability.json (created if missing).
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
}

/// Writes stability.json for the chosen controller at the chosen state.
pub fn run(a: StabilityArgs) -> Result<()> {
    let (gains, _) = flight::load_controller(a.controller, a.gains.as_deref())?;
    flight::stability::run(&gains, &a.at, &a.out)?;
    Ok(())
}

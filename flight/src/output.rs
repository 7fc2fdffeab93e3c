//! What a flight leaves besides its figures and metrics, and how it is shown while it flies: the CSV's
//! decimation and compression, the MCAP file, the live view and the pace. One set of options for
//! `fly`, `bridge` and `paper` (flattened into [`crate::lockstep::LockstepArgs`]).

use std::path::PathBuf;

/// The output options.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct OutputArgs {
    /// Write the flight (one scenario) as an MCAP file too (Foxglove, PlotJuggler): one channel per
    /// signal group, JSON with schemas, zstd chunks, log time = simulation time. (`pida paper` writes
    /// one per flight, `<name>.mcap`, without this option.)
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    pub mcap: Option<PathBuf>,
    /// Keep every N-th step in the CSV and MCAP files (1: every step; `pida paper` defaults to
    /// 10, i.e. 100 Hz). The metrics always use every step; the figures every step of a flight up
    /// to 16,384 steps, a uniform decimation (every 2nd, 4th, … step) of a longer one.
    #[cfg_attr(feature = "cli", arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..)))]
    pub csv_every: Option<u64>,
    /// Write the CSV gzip-compressed (`<name>.csv.gz`; pandas, R and zcat read it as is).
    /// `pida paper` does by default; `--csv-plain` turns it off.
    #[cfg_attr(feature = "cli", arg(long, conflicts_with = "csv_plain"))]
    pub csv_gzip: bool,
    /// `pida paper`: plain CSV files (`<name>.csv`) instead of gzip-compressed ones.
    #[cfg_attr(feature = "cli", arg(long))]
    pub csv_plain: bool,
    /// The live view.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub view: crate::live::LiveArgs,
    /// Fly at most X times real time (1: real time, to watch it live; 0: as fast as it goes). The
    /// results do not depend on it.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 0.0, value_name = "X", value_parser = parse_pace))]
    pub pace: f64,
    /// Set by `pida paper`: its defaults ([`OutputArgs::paper_files`]).
    #[cfg_attr(feature = "cli", arg(skip))]
    pub paper: bool,
}

impl Default for OutputArgs {
    fn default() -> Self {
        Self {
            mcap: None,
            csv_every: None,
            csv_gzip: false,
            csv_plain: false,
            view: crate::live::LiveArgs::default(),
            pace: 0.0,
            paper: false,
        }
    }
}

#[cfg(feature = "cli")]
fn parse_pace(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x >= 0.0 => Ok(x),
        _ => Err(format!("a non-negative number (times real time), not `{s}`")),
    }
}

/// How the CSV and MCAP files of a command are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Files {
    /// Every N-th step.
    pub every: u64,
    /// gzip the CSV.
    pub gzip: bool,
    /// An MCAP per flight beside its CSV (`pida paper`).
    pub mcap_per_flight: bool,
}

impl OutputArgs {
    /// The files of `pida fly` / `pida bridge`: every step, plain CSV, unless asked; `pida
    /// paper`'s own defaults for it.
    pub fn files(&self) -> Files {
        if self.paper {
            return self.paper_files();
        }
        Files {
            every: self.csv_every.unwrap_or(1),
            gzip: self.csv_gzip,
            mcap_per_flight: false,
        }
    }

    /// The files of `pida paper`: results a user can keep (100 Hz, gzip, an MCAP per flight).
    fn paper_files(&self) -> Files {
        Files {
            every: self.csv_every.unwrap_or(PAPER_EVERY),
            gzip: !self.csv_plain,
            mcap_per_flight: true,
        }
    }
}

/// `pida paper`'s default decimation: 100 Hz rows, enough for every figure's resolution.
pub const PAPER_EVERY: u64 = 10;

impl Files {
    /// The CSV's name for the stem `stem` (`.csv`, or `.csv.gz`), and the other format's name (a
    /// complete run removes it, so a folder never holds two different results of one name).
    pub fn csv_names(&self, stem: &str) -> (String, String) {
        let (plain, gz) = (format!("{stem}.csv"), format!("{stem}.csv.gz"));
        if self.gzip { (gz, plain) } else { (plain, gz) }
    }
}

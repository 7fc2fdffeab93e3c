//! # flight: a flight of pida-cosim as a value, flown and written into a results folder
//!
//! Job: everything an application does with the algorithm crates, the bridge and the FMU
//! packaging, so that the `pida` binary, the Python package and a user's program share it: a
//! flight over either transport ([`fly::fly`]: in process or a zenoh lockstep, the FMU hosted by the
//! coordinator), its results folder ([`results`]: CSV, metrics, MCAP, figures, `.incomplete` files,
//! one atomic write), what watches it ([`mcap_out`]: the MCAP channels and their schemas,
//! [`live`]: the Foxglove live view), the zenoh lockstep ([`lockstep`]), the components served to
//! other runs and the replay of recordings ([`peers`]), observers ([`observe`]), tuning workers
//! ([`worker`]), tuning with checkpoints ([`tune`], [`tune_zenoh`]) and the stability report
//! ([`stability`]).
//!
//! May depend on: every algorithm crate, the bridge and the FMU host. Its command-line form
//! (clap derives on the option types) is behind the `cli` feature, which only the binary turns on.

pub mod campaign;
mod error;
pub mod figures;
pub mod fly;
pub mod fmu_component;
pub mod fmu_watch;
pub mod live;
pub mod lockstep;
pub mod mcap_out;
pub mod observe;
pub mod output;
pub mod peers;
pub mod results;
pub mod ssp;
pub mod stability;
pub mod tune;
pub mod tune_zenoh;
pub mod worker;

use std::path::{Path, PathBuf};

use controller::{ControllerGains, ControllerKind};

pub use error::{Context, Error, Result};
pub use fly::{Flight, FlightSpec, Sinks, fly};
pub use lockstep::{LockstepArgs, Transport};
pub use results::{ResultsFolder, Who};

/// A temporary name beside `path` that keeps its extension (`step.tmp-123.csv`: plotters picks the
/// image format from it), unique to this process.
pub fn temporary_beside(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(|| "out".into(), |s| s.to_string_lossy().into_owned());
    // The process id keeps processes apart, the count the threads of one (two tests packaging the
    // same FMU at once wrote one temporary file, and one's rename then failed).
    static COUNT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let id = format!("{}-{n}", std::process::id());
    let name = match path.extension() {
        Some(ext) => format!("{stem}.tmp-{id}.{}", ext.to_string_lossy()),
        None => format!("{stem}.tmp-{id}"),
    };
    path.with_file_name(name)
}

/// The one atomic write of every whole result file (CSV, JSON, Markdown, figures, the packaged FMU):
/// `write` fills a temporary file beside `path` ([`temporary_beside`]), which is renamed into place
/// when it succeeded and removed when not, so that a reader never sees half a file and a failure
/// never destroys an earlier complete one. (The recordings and the MCAP, written while a run goes,
/// keep their temporary file open for the run and rename it the same way when it ends.)
pub fn written_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = temporary_beside(path);
    let result = write(&tmp)
        .with_context(|| format!("writing {}", tmp.display()))
        .and_then(|()| std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display())));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes `bytes` to `path` atomically ([`written_atomically`]).
pub fn write_atomic(path: &Path, bytes: impl AsRef<[u8]>) -> Result<()> {
    written_atomically(path, |tmp| Ok(std::fs::write(tmp, bytes)?))
}

/// The controller and gains a command flies: a gains file (of any controller: its `controller` key
/// says which), or the shipped gains of `kind` (default PIDA with the paper's gains; the tuned files
/// for the cascade and SE(3)). Both given: the file must be for that controller. Returns them with a label for output names.
pub fn load_controller(
    kind: Option<ControllerKind>,
    path: Option<&Path>,
) -> Result<(ControllerGains, String)> {
    match path {
        None => {
            let kind = kind.unwrap_or_default();
            let label = match kind {
                ControllerKind::Pida => "paper".to_owned(),
                k => k.name().to_owned(),
            };
            Ok((ControllerGains::shipped(kind), label))
        }
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let label = p
                .file_stem()
                .map_or_else(|| "gains".into(), |s| s.to_string_lossy().into_owned());
            let g = ControllerGains::from_toml_str(&text, &p.display().to_string())?;
            if let Some(k) = kind
                && k != g.kind()
            {
                bail!(
                    "--controller {} but {} holds gains of controller `{}`",
                    k.name(),
                    p.display(),
                    g.kind().name()
                );
            }
            Ok((g, label))
        }
    }
}

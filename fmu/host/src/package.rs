//! Builds `quadcopter.fmu`: modelDescription.xml, binaries/linux64/quadcopter.so (the cdylib,
//! renamed: FMI wants no `lib` prefix), documentation/index.html; and its FMI 3.0 twin
//! `quadcopter-fmi3.fmu` from the same library (binaries/x86_64-linux/, the FMI 3 description).

use std::io::Write;
use std::path::Path;

use zip::write::SimpleFileOptions;

use fmu::xml::{MODEL_IDENTIFIER, documentation, model_description};

/// Why packaging failed.
#[derive(Debug, thiserror::Error)]
pub enum PackageError {
    /// The cdylib is missing.
    #[error("{0} not found: build it first with `cargo build --release -p fmu`")]
    MissingLibrary(String),
    /// Writing the archive failed.
    #[error("{path}: {message}")]
    Write {
        /// The archive.
        path: String,
        /// What went wrong.
        message: String,
    },
}

/// Which FMI version's archive to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FmiVersion {
    /// FMI 2.0 (Co-Simulation and Model Exchange): `quadcopter.fmu`.
    Two,
    /// FMI 3.0 (Co-Simulation): `quadcopter-fmi3.fmu`.
    Three,
}

impl FmiVersion {
    /// The model description, the binaries folder (the platform tuple) and the documentation.
    fn content(self) -> (String, &'static str, String) {
        match self {
            FmiVersion::Two => (model_description(), "linux64", documentation()),
            FmiVersion::Three => (
                fmu::fmi3::xml::model_description(),
                "x86_64-linux",
                documentation(),
            ),
        }
    }
}

/// Writes the FMI 2 `.fmu` archive at `out` from the built cdylib at `library`.
pub fn write_fmu(library: &Path, out: &Path) -> Result<(), PackageError> {
    write_fmu_version(library, out, FmiVersion::Two)
}

/// Writes the `.fmu` archive of `version` at `out` from the built cdylib at `library`.
pub fn write_fmu_version(library: &Path, out: &Path, version: FmiVersion) -> Result<(), PackageError> {
    let so =
        std::fs::read(library).map_err(|_| PackageError::MissingLibrary(library.display().to_string()))?;
    let err = |e: &dyn std::fmt::Display| PackageError::Write {
        path: out.display().to_string(),
        message: e.to_string(),
    };
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).map_err(|e| err(&e))?;
    }
    let file = std::fs::File::create(out).map_err(|e| err(&e))?;
    let mut zip = zip::ZipWriter::new(file);
    let opts = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    let (md, platform, doc) = version.content();
    let entries: [(String, &[u8]); 3] = [
        ("modelDescription.xml".into(), md.as_bytes()),
        (format!("binaries/{platform}/{MODEL_IDENTIFIER}.so"), &so),
        ("documentation/index.html".into(), doc.as_bytes()),
    ];
    for (name, data) in entries {
        zip.start_file(name, opts).map_err(|e| err(&e))?;
        zip.write_all(data).map_err(|e| err(&e))?;
    }
    zip.finish().map_err(|e| err(&e))?;
    Ok(())
}

/// Writes the same content unpacked into the folder `dir` (what a host extracts), for tests and
/// benchmarks that load the FMU without a zip round trip.
pub fn write_dir(library: &Path, dir: &Path) -> Result<(), PackageError> {
    write_dir_version(library, dir, FmiVersion::Two)
}

/// [`write_dir`] for either version.
pub fn write_dir_version(library: &Path, dir: &Path, version: FmiVersion) -> Result<(), PackageError> {
    let err = |e: &dyn std::fmt::Display| PackageError::Write {
        path: dir.display().to_string(),
        message: e.to_string(),
    };
    if !library.is_file() {
        return Err(PackageError::MissingLibrary(library.display().to_string()));
    }
    let (md, platform, doc) = version.content();
    let bin = dir.join("binaries").join(platform);
    std::fs::create_dir_all(&bin).map_err(|e| err(&e))?;
    std::fs::create_dir_all(dir.join("documentation")).map_err(|e| err(&e))?;
    std::fs::write(dir.join("modelDescription.xml"), md).map_err(|e| err(&e))?;
    std::fs::write(dir.join("documentation").join("index.html"), doc).map_err(|e| err(&e))?;
    std::fs::copy(library, bin.join(format!("{MODEL_IDENTIFIER}.so"))).map_err(|e| err(&e))?;
    Ok(())
}

/// The cdylib built with this executable: a test or bench executable lives in target/<profile>/deps
/// next to it; the `pida` binary in target/<profile>, where `cargo build` copies it up but
/// `cargo test` leaves it in deps. The newest of the candidates wins, so a stale copy never does.
pub fn built_library() -> Option<std::path::PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?;
    let mtime = |p: &std::path::Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    [
        dir.join("libfmu.so"),
        dir.join("deps").join("libfmu.so"),
        dir.parent()?.join("libfmu.so"),
    ]
    .into_iter()
    .filter(|p| p.is_file())
    .max_by_key(|p| mtime(p))
}

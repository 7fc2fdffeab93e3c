//! Builds `quadcopter.fmu`: modelDescription.xml, binaries/linux64/quadcopter.so (the cdylib,
//! renamed: FMI wants no `lib` prefix), documentation/index.html; and its FMI 3.0 twin
//! `quadcopter-fmi3.fmu` from the same library (binaries/x86_64-linux/, the FMI 3 description).

use std::io::Write;
use std::path::Path;

use zip::write::SimpleFileOptions;

use fmu::model::Model;
use fmu::xml::{MODEL_IDENTIFIER, documentation_of, model_description_of};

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
    /// The model description, the binaries folder (the platform tuple) and the documentation,
    /// for variables that start from `defaults`.
    fn content(self, defaults: &Model) -> (String, &'static str, String) {
        match self {
            FmiVersion::Two => (
                model_description_of(defaults),
                "linux64",
                documentation_of(defaults),
            ),
            FmiVersion::Three => (
                fmu::fmi3::xml::model_description_of(defaults),
                "x86_64-linux",
                documentation_of(defaults),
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
    write_fmu_airframe(library, out, version, None)
}

/// [`write_fmu_version`] for an airframe: every parameter starts from `airframe`'s values (in
/// modelDescription.xml, so in the GUID too, and in `resources/airframe.json`, which the instance
/// reads). `None` is the paper's plant, the default FMU.
pub fn write_fmu_airframe(
    library: &Path,
    out: &Path,
    version: FmiVersion,
    airframe: Option<&fmu::airframe::Params>,
) -> Result<(), PackageError> {
    let so =
        std::fs::read(library).map_err(|_| PackageError::MissingLibrary(library.display().to_string()))?;
    let defaults = fmu::airframe::defaults(airframe);
    let (md, platform, doc) = version.content(&defaults);
    let json = airframe.map(fmu::airframe::resource_json);
    let mut entries: Vec<(String, &[u8])> = vec![
        ("modelDescription.xml".into(), md.as_bytes()),
        (format!("binaries/{platform}/{MODEL_IDENTIFIER}.so"), &so),
        ("documentation/index.html".into(), doc.as_bytes()),
    ];
    if let Some(j) = &json {
        entries.push((format!("resources/{}", fmu::airframe::FILE), j.as_bytes()));
    }
    write_archive(out, &entries)
}

/// Writes a `.fmu` archive of `entries` (path inside the archive, content) at `out`, under a
/// temporary name renamed into place when complete: a failure never leaves half an FMU, nor
/// destroys an earlier one.
pub fn write_archive(out: &Path, entries: &[(String, &[u8])]) -> Result<(), PackageError> {
    let err = |e: &dyn std::fmt::Display| PackageError::Write {
        path: out.display().to_string(),
        message: e.to_string(),
    };
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).map_err(|e| err(&e))?;
    }
    // Per process and per call: two threads writing the same archive must not share a file.
    static COUNT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut tmp = out.as_os_str().to_owned();
    tmp.push(format!(".{}-{n}.tmp", std::process::id()));
    let tmp = std::path::PathBuf::from(tmp);
    let written = (|| -> Result<(), PackageError> {
        let file = std::fs::File::create(&tmp).map_err(|e| err(&e))?;
        let mut zip = zip::ZipWriter::new(file);
        let opts = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
        for (name, data) in entries {
            zip.start_file(name.as_str(), opts).map_err(|e| err(&e))?;
            zip.write_all(data).map_err(|e| err(&e))?;
        }
        zip.finish().map_err(|e| err(&e))?;
        std::fs::rename(&tmp, out).map_err(|e| err(&e))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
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
    let (md, platform, doc) = version.content(&Model::default());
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
    built_library_named("libfmu.so")
}

/// [`built_library`] for any library of the workspace by its file name (`libfmu_component.so`).
pub fn built_library_named(file: &str) -> Option<std::path::PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let dir = exe.parent()?;
    let mtime = |p: &std::path::Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    [
        dir.join(file),
        dir.join("deps").join(file),
        dir.parent()?.join(file),
    ]
    .into_iter()
    .filter(|p| p.is_file())
    .max_by_key(|p| mtime(p))
}

//! FMUs whose binary embeds Python (pythonfmu's): they are not linked to libpython, and expect its
//! symbols to be in the process already (`undefined symbol: _Py_NoneStruct` otherwise). A host that
//! is a Python program has them; ours loads libpython once, globally, before such an FMU's binary.
//!
//! Which libpython: `PIDA_LIBPYTHON` (a path) if set, else the shared library of the interpreter
//! `PIDA_PYTHON` names (default `python3` on the PATH), as its `sysconfig` reports it. That
//! interpreter's standard library is the one the FMU's Python code runs with; the FMU carries its
//! own `pythonfmu` package in its resources, and anything else its code imports must be importable
//! by that interpreter (`PYTHONPATH`). One interpreter and one GIL serve every such FMU of the
//! process. docs/fmi-components.md says this for users.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::HostError;

/// Whether the unpacked FMU in `dir` embeds Python: pythonfmu writes its slave's module name into
/// `resources/slavemodule.txt`.
pub fn embeds_python(dir: &Path) -> bool {
    dir.join("resources").join("slavemodule.txt").is_file()
}

/// The libpython this process loads for such FMUs.
fn locate() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("PIDA_LIBPYTHON") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(format!("PIDA_LIBPYTHON={} is not a file", p.display()))
        };
    }
    let python = std::env::var_os("PIDA_PYTHON").unwrap_or_else(|| "python3".into());
    let out = std::process::Command::new(&python)
        .args([
            "-c",
            "import os, sysconfig; v = sysconfig.get_config_var; print(os.path.join(v('LIBDIR') or '', v('LDLIBRARY') or ''))",
        ])
        .output()
        .map_err(|e| format!("running {}: {e}", python.to_string_lossy()))?;
    let path = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    if out.status.success() && path.is_file() {
        Ok(path)
    } else {
        Err(format!(
            "{} has no shared libpython ({}): build it with --enable-shared, or set PIDA_LIBPYTHON to a libpython3.X.so",
            python.to_string_lossy(),
            path.display()
        ))
    }
}

/// Loads libpython into the process with its symbols global, once; later calls return the first
/// outcome.
pub fn ensure_libpython() -> Result<&'static Path, HostError> {
    static LOADED: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    let r = LOADED.get_or_init(|| {
        let path = locate()?;
        // SAFETY: loading libpython runs its initialisers, which only set up its own state (the
        // interpreter starts when the FMU calls Py_Initialize).
        let lib = unsafe {
            libloading::os::unix::Library::open(
                Some(&path),
                libloading::os::unix::RTLD_NOW | libloading::os::unix::RTLD_GLOBAL,
            )
        }
        .map_err(|e| format!("loading {}: {e}", path.display()))?;
        // Kept for the life of the process: the interpreter the FMUs start lives in it, and
        // unloading it under a running interpreter would crash.
        std::mem::forget(lib);
        Ok(path)
    });
    r.as_deref().map_err(|why| HostError::Io {
        path: "libpython".into(),
        message: format!("this FMU embeds Python (pythonfmu) and needs libpython in the process: {why}"),
    })
}

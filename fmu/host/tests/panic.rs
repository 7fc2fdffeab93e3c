//! A panic inside the model becomes fmi2Error and the host process goes on. Its own test binary,
//! because the fault is injected through an environment variable read at instantiation, and only in
//! a build with `--features fault-injection` (scripts/test.sh runs it so, in its own target
//! directory). Without the feature the library must not contain the injection at all.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use fmu::sys::*;
use fmu_host::Fmu;

/// The library the packaged FMU is made of carries no fault injection: the variable's name is not in
/// it, and setting the variable changes nothing.
#[cfg(not(feature = "fault-injection"))]
#[test]
fn the_shipped_library_has_no_fault_injection() {
    let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
    let bytes = std::fs::read(&lib).unwrap();
    let needle = b"PIDA_FMU_INJECT_PANIC";
    assert!(
        !bytes.windows(needle.len()).any(|w| w == needle),
        "{} contains the fault injection",
        lib.display()
    );
    let dir = std::env::temp_dir().join(format!("pida-fmu-nopanic-{}", std::process::id()));
    fmu_host::package::write_dir(&lib, &dir).unwrap();
    let fmu = Fmu::open(&dir).unwrap();
    // SAFETY: the only test of this binary in this configuration; nothing reads the environment
    // concurrently.
    unsafe { std::env::set_var("PIDA_FMU_INJECT_PANIC", "1") };
    let mut inst = fmu.instantiate("plain").unwrap();
    unsafe { std::env::remove_var("PIDA_FMU_INJECT_PANIC") };
    inst.initialize(0.0, None, |_| Ok(())).unwrap();
    assert_eq!(inst.do_step(0.0, 1e-3).unwrap(), fmi2OK);
}

#[cfg(feature = "fault-injection")]
#[test]
fn an_injected_panic_returns_an_error_and_the_process_survives() {
    use fmu_host::package::FmiVersion;
    let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
    // The FMI 2 and the FMI 3 functions share the guard: both versions of the archive.
    for (version, fn_name) in [(FmiVersion::Two, "fmi2DoStep"), (FmiVersion::Three, "fmi3DoStep")] {
        let dir = std::env::temp_dir().join(format!("pida-fmu-panic-{}-{version:?}", std::process::id()));
        fmu_host::package::write_dir_version(&lib, &dir, version).unwrap();
        let fmu = Fmu::open(&dir).unwrap();
        // SAFETY: this test binary has a single test; nothing else reads the environment concurrently.
        unsafe { std::env::set_var("PIDA_FMU_INJECT_PANIC", "1") };
        let mut inst = fmu.instantiate("panicky").unwrap();
        unsafe { std::env::remove_var("PIDA_FMU_INJECT_PANIC") };
        inst.initialize(0.0, None, |_| Ok(())).unwrap();
        let e = inst.do_step(0.0, 1e-3).unwrap_err();
        assert!(
            e.to_string().contains("panic") && e.to_string().contains(fn_name),
            "{e}"
        );
        // The instance is poisoned (only reset or free), the process and other instances are fine.
        assert!(inst.do_step(0.0, 1e-3).is_err());
        inst.reset().unwrap();
        let mut other = fmu.instantiate("healthy").unwrap();
        other.initialize(0.0, None, |_| Ok(())).unwrap();
        assert_eq!(other.do_step(0.0, 1e-3).unwrap(), fmi2OK);
    }
}

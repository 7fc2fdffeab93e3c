//! `pida fmu --fmi` takes 2 or 3 and refuses anything else (the FMI 3 plant in the lockstep is
//! flight/tests/transports.rs).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use support::pida;

#[test]
fn pida_fmu_refuses_an_fmi_version_other_than_2_or_3() {
    let bad = pida().args(["fmu", "--fmi", "4"]).output().unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("--fmi"), "{err}");
}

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

/// `pida fmu --airframe`: the archive for the Crazyflie, its description starting from the
/// Crazyflie's values, in both versions; a bad airframe file is refused naming its key and writes
/// nothing.
#[test]
fn pida_fmu_packages_an_airframe() {
    let dir = std::env::temp_dir().join(format!("pida-fmu-airframe-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for fmi in ["2", "3"] {
        let out = dir.join(format!("cf{fmi}.fmu"));
        let run = pida()
            .args(["fmu", "--airframe", "crazyflie", "--fmi", fmi, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let fmu = fmu_host::Fmu::open(&out).unwrap();
        let start = |n: &str| fmu.var(n).unwrap().start.clone().unwrap();
        assert_eq!(start("param.mass"), "0.027");
        assert_eq!(start("param.motor_time_constant"), "0.072");
        assert_eq!(start("param.battery_cells"), "1");
        let mut inst = fmu.instantiate("cf").unwrap();
        inst.initialize(0.0, None, |_| Ok(())).unwrap();
    }
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "name = \"bad\"\n[params]\nmass = -1.0\n").unwrap();
    let out = dir.join("bad.fmu");
    let run = pida()
        .args(["fmu", "--airframe"])
        .arg(&bad)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains("params.mass"), "{err}");
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

//! The bridge hosts either FMU: a zenoh lockstep with the FMI 3.0 plant (`pida fmu --fmi 3`) writes
//! the same CSV, byte for byte, as with the FMI 2.0 one, and as the in-process run on the native
//! plant.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use support::{ok, pida, short, tempdir};

#[test]
fn the_lockstep_with_the_fmi3_plant_writes_the_fmi2_plants_csv() {
    let dir = tempdir("fmi3-lockstep");
    let fmu3 = dir.join("quadcopter-fmi3.fmu");
    ok(pida()
        .args(["fmu", "--fmi", "3", "--out"])
        .arg(&fmu3)
        .output()
        .unwrap());
    let fmu2 = dir.join("quadcopter.fmu");
    ok(pida().args(["fmu", "--out"]).arg(&fmu2).output().unwrap());
    // The archives say which standard they are, read with Python's zipfile rather than our host.
    for (fmu, version) in [(&fmu3, "3.0"), (&fmu2, "2.0")] {
        let xml = std::process::Command::new("python3")
            .args([
                "-c",
                "import sys, zipfile; sys.stdout.write(zipfile.ZipFile(sys.argv[1]).read('modelDescription.xml').decode())",
            ])
            .arg(fmu)
            .output()
            .unwrap();
        let xml = ok(xml);
        let root = &xml[xml.find("<fmiModelDescription").unwrap()..];
        let root = &root[..root.find('>').unwrap()];
        assert!(
            root.contains(&format!("fmiVersion=\"{version}\"")),
            "{}: {root}",
            fmu.display()
        );
    }
    let sc = short("disturbance", 3.0, &dir);
    let fly = |out: &str, extra: &[&str]| {
        ok(pida()
            .arg("fly")
            .arg(&sc)
            .args(["--estimator", "gf", "--seed", "5"])
            .args(extra)
            .arg("--out")
            .arg(dir.join(out))
            .output()
            .unwrap());
        std::fs::read(dir.join(out).join("disturbance_gf.csv")).unwrap()
    };
    let f3 = fmu3.to_str().unwrap().to_owned();
    let f2 = fmu2.to_str().unwrap().to_owned();
    let three = fly("three", &["--fmu", &f3]);
    let two = fly("two", &["--fmu", &f2]);
    let native = fly("native", &["--transport", "in-process"]);
    // The coordinator says which FMI it hosted in each run's summary.
    for (out, version) in [("three", 3), ("two", 2)] {
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(out).join("disturbance_gf_lockstep.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(summary["fmi_version"], version, "{out}: {summary}");
    }
    assert!(three.len() > 100_000, "{} bytes", three.len());
    assert!(
        three == two,
        "the FMI 3 plant's CSV differs from the FMI 2 plant's"
    );
    assert!(
        three == native,
        "the FMI 3 plant's CSV differs from the native plant's"
    );
    // The version is refused when neither 2 nor 3.
    let bad = pida().args(["fmu", "--fmi", "4"]).output().unwrap();
    assert!(!bad.status.success());
}

//! quadcopter.fmu in two real FMI 2.0 hosts, fmpy and libcosim (libcosimpy), compared with the
//! native plant. The Python packages live in the venv that scripts/setup.sh creates (.venv); the test
//! fails, never skips, when it is missing.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::path::PathBuf;
use std::process::Command;

use plant::{Params, Plant, State};

mod common;

const OUTPUTS: [&str; 18] = [
    "x",
    "y",
    "z",
    "u",
    "v",
    "w",
    "phi",
    "theta",
    "psi",
    "p",
    "q",
    "r",
    "altitude",
    "meas.phi",
    "meas.theta",
    "meas.psi",
    "meas.altitude",
    "meas.x",
];
const THRUST: [f64; 4] = [1.95, 1.97, 1.96, 1.965];
const STOP: f64 = 5.0;

fn native(plant: &Plant, m: &plant::Measurement) -> Vec<f64> {
    let s = plant.state();
    let a = m.attitude.unwrap();
    let mut v: Vec<f64> = s.x.iter().copied().collect();
    v.push(s.altitude());
    v.extend_from_slice(&a);
    v.push(m.altitude.unwrap());
    v.push(m.position.unwrap()[0]);
    v
}

use common::python;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs().max(1.0)
}

#[test]
fn fmpy_and_libcosim_run_the_fmu_and_agree_with_the_native_plant() {
    let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
    let dir = std::env::temp_dir().join(format!("pida-fmu-hosts-{}", std::process::id()));
    let archive = dir.join("quadcopter.fmu");
    fmu_host::package::write_fmu(&lib, &archive).unwrap();
    let out = dir.join("hosts.json");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/check_fmu.py");
    let run = Command::new(python())
        .arg(&script)
        .arg(&archive)
        .arg(&out)
        .arg(STOP.to_string())
        .args(THRUST.map(|f| f.to_string()))
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "check_fmu.py failed:\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();

    assert_eq!(
        json["fmpy_validate"].as_array().unwrap().len(),
        0,
        "fmpy validate: {}",
        json["fmpy_validate"]
    );

    // The native run: the FMU's defaults (paper parameters, seed 1, 50 m), fed the very inputs the
    // hosts applied (a different value every step).
    let inputs: Vec<[f64; 4]> = serde_json::from_value(json["inputs"].clone()).unwrap();
    let steps = (STOP / 1e-3).round() as usize;
    assert_eq!(inputs.len(), steps + 1);
    assert!(
        inputs.windows(2).all(|w| w[0] != w[1]),
        "the input changes every step"
    );
    let mut plant = Plant::new(Params::default(), State::hover(0.0, 0.0, 50.0, 0.0), 1).unwrap();
    let m0 = plant.measure();
    let mut rows = vec![native(&plant, &m0)];
    for u in &inputs[..steps] {
        plant.step(*u, 1e-3).unwrap();
        let m = plant.measure();
        rows.push(native(&plant, &m));
    }
    let fmpy = &json["fmpy"];
    let times = fmpy["time"].as_array().unwrap();
    assert_eq!(
        times.len(),
        rows.len(),
        "one fmpy row per step plus the initial one"
    );
    for (j, name) in OUTPUTS.iter().enumerate() {
        let series = fmpy[*name].as_array().unwrap();
        for (k, row) in rows.iter().enumerate() {
            let got = series[k].as_f64().unwrap();
            assert!(
                close(got, row[j]),
                "fmpy {name} at step {k}: {got} vs native {}",
                row[j]
            );
        }
        // libcosim, read after every macro step: rows 1..=N.
        let cosim = json["libcosim"]["series"][*name].as_array().unwrap();
        assert_eq!(cosim.len(), steps, "one libcosim row per step");
        for (k, v) in cosim.iter().enumerate() {
            let got = v.as_f64().unwrap();
            assert!(
                close(got, rows[k + 1][j]),
                "libcosim {name} after step {}: {got} vs native {}",
                k + 1,
                rows[k + 1][j]
            );
        }
    }
    assert_eq!(json["libcosim"]["ok"], true);
    // The vehicle really moved: the comparison is not of constants.
    assert!((rows.last().unwrap()[6]).abs() > 0.1);
}

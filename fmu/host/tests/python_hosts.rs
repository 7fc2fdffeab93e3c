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

/// The FMU's wind from outside equals its built-in steady wind bit for bit: FMPy flies it once with
/// `param.wind_*` and once with the same wind read from a CSV file into the `wind.*` inputs, on a
/// windy airframe (drag, motor lag, a battery); both equal the native plant in that wind.
#[test]
fn fmpy_feeds_the_wind_inputs_from_a_csv_and_gets_the_built_in_steady_wind() {
    let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
    let dir = std::env::temp_dir().join(format!("pida-fmu-wind-{}", std::process::id()));
    let archive = dir.join("quadcopter.fmu");
    fmu_host::package::write_fmu(&lib, &archive).unwrap();
    // An FMU packaged for an airframe (`pida fmu --airframe`), for FMPy to validate.
    let airframe = Params {
        mass: 0.5,
        max_thrust: 12.5,
        motor_time_constant: 0.005,
        battery_cells: 3,
        ..Params::default()
    };
    let airframe_fmu = dir.join("quadcopter-airframe.fmu");
    fmu_host::package::write_fmu_airframe(
        &lib,
        &airframe_fmu,
        fmu_host::package::FmiVersion::Two,
        Some(&airframe),
    )
    .unwrap();
    let wind = [3.0, -1.5, 0.2];
    let stop: f64 = 3.0;
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/wind_fmpy.py");
    let run = Command::new(python())
        .arg(&script)
        .arg(&archive)
        .arg(&dir)
        .arg(stop.to_string())
        .args(wind.map(|v| v.to_string()))
        .arg(&airframe_fmu)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "wind_fmpy.py failed:\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("wind.json")).unwrap()).unwrap();
    let series = |run: &str, name: &str| -> Vec<f64> {
        json[run][name]
            .as_array()
            .unwrap_or_else(|| panic!("{run}.{name} missing"))
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let names = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"];
    for name in names
        .iter()
        .chain(&["rotor.omega1", "battery.soc", "battery.voltage"])
    {
        assert_eq!(
            series("built_in", name),
            series("input", name),
            "{name}: the wind inputs and the built-in wind differ"
        );
    }
    let params = Params {
        drag_x: 0.01,
        drag_y: 0.01,
        drag_z: 0.02,
        rotor_drag: 1.2e-4,
        rotor_inflow: 2.3e-4,
        motor_time_constant: 0.02,
        battery_cells: 3,
        disturbance_std: 0.0,
        ..Params::default()
    };
    let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, 50.0, 0.0), 1)
        .unwrap()
        .with_wind(
            plant::wind::WindSettings {
                steady: wind,
                ..Default::default()
            },
            1,
        )
        .unwrap();
    let steps = (stop / 1e-3).round() as usize;
    let north = series("input", "x");
    assert_eq!(north.len(), steps + 1);
    for k in 1..=steps {
        plant.step(plant::hover_trim(&params), 1e-3).unwrap();
        for (i, name) in names.iter().enumerate() {
            let got = series("input", name)[k];
            assert!(
                close(got, plant.state().x[i]),
                "{name} at step {k}: FMU {got}, native {}",
                plant.state().x[i]
            );
        }
        // FMPy's step lengths differ from 1 ms by an ulp now and then (it steps to k h from its
        // own clock), and the charge integrates them: 1e-9, not 1e-12.
        let soc = series("input", "battery.soc")[k];
        assert!(
            (soc - plant.state_of_charge()).abs() < 1e-9,
            "SoC at step {k}: FMU {soc}, native {}",
            plant.state_of_charge()
        );
    }
    // The wind moved the vehicle (the comparison is not of a vehicle at rest).
    assert!(plant.state().x[0] > 0.5, "north drift {} m", plant.state().x[0]);
    assert!(plant.state_of_charge() < 1.0);
}

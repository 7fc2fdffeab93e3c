//! `pida ssp`'s system run by real masters: libcosim (from the SSP folder and from
//! OspSystemStructure.xml) flies the plant state for state as `--schedule jacobi` does in process,
//! bit for bit over the 60 s spiral (and `--schedule jacobi` over zenoh gives the in-process bytes); FMPy's SSP runner completes it and tracks the spiral (it
//! applies no parameter binding, so its plant flies the FMU's defaults: within 5 % of the RMSE).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::Path;

use controller::ControllerKind;
use flight::{LockstepArgs, Transport};
use scenario::Scenario;
use sim::{EstimatorKind, Schedule};
use support::{Fly, Scratch, shipped, short};

/// The true states of the CSV's rows 1…N (after each step).
fn csv_states(path: &Path) -> (Vec<[f64; 12]>, Vec<[f64; 4]>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h = r.headers().unwrap().clone();
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let names = [
        "x [m]",
        "y [m]",
        "z [m]",
        "u [m/s]",
        "v [m/s]",
        "w [m/s]",
        "phi [rad]",
        "theta [rad]",
        "psi [rad]",
        "p [rad/s]",
        "q [rad/s]",
        "r [rad/s]",
    ];
    let cols: Vec<usize> = names.iter().map(|n| col(&format!("true {n}"))).collect();
    let track = [
        col("true x [m]"),
        col("true y [m]"),
        col("ref x [m]"),
        col("ref y [m]"),
    ];
    let (mut states, mut xy) = (Vec::new(), Vec::new());
    for row in r.records() {
        let row = row.unwrap();
        let v = |i: usize| row[i].parse::<f64>().unwrap();
        states.push(std::array::from_fn(|j| v(cols[j])));
        xy.push(track.map(v));
    }
    (states, xy)
}

/// Writes the system of `scenario`, flies it in process under the Jacobi schedule and in libcosim
/// and FMPy; returns (max |Δstate| of each libcosim run, the Jacobi RMSE, FMPy's).
fn masters(
    tag: &str,
    scenario: &str,
    kind: ControllerKind,
    estimator: EstimatorKind,
) -> ([f64; 2], f64, f64) {
    let scratch = Scratch::new(&format!("ssp-{tag}"));
    let s = Scenario::load(scenario).unwrap();
    let gains = shipped(kind);
    let plant = flight::lockstep::packaged_fmu().unwrap();
    let lib = flight::fmu_component::built_library().unwrap();
    let dir = scratch.join("system");
    let files = flight::ssp::write_ssp(&dir, &s, &gains.0, estimator, s.seed, &plant, &lib).unwrap();
    let out = scratch.join("jacobi");
    let lockstep = LockstepArgs {
        transport: Transport::InProcess,
        schedule: Schedule::Jacobi,
        ..Default::default()
    };
    Fly {
        gains: gains.clone(),
        estimator,
        seed: None,
        lockstep: &lockstep,
    }
    .fly_into(&[scenario], &out);
    let csv = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "csv"))
        .unwrap();
    // The same schedule over zenoh (the coordinator hosting the plant FMU, the peers holding what
    // acts a period later, binary step messages): the same bytes as in process.
    let over = scratch.join("jacobi-zenoh");
    let zenoh = LockstepArgs {
        transport: Transport::Zenoh,
        schedule: Schedule::Jacobi,
        encoding: bridge::protocol::Encoding::Binary,
        ..Default::default()
    };
    Fly {
        gains: gains.clone(),
        estimator,
        seed: None,
        lockstep: &zenoh,
    }
    .fly_into(&[scenario], &over);
    let name = csv.file_name().unwrap();
    assert!(
        std::fs::read(&csv).unwrap() == std::fs::read(over.join(name)).unwrap(),
        "{tag}: the Jacobi schedule over zenoh differs from in process"
    );
    let (states, xy) = csv_states(&csv);
    let steps = s.steps() as usize;
    assert_eq!(states.len(), steps + 1, "{tag}: {} rows", states.len());
    let json = scratch.join("masters.json");
    let run = std::process::Command::new(support::python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ssp_masters.py"))
        .arg(&files.dir)
        .arg(&files.archive)
        .arg(steps.to_string())
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{tag}: {}{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let mut worst = [0.0f64; 2];
    for (w, master) in worst.iter_mut().zip(["ssp", "osp"]) {
        assert!(
            got[master]["ok"].as_bool().unwrap(),
            "{tag}: libcosim ({master}) reported a failed step"
        );
        let series = got[master]["states"].as_array().unwrap();
        assert_eq!(series.len(), steps, "{tag} {master}");
        for (k, s) in series.iter().enumerate() {
            for (j, v) in s.as_array().unwrap().iter().enumerate() {
                *w = w.max((v.as_f64().unwrap() - states[k + 1][j]).abs());
            }
        }
    }
    let rmse = |xy: &[[f64; 4]]| {
        (xy.iter()
            .map(|[x, y, rx, ry]| (x - rx).powi(2) + (y - ry).powi(2))
            .sum::<f64>()
            / xy.len() as f64)
            .sqrt()
    };
    // FMPy records connectors only: the estimator's measured position against the reference, every
    // 100th step; the same of our run for a like-for-like number.
    let f = &got["fmpy"];
    assert_eq!(
        f["rows"].as_u64().unwrap() as usize,
        steps + 1,
        "{tag}: FMPy's rows"
    );
    assert!(
        f["finite"].as_bool().unwrap(),
        "{tag}: FMPy's run went non-finite"
    );
    let col = |n: &str| -> Vec<f64> {
        f[n].as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let (mx, my, rn, re) = (col("meas_x"), col("meas_y"), col("ref_north"), col("ref_east"));
    let fmpy: Vec<[f64; 4]> = (0..mx.len()).map(|i| [mx[i], my[i], rn[i], re[i]]).collect();
    let mut r = csv::Reader::from_path(&csv).unwrap();
    let h = r.headers().unwrap().clone();
    let c = |n: &str| h.iter().position(|x| x == n).unwrap();
    let (a, b, cx, cy) = (c("meas x [m]"), c("meas y [m]"), c("ref x [m]"), c("ref y [m]"));
    let ours: Vec<[f64; 4]> = r
        .records()
        .step_by(100)
        .map(|row| {
            let row = row.unwrap();
            [a, b, cx, cy].map(|i| row[i].parse::<f64>().unwrap())
        })
        .collect();
    let _ = xy;
    (worst, rmse(&ours), rmse(&fmpy))
}

#[test]
fn libcosim_flies_the_spiral_system_bit_for_bit_as_the_jacobi_schedule_and_fmpy_tracks_it() {
    let (worst, ours, fmpy) = masters("spiral", "spiral", ControllerKind::Pida, EstimatorKind::None);
    println!(
        "spiral: libcosim max |Δstate| {worst:?}; position RMSE (measured, every 100th step) ours {ours:.4} m, FMPy {fmpy:.4} m"
    );
    assert!(
        worst[0] <= 1e-12 && worst[1] <= 1e-12,
        "libcosim differs from the Jacobi schedule by {worst:?}"
    );
    assert!(
        (fmpy / ours - 1.0).abs() <= 0.05,
        "FMPy's RMSE {fmpy} against ours {ours}"
    );
}

/// The cascade beside the EKF: σ, the sample stamps and the validity flags cross the system's
/// connections too.
#[test]
fn libcosim_flies_a_cascade_and_ekf_system_bit_for_bit() {
    let scratch = Scratch::new("ssp-short");
    let scenario = short("spiral", 10.0, &scratch.0);
    let (worst, _, _) = masters(
        "cascade-ekf",
        &scenario,
        ControllerKind::Cascade,
        EstimatorKind::Ekf,
    );
    assert!(
        worst[0] <= 1e-12 && worst[1] <= 1e-12,
        "libcosim differs from the Jacobi schedule by {worst:?}"
    );
}

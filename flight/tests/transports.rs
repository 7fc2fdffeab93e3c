//! A flight through the library, without a subprocess: the same flight in process and as a zenoh
//! lockstep (every component a peer of one session, the plant the packaged FMU hosted by the
//! coordinator) writes the same CSV into its results folder, byte for byte, for every controller
//! and estimator of the line-up, either message encoding, either FMI version, and any u64 seed.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use bridge::protocol::Encoding;
use controller::ControllerKind;
use flight::{FlightSpec, LockstepArgs, Sinks, Transport};
use scenario::Scenario;
use sim::EstimatorKind;
use support::{Fly, Scratch, gains_file, same_csv_over_both_transports, shipped, short};

#[test]
fn zenoh_and_in_process_write_byte_identical_csv_for_step_and_spiral() {
    same_csv_over_both_transports(
        "paper",
        &["step", "spiral"],
        shipped(ControllerKind::Pida),
        EstimatorKind::None,
        None,
        &["step.csv", "spiral.csv"],
    );
}

/// The GF estimating parameters: x̂ carries them to the controller over zenoh (the optional
/// `parameters` field), and the CSV records them, so both transports write the same bytes only if
/// they crossed intact and the controller adapted at the same step.
#[test]
fn gf_params_fly_byte_identically_over_both_transports() {
    let dir = same_csv_over_both_transports(
        "gf-params",
        &["step-payload"],
        shipped(ControllerKind::Pida),
        EstimatorKind::GfParams,
        None,
        &["step-payload_gf-params.csv"],
    );
    let csv = std::fs::read_to_string(dir.join("step-payload_gf-params.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    let col = header.split(',').position(|h| h == "est mass [kg]").unwrap();
    let last = csv.lines().last().unwrap();
    let mass: f64 = last.split(',').nth(col).unwrap().parse().unwrap();
    assert!(
        (mass / 0.92 - 1.0).abs() < 0.02,
        "the recorded mass estimate is {mass} kg"
    );
}

/// Both transports take every u64 seed (the FMU carries it in two Integers): 2^40 + 3 and
/// u64::MAX give the in-process bytes over zenoh (the zenoh path refused seeds above i32::MAX).
#[test]
fn seeds_beyond_32_bits_fly_byte_identically_over_both_transports() {
    for seed in [1_099_511_627_779, u64::MAX] {
        same_csv_over_both_transports(
            &format!("seed-{seed}"),
            &["step"],
            shipped(ControllerKind::Pida),
            EstimatorKind::None,
            Some(seed),
            &["step.csv"],
        );
    }
}

#[test]
fn every_controller_flies_the_spiral_over_zenoh_byte_identically_to_in_process() {
    for (tag, gains, estimator, csv) in [
        (
            "cascade",
            shipped(ControllerKind::Cascade),
            EstimatorKind::None,
            "spiral_cascade.csv",
        ),
        (
            "se3",
            shipped(ControllerKind::Se3),
            EstimatorKind::Ekf,
            "spiral_se3_ekf.csv",
        ),
        (
            "pida-tuned",
            gains_file("gains/pida-tuned.toml"),
            EstimatorKind::None,
            "spiral.csv",
        ),
    ] {
        same_csv_over_both_transports(tag, &["spiral"], gains, estimator, None, &[csv]);
    }
}

/// Every estimator of `pida bench estimators`, over zenoh, gives the in-process CSV byte for byte
/// (seed 1) on the bench's hard cases, shortened to 5 s: missing samples with 20 ms of latency
/// (`step_dropout`: the samples' stamps cross the protocol), the unmodelled payload (`step-payload`:
/// the parameter estimates cross it), and a controller other than PIDA (SE(3) on the payload).
#[test]
fn every_estimator_flies_over_zenoh_byte_identically_to_in_process() {
    let dir = Scratch::new("every-estimator");
    let dropout = short("step_dropout", 5.0, &dir.0);
    let payload = short("step-payload", 5.0, &dir.0);
    for est in ["kf", "ekf", "ekf-params", "ekf-classic", "pf", "gf", "gf-params"] {
        same_csv_over_both_transports(
            &format!("est-{est}"),
            &[&dropout, &payload],
            shipped(ControllerKind::Pida),
            est.parse().unwrap(),
            Some(1),
            &[
                &format!("step_dropout_{est}.csv"),
                &format!("step-payload_{est}.csv"),
            ],
        );
    }
    same_csv_over_both_transports(
        "est-se3",
        &[&payload],
        shipped(ControllerKind::Se3),
        EstimatorKind::EkfParams,
        Some(1),
        &["step-payload_se3_ekf-params.csv"],
    );
}

/// The message encodings: the binary layout gives the JSON run's bytes (the cascade with the GF).
#[test]
fn the_binary_encoding_writes_the_json_runs_csv() {
    let dirs = [Scratch::new("enc-json"), Scratch::new("enc-binary")];
    for (dir, encoding) in dirs.iter().zip([Encoding::Json, Encoding::Binary]) {
        let lockstep = LockstepArgs {
            encoding,
            ..Default::default()
        };
        let fly = Fly {
            gains: shipped(ControllerKind::Cascade),
            estimator: EstimatorKind::Gf,
            seed: None,
            lockstep: &lockstep,
        };
        fly.fly_into(&["step"], &dir.0);
    }
    let [a, b] = [&dirs[0], &dirs[1]].map(|d| std::fs::read(d.join("step_cascade_gf.csv")).unwrap());
    assert!(a.len() > 1_000_000, "{} bytes", a.len());
    assert!(a == b, "the binary encoding's CSV differs from the JSON one's");
    // The run's report names the FMU it hosted.
    let report = std::fs::read_to_string(dirs[1].join("step_cascade_gf_lockstep.json")).unwrap();
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert_eq!(report["fmu_guid"].as_str().unwrap(), fmu::xml::guid());
    let rows = a.iter().filter(|c| **c == b'\n').count() - 1;
    assert_eq!(report["samples"].as_u64().unwrap() as usize, rows);
}

/// The bridge hosts either FMU: a zenoh lockstep with the FMI 3.0 plant writes the same CSV, byte
/// for byte, as with the FMI 2.0 one, and as the in-process run on the native plant; each run's
/// summary says which FMI it hosted, and each archive says which standard it is (read with Python's
/// zipfile rather than our host).
#[test]
fn the_lockstep_with_the_fmi3_plant_writes_the_fmi2_plants_csv() {
    use fmu_host::package::{FmiVersion, built_library, write_fmu_version};
    let dir = Scratch::new("fmi3-lockstep");
    let lib = built_library().expect("libfmu.so next to the test binary");
    let (fmu3, fmu2) = (dir.join("quadcopter-fmi3.fmu"), dir.join("quadcopter.fmu"));
    write_fmu_version(&lib, &fmu3, FmiVersion::Three).unwrap();
    write_fmu_version(&lib, &fmu2, FmiVersion::Two).unwrap();
    for (fmu, version) in [(&fmu3, "3.0"), (&fmu2, "2.0")] {
        let xml = std::process::Command::new("python3")
            .args([
                "-c",
                "import sys, zipfile; sys.stdout.write(zipfile.ZipFile(sys.argv[1]).read('modelDescription.xml').decode())",
            ])
            .arg(fmu)
            .output()
            .unwrap();
        assert!(xml.status.success(), "{}", String::from_utf8_lossy(&xml.stderr));
        let xml = String::from_utf8(xml.stdout).unwrap();
        let root = &xml[xml.find("<fmiModelDescription").unwrap()..];
        let root = &root[..root.find('>').unwrap()];
        assert!(
            root.contains(&format!("fmiVersion=\"{version}\"")),
            "{}: {root}",
            fmu.display()
        );
    }
    let sc = short("disturbance", 3.0, &dir.0);
    let fly = |out: &str, transport: Transport, fmu: Option<&std::path::Path>| {
        let lockstep = LockstepArgs {
            transport,
            fmu: fmu.map(std::path::Path::to_path_buf),
            ..Default::default()
        };
        let fly = Fly {
            gains: shipped(ControllerKind::Pida),
            estimator: EstimatorKind::Gf,
            seed: Some(5),
            lockstep: &lockstep,
        };
        fly.fly_into(&[&sc], &dir.join(out));
        std::fs::read(dir.join(out).join("disturbance_gf.csv")).unwrap()
    };
    let three = fly("three", Transport::Zenoh, Some(&fmu3));
    let two = fly("two", Transport::Zenoh, Some(&fmu2));
    let native = fly("native", Transport::InProcess, None);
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
}

/// `fly` takes the spec as a value: flown twice, the same samples; the cancel flag set before the
/// start stops it before step 0 with the error that says so.
#[test]
fn a_spec_flies_the_same_twice_and_a_cancelled_one_says_interrupted() {
    let sc = Scenario::load("hover").unwrap();
    let (gains, label) = shipped(ControllerKind::Pida);
    let lockstep = LockstepArgs {
        transport: Transport::InProcess,
        ..Default::default()
    };
    let spec = FlightSpec {
        scenario: &sc,
        gains: &gains,
        label: &label,
        seed: 7,
        estimator: EstimatorKind::Ekf,
        lockstep: &lockstep,
    };
    let a = flight::fly(&spec, Sinks::default()).unwrap();
    let b = flight::fly(&spec, Sinks::default()).unwrap();
    assert_eq!(a.samples.len() as u64, sc.steps() + 1);
    assert!(a.samples == b.samples);
    assert!(matches!(a.end, sim::Outcome::Completed));
    lockstep.cancel.store(true, std::sync::atomic::Ordering::SeqCst);
    let e = flight::fly(&spec, Sinks::default()).err().unwrap();
    assert!(e.is_interrupted(), "{e}");
}

/// The air crosses the transports: wind (steady, Dryden, a gust) reaches the FMU as its wind
/// parameters, drag, the battery and an airframe's motor lag as its plant parameters, and the CSV
/// is the same bytes as in process.
#[test]
fn wind_gusts_and_an_airframe_fly_byte_identically_over_both_transports() {
    let dir = Scratch::new("air-files");
    let windy = short("spiral-wind", 12.0, &dir.0);
    let gust = short("step-gust", 23.0, &dir.0);
    let hummingbird = dir.join("hummingbird-spiral.toml");
    let spiral = std::fs::read_to_string(short("spiral", 8.0, &dir.0)).unwrap();
    std::fs::write(
        &hummingbird,
        spiral.replace(
            "name = \"spiral\"",
            "name = \"hummingbird-spiral\"\nairframe = \"hummingbird\"",
        ),
    )
    .unwrap();
    same_csv_over_both_transports(
        "air",
        &[&windy, &gust, &hummingbird.display().to_string()],
        shipped(ControllerKind::Cascade),
        EstimatorKind::Ekf,
        None,
        &[
            "spiral-wind_cascade_ekf.csv",
            "step-gust_cascade_ekf.csv",
            "hummingbird-spiral_cascade_ekf.csv",
        ],
    );
}

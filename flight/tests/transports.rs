//! A flight through the library, without a subprocess: the same spec flown in process and as a zenoh
//! lockstep (every component a peer of one session, the plant the packaged FMU hosted by the
//! coordinator) writes the same CSV, byte for byte, into its results folder, with either encoding.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::path::{Path, PathBuf};

use bridge::protocol::Encoding;
use controller::ControllerGains;
use flight::results::{ResultsFolder, Who};
use flight::{FlightSpec, LockstepArgs, Sinks, Transport};
use scenario::Scenario;
use sim::EstimatorKind;

/// A folder of its own under the system's temporary folder, removed when the test ends.
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("pida-flight-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn options(transport: Transport, encoding: Encoding) -> LockstepArgs {
    LockstepArgs {
        transport,
        encoding,
        ..Default::default()
    }
}

/// Flies `scenario` with the cascade and the GF into `out` over `lockstep`; the CSV's bytes.
fn flown(out: &Path, scenario: &str, lockstep: &LockstepArgs) -> Vec<u8> {
    let gains = ControllerGains::shipped(controller::ControllerKind::Cascade);
    let folder = ResultsFolder::create(out, lockstep, None).unwrap();
    let who = Who::new(&gains, "cascade");
    let (metrics, kept) = folder
        .fly(
            &[scenario.to_owned()],
            who,
            None,
            EstimatorKind::Gf,
            &[scenario.to_owned()],
        )
        .unwrap();
    assert_eq!(metrics.len(), 1);
    let samples = &kept[scenario];
    let sc = Scenario::load(scenario).unwrap();
    assert_eq!(samples.len() as u64, sc.steps() + 1, "every step flown");
    std::fs::read(out.join(format!("{scenario}_cascade_gf.csv"))).unwrap()
}

#[test]
fn both_transports_and_both_encodings_write_the_same_csv() {
    let dirs = [
        Scratch::new("in-process"),
        Scratch::new("zenoh-json"),
        Scratch::new("zenoh-binary"),
    ];
    let runs = [
        options(Transport::InProcess, Encoding::Json),
        options(Transport::Zenoh, Encoding::Json),
        options(Transport::Zenoh, Encoding::Binary),
    ];
    let csv: Vec<Vec<u8>> = dirs
        .iter()
        .zip(&runs)
        .map(|(d, r)| flown(&d.0, "step", r))
        .collect();
    assert!(csv[0].len() > 1_000_000, "a whole flight: {} bytes", csv[0].len());
    assert!(
        csv[0] == csv[1],
        "the zenoh (JSON) CSV differs from the in-process one"
    );
    assert!(
        csv[0] == csv[2],
        "the zenoh (binary) CSV differs from the in-process one"
    );
    // Over zenoh the folder also holds the run's report, naming the FMU it hosted.
    let report = std::fs::read_to_string(dirs[1].0.join("step_cascade_gf_lockstep.json")).unwrap();
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert_eq!(report["fmu_guid"].as_str().unwrap(), fmu::xml::guid());
    assert_eq!(report["samples"].as_u64().unwrap() as usize, csv_rows(&csv[1]));
}

fn csv_rows(csv: &[u8]) -> usize {
    csv.iter().filter(|b| **b == b'\n').count() - 1
}

/// `fly` takes the spec as a value: flown twice, the same samples; the cancel flag set before the
/// start stops it before step 0 with the error that says so, and nothing flown.
#[test]
fn a_spec_flies_the_same_twice_and_a_cancelled_one_says_interrupted() {
    let sc = Scenario::load("hover").unwrap();
    let gains = ControllerGains::shipped(controller::ControllerKind::Pida);
    let lockstep = options(Transport::InProcess, Encoding::Json);
    let spec = FlightSpec {
        scenario: &sc,
        gains: &gains,
        label: "paper",
        seed: 7,
        estimator: EstimatorKind::Ekf,
        lockstep: &lockstep,
    };
    let a = flight::fly(&spec, Sinks::default()).unwrap();
    let b = flight::fly(&spec, Sinks::default()).unwrap();
    assert_eq!(a.samples, b.samples);
    assert!(matches!(a.end, sim::Outcome::Completed));
    lockstep.cancel.store(true, std::sync::atomic::Ordering::SeqCst);
    let e = flight::fly(&spec, Sinks::default()).err().unwrap();
    assert!(e.is_interrupted(), "{e}");
}

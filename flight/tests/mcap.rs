//! A flight's MCAP through the library (`OutputArgs::mcap`, what `pida fly --mcap` sets), read back
//! by an independent reader (the Python `mcap` package, `tests/support/read_mcap.py`): channels
//! and schemas, one message per step on every channel, log time = simulation time, and the values
//! equal to the CSV's bit for bit; over zenoh and in process alike, and decimated with the CSV.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::Path;
use std::process::{Command, Output};

use flight::output::OutputArgs;
use flight::{LockstepArgs, Transport};
use sim::EstimatorKind;
use support::{Scratch, fly_default, ok, python, root, short};

fn read_mcap(mcap: &Path, csv: &Path) -> Output {
    Command::new(python())
        .arg(root().join("tests/support/read_mcap.py"))
        .arg(mcap)
        .arg(csv)
        .output()
        .unwrap()
}

/// What the reader said, asserting it succeeded.
fn check(mcap: &Path, csv: &Path) -> String {
    ok(read_mcap(mcap, csv))
}

fn fly(scenario: &str, out: &Path, estimator: EstimatorKind, transport: Transport, output: OutputArgs) {
    let lockstep = LockstepArgs {
        transport,
        output,
        ..Default::default()
    };
    fly_default(scenario, out, estimator, &lockstep);
}

#[test]
fn the_mcap_of_a_flight_holds_every_step_on_every_channel_equal_to_the_csv() {
    let dir = Scratch::new("mcap");
    let sc = short("spiral", 3.0, &dir.0);
    for (transport, out) in [(Transport::Zenoh, "zenoh"), (Transport::InProcess, "direct")] {
        let out = dir.join(out);
        let file = out.join("flight.mcap");
        let output = OutputArgs {
            mcap: Some(file.clone()),
            ..Default::default()
        };
        fly(&sc, &out, EstimatorKind::Gf, transport, output);
        let said = check(&file, &out.join("spiral_gf.csv"));
        assert!(said.contains("mcap: ok, 3001 messages per channel"), "{said}");
    }
    // The reader is not fooled: the zenoh MCAP against another flight's CSV fails.
    let step = short("step", 3.0, &dir.0);
    fly(
        &step,
        &dir.join("other"),
        EstimatorKind::Gf,
        Transport::InProcess,
        OutputArgs::default(),
    );
    let o = read_mcap(
        &dir.join("zenoh").join("flight.mcap"),
        &dir.join("other").join("step_gf.csv"),
    );
    assert!(!o.status.success());
}

/// `csv_every` N with `csv_gzip`: the CSV keeps the rows of steps 0, N, 2N, … of the full CSV, byte
/// for byte once decompressed, and so does the MCAP; the full plain CSV of an earlier run under the
/// same name goes once the compressed one is complete (one result per name).
#[test]
fn decimated_compressed_csv_and_mcap_keep_every_nth_row_of_the_full_one() {
    use std::io::Read as _;
    let dir = Scratch::new("every");
    let sc = short("spiral", 2.0, &dir.0);
    let out = dir.join("out");
    fly(
        &sc,
        &out,
        EstimatorKind::Ekf,
        Transport::InProcess,
        OutputArgs::default(),
    );
    let full = std::fs::read_to_string(out.join("spiral_ekf.csv")).unwrap();
    let mcap = dir.join("every7.mcap");
    let output = OutputArgs {
        mcap: Some(mcap.clone()),
        csv_every: Some(7),
        csv_gzip: true,
        ..Default::default()
    };
    fly(&sc, &out, EstimatorKind::Ekf, Transport::InProcess, output);
    assert!(
        !out.join("spiral_ekf.csv").exists(),
        "the plain CSV of the earlier run stayed"
    );
    let mut text = String::new();
    flate2::read::GzDecoder::new(std::fs::File::open(out.join("spiral_ekf.csv.gz")).unwrap())
        .read_to_string(&mut text)
        .unwrap();
    let lines: Vec<&str> = full.lines().collect();
    let mut want: Vec<&str> = vec![lines[0]];
    want.extend(lines[1..].iter().step_by(7));
    assert_eq!(text.lines().collect::<Vec<_>>(), want);
    assert_eq!(want.len(), 1 + 2001usize.div_ceil(7));
    let plain = dir.join("every7.csv");
    std::fs::write(&plain, &text).unwrap();
    let said = check(&mcap, &plain);
    assert!(
        said.contains(&format!("mcap: ok, {} messages per channel", want.len() - 1)),
        "{said}"
    );
}

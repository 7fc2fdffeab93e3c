//! `--mcap`: the flight as an MCAP file, read back by an independent reader (the Python `mcap`
//! package, `support/read_mcap.py`): channels and schemas, one message per step on every channel,
//! log time = simulation time, and the values equal to the CSV's bit for bit; over zenoh and in
//! process alike.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::process::Command;

use support::{ok, pida, root, short, tempdir};

fn check(mcap: &std::path::Path, csv: &std::path::Path) -> String {
    let python = root().join(".venv").join("bin").join("python");
    assert!(
        python.is_file(),
        "{} missing: scripts/test.sh creates it",
        python.display()
    );
    ok(Command::new(python)
        .arg(root().join("cli/tests/support/read_mcap.py"))
        .arg(mcap)
        .arg(csv)
        .output()
        .unwrap())
}

#[test]
fn the_mcap_of_a_flight_holds_every_step_on_every_channel_equal_to_the_csv() {
    let dir = tempdir("mcap");
    let sc = short("spiral", 3.0, &dir);
    for (transport, out) in [("zenoh", "zenoh"), ("in-process", "direct")] {
        let out = dir.join(out);
        let file = out.join("flight.mcap");
        ok(pida()
            .arg("fly")
            .arg(&sc)
            .args(["--estimator", "gf", "--transport", transport, "--mcap"])
            .arg(&file)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap());
        let said = check(&file, &out.join("spiral_gf.csv"));
        assert!(said.contains("mcap: ok, 3001 messages per channel"), "{said}");
    }
    // The reader is not fooled: the zenoh MCAP against another flight's CSV fails.
    let step = short("step", 3.0, &dir);
    ok(pida()
        .arg("fly")
        .arg(&step)
        .args(["--estimator", "gf", "--transport", "in-process", "--out"])
        .arg(dir.join("other"))
        .output()
        .unwrap());
    let python = root().join(".venv").join("bin").join("python");
    let o = Command::new(python)
        .arg(root().join("cli/tests/support/read_mcap.py"))
        .arg(dir.join("zenoh").join("flight.mcap"))
        .arg(dir.join("other").join("step_gf.csv"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    // One file is one flight.
    let two = pida()
        .args(["fly", "step", "hover", "--mcap"])
        .arg(dir.join("two.mcap"))
        .arg("--out")
        .arg(dir.join("two"))
        .output()
        .unwrap();
    assert!(!two.status.success());
    assert!(String::from_utf8_lossy(&two.stderr).contains("--mcap writes one scenario"));
}

//! MCAP as processes write it: observers (`pida observe`) beside a run, read back by an independent
//! reader (the Python `mcap` package, `support/read_mcap.py`), and the options' refusals. A flight's
//! own MCAP is tested through the library (`flight/tests/mcap.rs`).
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
        .arg(root().join("tests/support/read_mcap.py"))
        .arg(mcap)
        .arg(csv)
        .output()
        .unwrap())
}

/// What only the command line can get wrong: one MCAP file is one flight, and N = 0 is refused by
/// the parser (`flight/tests/mcap.rs` checks the files themselves).
#[test]
fn mcap_and_csv_every_refuse_what_they_cannot_write() {
    let dir = tempdir("mcap-args");
    let two = pida()
        .args(["fly", "step", "hover", "--mcap"])
        .arg(dir.join("two.mcap"))
        .arg("--out")
        .arg(dir.join("two"))
        .output()
        .unwrap();
    assert!(!two.status.success());
    assert!(String::from_utf8_lossy(&two.stderr).contains("--mcap writes one scenario"));
    assert!(!dir.join("two.mcap").exists());
    let bad = pida()
        .args(["fly", "hover", "--csv-every", "0"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
}

/// `pida observe`: one observer subscribed before the run, one started once the run's telemetry shows
/// step 1,500; both write MCAPs that the independent reader checks against the run's CSV (from
/// their first step), the late one marked partial and the early one not.
#[test]
fn observers_write_what_they_saw_and_a_late_one_is_marked_partial() {
    use std::time::Duration;
    use support::{free_port, spawn, wait};
    let dir = tempdir("observe");
    let sc = short("spiral", 6.0, &dir);
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let early_ep = format!("tcp/127.0.0.1:{}", free_port());
    let limit = Duration::from_secs(120);
    let observe = |file: &str, zenoh: [&str; 2]| {
        spawn(
            pida()
                .args(["observe", "--run-id", "watched-spiral", "--mcap"])
                .arg(dir.join(file))
                .args(zenoh)
                .args(["--live=127.0.0.1:0", "--startup-timeout", "60"]),
        )
    };
    // The early observer listens and the run connects to it, so it is there from the first step
    // (an observer that connects retries on zenoh's schedule, a second or more).
    let early = observe("early.mcap", ["--listen", &early_ep]);
    std::thread::sleep(Duration::from_millis(1000));
    // Twice real time: 3 s of flight for the late observer to join.
    let flight = spawn(
        pida()
            .arg("fly")
            .arg(&sc)
            .args([
                "--estimator",
                "gf",
                "--run-id",
                "watched",
                "--listen",
                &ep,
                "--connect",
                &early_ep,
            ])
            .args(["--pace", "2", "--out"])
            .arg(dir.join("out")),
    );
    let python = root().join(".venv").join("bin").join("python");
    let w = spawn(
        Command::new(&python)
            .arg(root().join("tests/support/wait_step.py"))
            .args(["watched-spiral", &ep, "1500"]),
    );
    let (good, text) = wait(w, limit, "wait_step");
    assert!(good, "{text}");
    let late = observe("late.mcap", ["--connect", &ep]);
    let (good, text) = wait(flight, limit, "fly");
    assert!(good, "{text}");
    let csv = dir.join("out").join("spiral_gf.csv");
    for (obs, file, partial) in [(early, "early.mcap", false), (late, "late.mcap", true)] {
        let (good, text) = wait(obs, limit, "observe");
        assert!(good, "{file}: {text}");
        assert!(text.contains("end: completed"), "{file}: {text}");
        let said = check(&dir.join(file), &csv);
        assert!(
            said.contains(&format!("observed: partial={partial}")),
            "{file}: {said}"
        );
        // Telemetry is best effort: a late joiner may lose a few steps while zenoh sets up its
        // route (7 once on a loaded machine); the reader checked that they are counted, and they
        // must stay few.
        let missing: u64 = said
            .split("missing=")
            .nth(1)
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap();
        if partial {
            assert!(missing < 100, "{file}: {said}");
        } else {
            assert_eq!(missing, 0, "{file}: {said}");
        }
        let first: u64 = said
            .split("first=")
            .nth(1)
            .unwrap()
            .split(',')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        if partial {
            assert!(first >= 1500, "{file}: {said}");
        } else {
            assert_eq!(first, 0, "{said}");
            assert!(said.contains("mcap: ok, 6001 messages per channel"), "{said}");
        }
    }
    // An observer of a run that never comes says so, and writes nothing.
    let none = pida()
        .args([
            "observe",
            "--run-id",
            "nobody",
            "--connect",
            &ep,
            "--startup-timeout",
            "1",
            "--mcap",
        ])
        .arg(dir.join("none.mcap"))
        .output()
        .unwrap();
    assert!(!none.status.success());
    assert!(String::from_utf8_lossy(&none.stderr).contains("no telemetry of run `nobody`"));
    assert!(!dir.join("none.mcap").exists());
}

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
        .arg(root().join("tests/support/read_mcap.py"))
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
        .arg(root().join("tests/support/read_mcap.py"))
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

/// `--csv-every N --csv-gzip`: the CSV keeps the rows of steps 0, N, 2N, … of the full CSV, byte for
/// byte once decompressed, and so does the MCAP; the full plain CSV of an earlier run under the
/// same name goes once the compressed one is complete (one result per name).
#[test]
fn decimated_compressed_csv_and_mcap_keep_every_nth_row_of_the_full_one() {
    use std::io::Read as _;
    let dir = tempdir("every");
    let sc = short("spiral", 2.0, &dir);
    let fly = |args: &[&str]| {
        ok(pida()
            .arg("fly")
            .arg(&sc)
            .args(["--transport", "in-process", "--estimator", "ekf"])
            .args(args)
            .arg("--out")
            .arg(dir.join("out"))
            .output()
            .unwrap())
    };
    fly(&[]);
    let full = std::fs::read_to_string(dir.join("out").join("spiral_ekf.csv")).unwrap();
    let mcap = dir.join("every7.mcap");
    fly(&["--csv-every", "7", "--csv-gzip", "--mcap", mcap.to_str().unwrap()]);
    assert!(
        !dir.join("out").join("spiral_ekf.csv").exists(),
        "the plain CSV of the earlier run stayed"
    );
    let mut text = String::new();
    flate2::read::GzDecoder::new(std::fs::File::open(dir.join("out").join("spiral_ekf.csv.gz")).unwrap())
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
    // N = 0 is refused by the parser.
    let bad = pida()
        .args(["fly", "hover", "--csv-every", "0"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
}

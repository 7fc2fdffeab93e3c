//! `pida campaign run --workers`: runs flown by `pida worker`s over zenoh give the merged table of a
//! local run byte for byte, also when a worker is killed mid-campaign, when one takes a run and
//! dies without answering, and when one answers with a forged result (another run's id): each of
//! those runs must have been flown again elsewhere, and the forged one refused.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::{free_port, ok, pida, python, root, tempdir};

/// 2 scenarios × 2 controllers × 6 seeds = 24 runs of 20 s (a tenth of a second or so each, so
/// that a worker is killed while it flies), each with its trace (a row every 0.5 s).
const CAMPAIGN: &str = r#"
name = "workers"
duration = 20.0
traces = { every = 500 }
scenarios = ["step", "spiral"]
controllers = ["pida", "cascade"]
estimators = ["ekf"]
seeds = { first = 1, count = 6 }
[perturb]
mass = { uniform = [-0.1, 0.1] }
"#;

fn tables(dir: &std::path::Path) -> (Vec<u8>, Vec<u8>) {
    (
        std::fs::read(dir.join("results.parquet")).unwrap(),
        std::fs::read(dir.join("results.csv")).unwrap(),
    )
}

fn merge(from: &std::path::Path, to: &std::path::Path) {
    ok(pida()
        .args(["campaign", "merge"])
        .arg(from)
        .arg("--out")
        .arg(to)
        .output()
        .unwrap());
}

#[test]
fn a_campaign_over_workers_one_killed_one_silent_one_forging_gives_the_local_table() {
    let dir = tempdir("campaign-workers");
    let file = dir.join("campaign.toml");
    std::fs::write(&file, CAMPAIGN).unwrap();
    ok(pida()
        .args(["campaign", "run"])
        .arg(&file)
        .args(["--threads", "2", "--out"])
        .arg(dir.join("local"))
        .output()
        .unwrap());
    merge(&dir.join("local"), &dir.join("local-merged"));

    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let worker = |name: &str| {
        pida()
            .args(["worker", "--name", name, "--threads", "1", "--connect", &ep])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let helper = |name: &str, forge: bool| {
        let mut c = Command::new(python());
        c.arg(root().join("tests/support/blackhole_worker.py"))
            .args([name, &ep, "1"]);
        if forge {
            c.arg("--forge");
        }
        c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
    };
    let out = dir.join("workers");
    // The coordinator listens, every worker connects to it; one local thread, so the workers fly
    // most of the runs.
    let coordinator = pida()
        .args(["campaign", "run"])
        .arg(&file)
        .args([
            "--threads",
            "1",
            "--workers",
            "5",
            "--worker-timeout",
            "5",
            "--listen",
            &ep,
        ])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut w1 = worker("w1");
    let mut w2 = worker("w2");
    let mut w3 = worker("w3");
    let hole = helper("w4-hole", false);
    let forger = helper("w5-forger", true);
    // Kill w2 once the campaign is well under way (some results landed, most not).
    let runs = out.join("runs");
    let started = Instant::now();
    let landed = || {
        std::fs::read_dir(&runs)
            .map(|d| {
                d.filter_map(Result::ok)
                    .filter(|e| e.path().extension().is_some_and(|x| x == "json"))
                    .count()
            })
            .unwrap_or(0)
    };
    while landed() < 4 && started.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let at_kill = landed();
    w2.kill().unwrap();
    let o = coordinator.wait_with_output().unwrap();
    for w in [&mut w1, &mut w3] {
        let _ = w.kill();
        let _ = w.wait();
    }
    let _ = w2.wait();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{text}");
    assert!(
        at_kill < 24,
        "every run had landed before the kill: nothing was tested ({text})"
    );
    assert!(
        text.contains(r#"workers present: ["w1", "w2", "w3", "w4-hole", "w5-forger"]"#),
        "{text}"
    );
    // The helpers' own counts: the black hole took a run and answered none; the forger answered.
    let hole = String::from_utf8_lossy(&hole.wait_with_output().unwrap().stdout).into_owned();
    let forger = String::from_utf8_lossy(&forger.wait_with_output().unwrap().stdout).into_owned();
    assert!(hole.contains("took 1 jobs, answered 0"), "{hole}\n{text}");
    assert!(forger.contains("answered 1"), "{forger}\n{text}");
    merge(&out, &dir.join("workers-merged"));
    let (a, b) = (
        tables(&dir.join("local-merged")),
        tables(&dir.join("workers-merged")),
    );
    assert!(
        a.1 == b.1,
        "the CSV of the campaign over workers differs from the local one:\n{text}"
    );
    assert!(a.0 == b.0, "the Parquet tables differ:\n{text}");
    // And every run's trace, whoever flew it.
    let traces = |d: &std::path::Path| {
        let mut v: Vec<(std::ffi::OsString, Vec<u8>)> = std::fs::read_dir(d.join("runs"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.to_string_lossy().ends_with(".csv.gz"))
            .map(|p| (p.file_name().unwrap().to_owned(), std::fs::read(&p).unwrap()))
            .collect();
        v.sort();
        v
    };
    let (ta, tb) = (traces(&dir.join("local")), traces(&out));
    assert_eq!(ta.len(), 24);
    assert!(
        ta == tb,
        "the traces of the campaign over workers differ from the local ones"
    );
    eprintln!("{} of 24 runs had landed at the kill\n{text}", at_kill);
}

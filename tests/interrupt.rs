//! Ctrl-C (SIGINT) in the long commands, as a user presses it: a clean stop within a second, exit code
//! 130, what was recorded written and marked incomplete, the recording's end line counting exactly
//! those samples, an earlier complete result untouched; a peer stopped mid-run is named by the
//! coordinator; an interrupted tuning resumes to the very result of an uninterrupted one.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use support::{free_port, pida, short, spawn, tempdir};

fn sigint(c: &Child) {
    let s = Command::new("kill")
        .args(["-INT", &c.id().to_string()])
        .status()
        .unwrap();
    assert!(s.success(), "kill -INT failed");
}

/// Waits at most `limit` for the child; (exit code, stdout + stderr). Kills and fails on a hang.
fn finish(mut c: Child, limit: Duration, what: &str) -> (Option<i32>, String) {
    let start = Instant::now();
    while c.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            let _ = c.kill();
            let o = c.wait_with_output().unwrap();
            panic!(
                "{what} did not stop within {limit:?} of Ctrl-C: {}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = c.wait_with_output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.code(), text)
}

/// Where child `c` writes the recording of `rec` while its run goes on (`run.tmp-<pid>.pidarec`: a
/// recording is renamed into place when it ends, like every result).
fn recording(rec: &Path, c: &Child) -> PathBuf {
    let stem = rec.file_stem().unwrap().to_string_lossy();
    let ext = rec.extension().unwrap().to_string_lossy();
    rec.with_file_name(format!("{stem}.tmp-{}.{ext}", c.id()))
}

/// Waits until `path` holds at least `bytes` (the run is well under way).
fn grown(path: &Path, bytes: u64, c: &mut Child) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::fs::metadata(path).map_or(0, |m| m.len()) < bytes {
        assert!(
            c.try_wait().unwrap().is_none(),
            "the run ended before it could be interrupted"
        );
        assert!(Instant::now() < deadline, "{} never grew", path.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn rows(csv: &Path) -> usize {
    csv::Reader::from_path(csv).unwrap().records().count()
}

#[test]
fn ctrl_c_in_fly_stops_the_lockstep_keeps_the_record_and_the_earlier_result_and_exits_130() {
    let dir = tempdir("int-fly");
    // 600 s of spiral: minutes over zenoh, so the interrupt lands mid-run.
    let sc = short("spiral", 600.0, &dir);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("spiral.csv"), "an earlier complete result\n").unwrap();
    let rec = dir.join("run.pidarec");
    std::fs::write(&rec, "an earlier complete recording\n").unwrap();
    let mut c = spawn(
        pida()
            .arg("fly")
            .arg(&sc)
            .arg("--record")
            .arg(&rec)
            .arg("--out")
            .arg(&out),
    );
    grown(&recording(&rec, &c), 2_000_000, &mut c);
    let pressed = Instant::now();
    sigint(&c);
    let (code, text) = finish(c, Duration::from_secs(10), "pida fly");
    let took = pressed.elapsed();
    println!("pida fly stopped {took:?} after Ctrl-C");
    assert_eq!(code, Some(130), "{text}");
    assert!(took < Duration::from_secs(1), "{took:?} from Ctrl-C to the exit");
    assert!(text.contains("interrupted"), "{text}");
    assert_eq!(
        std::fs::read_to_string(out.join("spiral.csv")).unwrap(),
        "an earlier complete result\n"
    );
    let partial = rows(&out.join("spiral.incomplete.csv"));
    assert!(partial > 1000 && partial < 600_001, "{partial} rows");
    let why = std::fs::read_to_string(out.join("spiral.incomplete.txt")).unwrap();
    assert!(
        why.contains(&format!("{partial} of 600001")) && why.contains("interrupted"),
        "{why}"
    );
    // The recording, beside the earlier complete one and marked incomplete like the CSV, ends with
    // the samples the CSV holds (it said 0 before).
    assert_eq!(
        std::fs::read_to_string(&rec).unwrap(),
        "an earlier complete recording\n"
    );
    let text = std::fs::read_to_string(dir.join("run.incomplete.pidarec")).unwrap();
    let end: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(end["end"]["samples"].as_u64(), Some(partial as u64), "{end}");
    assert!(
        end["end"]["status"].as_str().unwrap().contains("interrupted"),
        "{end}"
    );
    // No temporary file is left behind.
    for e in std::fs::read_dir(&out)
        .unwrap()
        .chain(std::fs::read_dir(&dir).unwrap())
    {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.contains(".tmp-"), "{name}");
    }
}

#[test]
fn ctrl_c_in_a_peer_makes_it_leave_with_130_and_the_bridge_names_it() {
    let dir = tempdir("int-peer");
    let sc = short("spiral", 600.0, &dir);
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let out = dir.join("out");
    let rec = dir.join("run.pidarec");
    let mut bridge = spawn(
        pida()
            .arg("bridge")
            .arg(&sc)
            .args(["--run-id", "intpeer", "--listen", &ep, "--record"])
            .arg(&rec)
            .arg("--out")
            .arg(&out),
    );
    let est = spawn(pida().args(["peer", "estimator", "--run-id", "intpeer", "--connect", &ep]));
    let ctl = spawn(pida().args(["peer", "controller", "--run-id", "intpeer", "--connect", &ep]));
    // Once the run is well under way (its recording grows), interrupt the controller.
    grown(&recording(&rec, &bridge), 1_000_000, &mut bridge);
    sigint(&ctl);
    let (c_code, c) = finish(ctl, Duration::from_secs(5), "controller peer");
    let (b_code, b) = finish(bridge, Duration::from_secs(15), "bridge");
    let (_, e) = finish(est, Duration::from_secs(15), "estimator peer");
    assert_eq!(c_code, Some(130), "controller: {c}");
    assert_eq!(b_code, Some(1), "bridge: {b}\nestimator: {e}");
    assert!(
        b.contains("controller") && b.contains("run aborted at step"),
        "{b}"
    );
    assert!(rows(&out.join("spiral.incomplete.csv")) > 10);
}

#[test]
fn ctrl_c_in_paper_and_in_a_worker_exits_130() {
    let dir = tempdir("int-paper");
    let out = dir.join("out");
    let mut c = spawn(pida().args(["paper", "--out"]).arg(&out));
    grown(&out.join("hover.csv.gz"), 1, &mut c);
    sigint(&c);
    let (code, text) = finish(c, Duration::from_secs(10), "pida paper");
    assert_eq!(code, Some(130), "{text}");
    // Stopped before its end: no summary claims a complete set of results.
    assert!(!out.join("metrics.md").exists(), "{text}");

    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let w = spawn(pida().args([
        "worker",
        "--name",
        "int-worker",
        "--threads",
        "1",
        "--listen",
        &ep,
    ]));
    // Once it serves (its zenoh endpoint accepts a connection), not after a fixed sleep.
    let port: u16 = ep.rsplit(':').next().unwrap().parse().unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "the worker never listened on {ep}");
        std::thread::sleep(Duration::from_millis(20));
    }
    sigint(&w);
    let (code, text) = finish(w, Duration::from_secs(5), "pida worker");
    assert_eq!(code, Some(130), "{text}");
    assert!(text.contains("0 evaluations"), "{text}");
}

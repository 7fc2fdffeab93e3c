//! `pida tune --workers`: the tuned gains are bit-identical to a local run whatever the workers, also
//! when a worker is killed mid-tuning, and when a worker takes jobs and dies without answering them
//! (each of them must then have been evaluated again elsewhere).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

fn pida() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pida"))
}

#[test]
fn tuning_over_workers_one_of_them_killed_gives_the_local_result() {
    let dir = std::env::temp_dir().join(format!("pida-workers-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let iters = "20";
    let local = pida()
        .args(["tune", "step", "--iters", iters, "--out"])
        .arg(dir.join("local"))
        .output()
        .unwrap();
    assert!(
        local.status.success(),
        "{}",
        String::from_utf8_lossy(&local.stderr)
    );
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let ep = format!("tcp/127.0.0.1:{port}");
    // The tuner listens and every worker connects to it: no discovery by gossip needed.
    let spawn_worker = |name: &str| {
        pida()
            .args(["worker", "--name", name, "--threads", "1", "--connect", &ep])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let tune = pida()
        .args([
            "tune",
            "step",
            "--iters",
            iters,
            "--workers",
            "3",
            "--worker-timeout",
            "5",
            "--listen",
            &ep,
        ])
        // One local thread: the workers get most of the jobs, so the kill lands mid-evaluation.
        .env("RAYON_NUM_THREADS", "1")
        .arg("--out")
        .arg(dir.join("workers"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut w1 = spawn_worker("w1");
    let mut w2 = spawn_worker("w2");
    // A third that takes jobs, never answers them, and dies: the lost jobs must be re-done
    // elsewhere, or the result would differ (or the tuning fail).
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    assert!(
        python.is_file(),
        "{}: scripts/test.sh creates it",
        python.display()
    );
    let hole = Command::new(python)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/blackhole_worker.py"))
        .args(["w3", &ep, "1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Kill one worker while the tuning runs (it is evaluating nearly all the time): a second after
    // the tuner saw all three (a fixed delay from the spawn killed it before it was seen on a slow
    // machine, and the tuner then waited for a third worker in vain).
    let mut tune = tune;
    let stdout = tune.stdout.take().unwrap();
    let (seen_tx, seen_rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        use std::io::BufRead;
        let mut text = String::new();
        for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
            if line.starts_with("workers present:") {
                let _ = seen_tx.send(());
            }
            text.push_str(&line);
            text.push('\n');
        }
        text
    });
    let seen = seen_rx.recv_timeout(Duration::from_secs(60)).is_ok();
    std::thread::sleep(Duration::from_millis(1000));
    w2.kill().unwrap();
    let o = tune.wait_with_output().unwrap();
    let text = reader.join().unwrap();
    assert!(
        seen,
        "the tuner never saw its workers: {text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = w1.kill();
    let _ = w1.wait();
    let _ = w2.wait();
    let hole = hole.wait_with_output().unwrap();
    let hole = String::from_utf8_lossy(&hole.stdout);
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("by workers"), "{text}");
    // The black hole really took jobs (its own count, not the tuner's) and answered none.
    let took: u64 = hole
        .split("took ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0);
    assert!(
        took >= 1 && hole.contains("answered 0"),
        "black hole: {hole}\ntuner: {text}"
    );
    eprintln!(
        "{}",
        text.lines()
            .filter(|l| l.contains("evaluations"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    let a = std::fs::read(dir.join("local").join("tuned.toml")).unwrap();
    let b = std::fs::read(dir.join("workers").join("tuned.toml")).unwrap();
    assert!(
        a == b,
        "the distributed tuning differs from the local one:\n{text}"
    );
}

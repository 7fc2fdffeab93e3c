//! A long flight's memory does not grow with its steps: `pida fly` over 10⁶ steps of the spiral
//! (the zenoh lockstep in one process: the coordinator hosting the FMU, the estimator and the
//! controller peers), its resident set sampled from /proc while it flies. Keeping every sample
//! (583 bytes each) would add 583 MB; the metrics accumulate as it flies and the figures come from a
//! bounded decimation, so the growth after start-up must stay within a few megabytes. The files it
//! writes while flying (CSV, MCAP) are complete and hold what was asked.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::time::{Duration, Instant};

use support::{pida, short, tempdir};

fn rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}

#[test]
fn a_million_steps_fly_in_flat_memory() {
    let dir = tempdir("flat-memory");
    let sc = short("spiral", 1000.0, &dir);
    let out = dir.join("out");
    let mcap = dir.join("long.mcap");
    let mut child = pida()
        .arg("fly")
        .arg(&sc)
        .args(["--csv-every", "1000", "--mcap"])
        .arg(&mcap)
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let started = Instant::now();
    let mut rss = Vec::new();
    while child.try_wait().unwrap().is_none() {
        assert!(
            started.elapsed() < Duration::from_secs(900),
            "10⁶ steps took more than 15 minutes"
        );
        // From 1 s in: the start-up (zenoh, the FMU, the peers) over.
        if started.elapsed() > Duration::from_secs(1)
            && let Some(kb) = rss_kb(pid)
        {
            rss.push(kb);
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let o = child.wait_with_output().unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        rss.len() >= 10,
        "too few samples of the flight's memory ({}) to say it is flat",
        rss.len()
    );
    // The first samples may still be zenoh's and the FMU's start-up: growth is read from the
    // first tenth of the run on.
    let from = rss[rss.len() / 10];
    let max = *rss.iter().max().unwrap();
    assert!(
        max.saturating_sub(from) < 16 * 1024,
        "the flight grew from {from} kB to {max} kB over 10⁶ steps (samples: {rss:?})"
    );
    assert!(max < 100 * 1024, "{max} kB resident");
    // Every 1000th of the 1,000,001 steps: 1001 rows and the header, the last at t = 1000 s.
    let csv = std::fs::read_to_string(out.join("spiral.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 1002, "{}", rows[0]);
    assert!(rows[1001].starts_with("1000,"), "{}", rows[1001]);
    assert!(rows[2].starts_with("1,"), "{}", rows[2]);
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("spiral_metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["duration"].as_f64(), Some(1000.0));
    assert!(metrics["position_rmse"].as_f64().unwrap() < 1.0, "{metrics}");
    assert!(std::fs::metadata(&mcap).unwrap().len() > 10_000);
    for f in ["spiral_attitude.png", "spiral_trajectory_2d.png"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // Nothing temporary is left beside the results.
    for e in std::fs::read_dir(&out).unwrap() {
        let name = e.unwrap().file_name();
        assert!(!name.to_string_lossy().contains(".tmp-"), "{name:?} left");
    }
}

//! The `pida` binary as a user runs it.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::process::Command;

fn pida() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pida"))
}

/// A folder for one test, removed when the test passes (see [`support::TempDir`]); created by the
/// command under test, which is part of what these tests check.
fn tempdir(tag: &str) -> support::TempDir {
    let d = support::tempdir(&format!("cli-{tag}"));
    let _ = std::fs::remove_dir(&d);
    d
}

#[test]
fn fly_disturbance_writes_a_csv_with_units_and_one_row_per_step() {
    let out = tempdir("fly");
    let status = pida()
        .args(["fly", "disturbance", "--seed", "3", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let mut reader = csv::Reader::from_path(out.join("disturbance.csv")).unwrap();
    let header = reader.headers().unwrap().clone();
    assert_eq!(&header[0], "t [s]");
    assert!(header.iter().any(|h| h == "true phi [rad]") && header.iter().any(|h| h == "F4 [N]"));
    let phi = header.iter().position(|h| h == "true phi [rad]").unwrap();
    let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 10_001, "initial row plus one per 1 ms step over 10 s");
    let last_t: f64 = rows[10_000][0].parse().unwrap();
    assert!((last_t - 10.0).abs() < 1e-9);
    // Before the disturbance starts the roll is exactly zero; by the end it is not.
    let phi_at = |k: usize| rows[k][phi].parse::<f64>().unwrap();
    assert_eq!(phi_at(999), 0.0);
    assert!(phi_at(10_000).abs() > 1e-3);
    // The same seed again gives the same bytes.
    let again = tempdir("fly-again");
    assert!(
        pida()
            .args(["fly", "disturbance", "--seed", "3", "--out"])
            .arg(&again)
            .status()
            .unwrap()
            .success()
    );
    assert_eq!(
        std::fs::read(out.join("disturbance.csv")).unwrap(),
        std::fs::read(again.join("disturbance.csv")).unwrap()
    );
}

#[test]
fn a_bad_scenario_file_fails_with_a_message_naming_file_and_key() {
    let dir = tempdir("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("broken.toml");
    std::fs::write(
        &file,
        "name = \"x\"\nduration = 1.0\ncontrol = \"none\"\n[plant]\nmass = -2.0\n",
    )
    .unwrap();
    let out = pida()
        .arg("fly")
        .arg(&file)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("broken.toml") && err.contains("plant.mass"), "{err}");
    assert!(
        !dir.join("out").exists(),
        "nothing is written for a refused scenario"
    );
}

#[test]
fn fly_step_with_a_gains_file_writes_csv_figures_and_metrics() {
    let out = tempdir("step");
    let gains = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("gains/paper-literal.toml");
    let status = pida()
        .args(["fly", "step", "--gains"])
        .arg(&gains)
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    for f in [
        "step.csv",
        "step_attitude.png",
        "step_rates.png",
        "step_altitude.png",
        "step_trajectory_2d.png",
        "step_trajectory_3d.png",
        "metrics.md",
    ] {
        let len = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 300, "{f} missing or empty");
    }
    let png = std::fs::read(out.join("step_attitude.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("step_metrics.json")).unwrap()).unwrap();
    assert_eq!(json["label"], "paper-literal");
    assert_eq!(json["channels"].as_array().unwrap().len(), 4);
    assert!(json["channels"][0]["overshoot_pct"].as_f64().is_some());
}

#[test]
fn a_bad_gains_file_fails_before_anything_is_written() {
    let dir = tempdir("badgains");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("g.toml");
    let text =
        std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("gains/paper.toml"))
            .unwrap();
    std::fs::write(&file, text.replace("tf = 0.0437", "tf = -1.0")).unwrap();
    let out = pida()
        .args(["fly", "step", "--gains"])
        .arg(&file)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("g.toml") && err.contains("roll.tf"), "{err}");
    assert!(!dir.join("out").exists());
}

#[test]
fn bench_estimators_writes_a_table_for_every_filter() {
    let out = tempdir("bench");
    let status = pida()
        .args([
            "bench",
            "estimators",
            "--seeds",
            "1",
            "--controllers",
            "pida-tuned",
            "--estimators",
            "ekf,none",
            "--axes",
            "latency",
            "--out",
        ])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("bench_estimators.json")).unwrap()).unwrap();
    let ungm = json["ungm"].as_array().unwrap();
    assert_eq!(ungm.len(), 3);
    let rmse = |name: &str| {
        ungm.iter().find(|r| r["estimator"] == name).unwrap()["mean_rmse"]
            .as_f64()
            .unwrap()
    };
    assert!(rmse("gf") < rmse("ekf") && rmse("pf") < rmse("ekf"));
    // In the loop: 4 latencies x 2 estimators x 1 controller x 1 seed, each against the truth.
    let rows: Vec<serde_json::Value> =
        serde_json::from_slice(&std::fs::read(out.join("bench_estimators_loop.json")).unwrap()).unwrap();
    assert_eq!(rows.len(), 8);
    let row = |case: &str, est: &str| {
        rows.iter()
            .find(|r| r["case"] == case && r["estimator"] == est)
            .unwrap_or_else(|| panic!("no row {case} {est}"))
    };
    // The EKF fuses late samples at their stamps: it holds every latency, no lag at 20 ms, and its
    // NEES is a number; the raw measurements lag by the latency and the flight is lost at 100 ms.
    for ms in [0, 20, 50, 100] {
        let r = row(&format!("step latency {ms} ms"), "ekf");
        assert_eq!(r["held"], true, "{r}");
        assert!(r["consistency"]["nees"].as_f64().unwrap() < 24.0, "{r}");
    }
    assert!(
        row("step latency 20 ms", "ekf")["roll_lag"]
            .as_f64()
            .unwrap()
            .abs()
            <= 0.001 + 1e-12
    );
    let raw = row("step latency 100 ms", "none");
    assert_eq!(raw["held"], false, "{raw}");
    assert!((raw["roll_lag"].as_f64().unwrap() - 0.1).abs() < 0.003, "{raw}");
    assert!(
        std::fs::read_to_string(out.join("bench_estimators_loop.md"))
            .unwrap()
            .contains("| step latency 20 ms | pida-tuned | ekf | 1/1 |")
    );
}

#[test]
fn fly_with_the_genetic_filter_names_its_outputs_after_it() {
    let out = tempdir("gf");
    let status = pida()
        .args(["fly", "step", "--estimator", "gf", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    assert!(out.join("step_gf.csv").exists() && out.join("step_gf_attitude.png").exists());
    let bad = pida()
        .args(["fly", "step", "--estimator", "ukf"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("ukf"));
}

fn tune(out: &std::path::Path, iters: &str, extra: &[&str], threads: &str) -> std::process::Output {
    pida()
        .args(["tune", "step", "--iters", iters, "--out"])
        .arg(out)
        .args(extra)
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap()
}

#[test]
fn tune_writes_gains_that_fly_reads_and_is_thread_count_and_resume_independent() {
    let a = tempdir("tune-a");
    let out = tune(&a, "6", &[], "2");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in [
        "tuned.toml",
        "convergence.csv",
        "convergence.png",
        "tune_metrics.md",
        "checkpoint.json",
    ] {
        assert!(a.join(f).exists(), "{f} missing");
    }
    // The tuned objective is no worse than the paper's (SDSA keeps the start point's value).
    let table = std::fs::read_to_string(a.join("tune_metrics.md")).unwrap();
    let line = table.lines().next().unwrap();
    let nums: Vec<f64> = line
        .split_whitespace()
        .filter_map(|w| w.trim_end_matches(',').parse().ok())
        .collect();
    assert_eq!(nums.len(), 2, "{line}");
    assert!(nums[1] < nums[0], "tuning did not lower the objective: {line}");
    // `pida fly --gains` reads the result.
    let fly = pida()
        .args(["fly", "step", "--gains"])
        .arg(a.join("tuned.toml"))
        .arg("--out")
        .arg(a.join("fly"))
        .status()
        .unwrap();
    assert!(fly.success());
    // One thread gives the same bits as two.
    let b = tempdir("tune-b");
    assert!(tune(&b, "6", &[], "1").status.success());
    assert_eq!(
        std::fs::read(a.join("tuned.toml")).unwrap(),
        std::fs::read(b.join("tuned.toml")).unwrap()
    );
    // Three iterations, then resume to six: the same result as six at once.
    let c = tempdir("tune-c");
    assert!(tune(&c, "3", &[], "2").status.success());
    let resumed = tune(&c, "6", &["--resume"], "2");
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    assert_eq!(
        std::fs::read(a.join("convergence.csv")).unwrap(),
        std::fs::read(c.join("convergence.csv")).unwrap()
    );
    assert_eq!(
        std::fs::read(a.join("tuned.toml")).unwrap(),
        std::fs::read(c.join("tuned.toml")).unwrap()
    );
    // A mismatched resume is refused.
    let bad = tune(&c, "6", &["--resume", "--seed", "9"], "2");
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("another run"));
}

#[test]
fn ctrl_c_stops_tuning_cleanly_with_a_checkpoint() {
    let d = tempdir("tune-int");
    let mut child = pida()
        .args(["tune", "step", "--iters", "500", "--out"])
        .arg(&d)
        .spawn()
        .unwrap();
    // Wait for the first checkpoint (written once the simplexes are evaluated), then a little more.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !d.join("checkpoint.json").exists() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    std::thread::sleep(std::time::Duration::from_secs(2));
    let _ = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let status = child.wait().unwrap();
    // A clean stop (everything written), and the exit code of a job ended by Ctrl-C.
    assert_eq!(
        status.code(),
        Some(130),
        "interrupted tuning must stop cleanly with 130"
    );
    let ckpt: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("checkpoint.json")).unwrap()).unwrap();
    let it = ckpt["sdsa"]["iteration"].as_u64().unwrap();
    assert!(it < 500, "stopped at iteration {it}");
    assert!(d.join("tuned.toml").exists());
    // Resumed after the Ctrl-C to two more iterations: the very bits of an uninterrupted run.
    let target = (it + 2).to_string();
    let resumed = tune(&d, &target, &["--resume"], "2");
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    let fresh = tempdir("tune-int-fresh");
    assert!(tune(&fresh, &target, &[], "2").status.success());
    for f in ["convergence.csv", "tuned.toml"] {
        assert_eq!(
            std::fs::read(d.join(f)).unwrap(),
            std::fs::read(fresh.join(f)).unwrap(),
            "{f} after resuming from the interrupted run"
        );
    }
    // A resume with other base gains, or after the scenario file changed, is refused by name.
    let base = support::root().join("gains").join("paper-literal.toml");
    let other = tune(&d, "600", &["--resume", "--gains", base.to_str().unwrap()], "2");
    let e = String::from_utf8_lossy(&other.stderr);
    assert!(!other.status.success() && e.contains("base gains"), "{e}");
}

#[test]
fn a_resume_after_the_scenario_file_changed_is_refused() {
    let d = tempdir("tune-edited");
    std::fs::create_dir_all(&d).unwrap();
    let sc = support::short("step", 3.0, &d);
    let run = |extra: &[&str]| {
        pida()
            .arg("tune")
            .arg(&sc)
            .arg("--out")
            .arg(d.join("out"))
            .args(extra)
            .output()
            .unwrap()
    };
    assert!(run(&["--iters", "2"]).status.success());
    // Same name, same options, another experiment.
    let text = std::fs::read_to_string(&sc)
        .unwrap()
        .replace("duration = 3", "duration = 4");
    std::fs::write(&sc, text).unwrap();
    let o = run(&["--resume", "--iters", "4"]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("scenario definitions"), "{e}");
}

/// `pida bench controllers --seeds 1`: one row per gains set × scenario × estimator, each with
/// exactly the documented fields, every number finite.
#[test]
fn the_shipped_convergence_record_belongs_to_the_shipped_tuned_gains() {
    // Fig. 6 without --tune draws gains/pida-tuned.convergence.csv: its iterations are the ones the
    // gains file says SDSA ran, and its last best value is the one the file records.
    let root = env!("CARGO_MANIFEST_DIR");
    let gains = std::fs::read_to_string(format!("{root}/gains/pida-tuned.toml")).unwrap();
    let record = std::fs::read_to_string(format!("{root}/gains/pida-tuned.convergence.csv")).unwrap();
    let rows: Vec<(u64, f64)> = record
        .lines()
        .skip(1)
        .map(|l| {
            let (i, v) = l.split_once(',').unwrap();
            (i.parse().unwrap(), v.parse().unwrap())
        })
        .collect();
    assert!(
        gains.contains(&format!("(SDSA, {} iterations,", rows.len())),
        "{}",
        &gains[..300]
    );
    let best = rows.last().unwrap().1;
    assert!(
        gains.contains(&format!("on its own episode seed: {best})")),
        "last best {best} is not the gains file's SDSA best"
    );
    assert!(
        rows.windows(2).all(|w| w[1].0 == w[0].0 + 1 && w[1].1 <= w[0].1),
        "a best-so-far record"
    );
}

/// `pida replay`'s exit status is the replay's verdict (what a script tests): 0 for the fixture's
/// controller (identical), 1 for its estimator (the GF changed since; `flight/tests/record.rs`
/// checks the reports themselves).
#[test]
fn replay_exits_zero_when_identical_and_one_when_the_component_differs() {
    let fixture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/step-gf-protocol2.pidarec"
    );
    for (component, code) in [("controller", 0), ("estimator", 1)] {
        let o = pida()
            .args(["replay", fixture, "--component", component])
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(code),
            "{component}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

/// `pida fly --airframe`: the flight on a Crazyflie holds the 27 g vehicle's hover (the rotors at
/// m g / 4 = 0.0662 N each, the altitude kept), named `<scenario>-crazyflie`; an unknown airframe
/// and a scenario written for its own airframe are refused, writing nothing.
#[test]
fn fly_on_another_airframe_from_the_command_line() {
    let out = tempdir("airframe");
    let run = pida()
        .args([
            "fly",
            "hover",
            "--airframe",
            "crazyflie",
            "--transport",
            "in-process",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let mut reader = csv::Reader::from_path(out.join("hover-crazyflie.csv")).unwrap();
    let header = reader.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (f1, h) = (col("F1 [N]"), col("true altitude [m]"));
    let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
    let hover = 0.027 * 9.81 / 4.0;
    for r in [&rows[1], &rows[rows.len() - 1]] {
        let f: f64 = r[f1].parse().unwrap();
        assert!(
            (f - hover).abs() < 1e-12,
            "F1 = {f} N, a Crazyflie hovers on {hover} N a rotor"
        );
        let alt: f64 = r[h].parse().unwrap();
        assert!((alt - 50.0).abs() < 1e-6, "altitude {alt} m");
    }

    let bad = tempdir("airframe-bad");
    let run = pida()
        .args([
            "fly",
            "hover",
            "--airframe",
            "no-such",
            "--transport",
            "in-process",
            "--out",
        ])
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        !run.status.success() && err.contains("crazyflie") && err.contains("hummingbird"),
        "{err}"
    );
    let run = pida()
        .args([
            "fly",
            "step-payload",
            "--airframe",
            "crazyflie",
            "--transport",
            "in-process",
            "--out",
        ])
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains("`model`"), "{err}");
    assert!(!bad.exists(), "a refused flight wrote {}", bad.display());
    let _ = std::fs::remove_dir_all(&out);
}

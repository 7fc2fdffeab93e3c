//! The `pida` binary as a user runs it.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::process::Command;

fn pida() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pida"))
}

fn tempdir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("pida-cli-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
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
fn paper_runs_the_open_loop_experiments_into_one_folder() {
    let out = tempdir("paper");
    let status = pida().args(["paper", "--out"]).arg(&out).status().unwrap();
    assert!(status.success());
    let summary = std::fs::read_to_string(out.join("metrics.md")).unwrap();
    assert!(
        summary.contains("| hover |") && summary.contains("| disturbance |"),
        "{summary}"
    );
    // Every figure of the paper, under its number (Fig. 1 is a drawing), as a PNG.
    for name in [
        "fig02_rates_initial.png",
        "fig03_attitude_initial.png",
        "fig04_rates_disturbed.png",
        "fig05_attitude_disturbed.png",
        "fig06_sdsa_convergence.png",
        "fig07_attitude_step_pida_vs_gf.png",
        "fig08_rates_step_pida_vs_gf.png",
        "fig09_altitude_step_pida_vs_gf.png",
        "fig10_trajectory_2d_spiral_pida_vs_gf.png",
        "fig11_trajectory_3d_spiral_pida_vs_gf.png",
        "fig12_spiral_responses_pida_vs_gf.png",
    ] {
        let bytes = std::fs::read(out.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(
            bytes.starts_with(b"\x89PNG") && bytes.len() > 20_000,
            "{name}: not a drawn PNG"
        );
    }
    // The sweep: 2 latencies x 3 missing fractions x 3 estimators x 4 channels.
    let sweep = std::fs::read_to_string(out.join("dropout_sweep.md")).unwrap();
    assert_eq!(sweep.lines().count(), 2 + 2 * 3 * 3 * 4, "{sweep}");
    // The claims table states facts: each verdict is its rule applied to numbers recomputed here.
    let claims = std::fs::read_to_string(out.join("paper.md")).unwrap();
    support::facts::claims_are_the_rules_applied_to_numbers_recomputed_from_the_files(&out, &claims);
    // And the committed claims table is what the command writes for the default seeds (the
    // "did anything change" check).
    let committed = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/paper.md")).unwrap();
    assert!(
        claims == committed,
        "docs/paper.md is not what `pida paper` writes now; regenerate it with `pida paper --out results && cp results/paper.md docs/`\n--- written ---\n{claims}"
    );
    // Paper Figs. 2-3: at hover trim without noise the vehicle does not move in 60 s. The paper's CSVs
    // are gzip-compressed and keep every 10th step (100 Hz) by default.
    let gz = flate2::read::GzDecoder::new(std::fs::File::open(out.join("hover.csv.gz")).unwrap());
    let mut reader = csv::Reader::from_reader(gz);
    let rows: Vec<csv::StringRecord> = reader.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 6_001);
    let header = reader.headers().unwrap().clone();
    let first = header.iter().position(|h| h == "true x [m]").unwrap();
    assert_eq!(&rows[1][0], "0.01", "the second row is step 10");
    let last = &rows[6_000];
    assert_eq!(&last[0], "60");
    for (i, field) in last.iter().enumerate().skip(first).take(12) {
        let v: f64 = field.parse().unwrap();
        let want = if i == first + 2 { -50.0 } else { 0.0 };
        assert!((v - want).abs() < 1e-9, "{} ended at {v}", &header[i]);
    }
    // An MCAP beside every CSV, and results a user can keep: at most 70 MB in all.
    let (mut csvs, mut mcaps, mut bytes) = (Vec::new(), Vec::new(), 0);
    for e in std::fs::read_dir(&out).unwrap() {
        let e = e.unwrap();
        let name = e.file_name().to_string_lossy().into_owned();
        bytes += e.metadata().unwrap().len();
        if let Some(stem) = name.strip_suffix(".csv.gz") {
            csvs.push(stem.to_owned());
        } else if let Some(stem) = name.strip_suffix(".mcap") {
            mcaps.push(stem.to_owned());
        }
        assert!(
            !name.ends_with(".csv"),
            "{name}: a plain CSV in the paper's default results"
        );
    }
    csvs.sort();
    mcaps.sort();
    assert!(csvs.len() >= 14, "{csvs:?}");
    assert_eq!(csvs, mcaps);
    // 60 MB until the estimates carried their σ (12 more numbers a row in the CSVs and the MCAPs'
    // `/estimate`: 62.8 MB measured); the bound is against runaway growth (a default once wrote 516 MB).
    assert!(bytes <= 70_000_000, "the paper's results are {bytes} bytes");
    // Not left behind in the temporary folder once checked.
    let _ = std::fs::remove_dir_all(&out);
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
fn bench_controllers_writes_one_finite_row_per_combination() {
    let out = tempdir("bench-controllers");
    let o = pida()
        .args(["bench", "controllers", "--seeds", "1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("bench_controllers.json")).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    // 6 gains sets (paper, pida-tuned, cascade, cascade-tuned, se3, se3-tuned) × 5 scenarios ×
    // 3 estimators.
    assert_eq!(rows.len(), 6 * 5 * 3);
    let fields = [
        "controller",
        "gains",
        "scenario",
        "estimator",
        "seeds",
        "position_rmse_m",
        "position_max_m",
        "time_saturated_fraction",
        "channels",
        "us_per_step",
    ];
    let finite = |v: &serde_json::Value, what: &str| {
        if !v.is_null() {
            let x = v.as_f64().unwrap_or_else(|| panic!("{what}: {v}"));
            assert!(x.is_finite(), "{what} = {x}");
        }
    };
    let mut controllers = std::collections::BTreeSet::new();
    for r in rows {
        let o = r.as_object().unwrap();
        let mut keys: Vec<&str> = o.keys().map(String::as_str).collect();
        keys.sort_unstable();
        let mut want = fields.to_vec();
        want.sort_unstable();
        assert_eq!(keys, want, "{r}");
        controllers.insert(o["controller"].as_str().unwrap().to_owned());
        assert_eq!(o["seeds"], 1);
        finite(&o["position_rmse_m"], "position_rmse_m");
        // These are always numbers (serde writes NaN as null: a null here is a NaN).
        for k in ["position_max_m", "time_saturated_fraction", "us_per_step"] {
            assert!(o[k].as_f64().is_some_and(f64::is_finite), "{k}: {r}");
        }
        let f = o["time_saturated_fraction"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&f));
        let trajectory = o["scenario"] != "step" && o["scenario"] != "step-realistic-c";
        assert_eq!(o["position_rmse_m"].is_null(), !trajectory, "{r}");
        let ch = o["channels"].as_array().unwrap();
        assert_eq!(ch.len(), 4);
        for c in ch {
            let c = c.as_object().unwrap();
            let mut keys: Vec<&str> = c.keys().map(String::as_str).collect();
            keys.sort_unstable();
            assert_eq!(
                keys,
                ["bound_s", "channel", "overshoot_pct", "rms_effort", "settling_s"]
            );
            for k in ["bound_s", "overshoot_pct", "settling_s"] {
                finite(&c[k], k);
            }
            assert!(c["rms_effort"].as_f64().is_some_and(f64::is_finite), "{r}");
        }
    }
    assert_eq!(
        controllers.into_iter().collect::<Vec<_>>(),
        ["cascade", "pida", "se3"],
        "every controller of the line-up"
    );
    let md = std::fs::read_to_string(out.join("bench_controllers.md")).unwrap();
    assert_eq!(
        md.lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with("| controller"))
            .count(),
        90
    );
}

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

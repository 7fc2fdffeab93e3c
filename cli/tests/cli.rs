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
    let gains = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../gains/paper-literal.toml");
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
        std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../gains/paper.toml"))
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
    claims_are_the_rules_applied_to_numbers_recomputed_from_the_files(&out, &claims);
    // And the committed claims table is what the command writes for the default seeds (the
    // "did anything change" check).
    let committed =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/paper.md")).unwrap();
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

/// Columns of a gzip CSV of the results, by header name.
fn gz_columns(path: &std::path::Path, names: &[&str]) -> Vec<Vec<f64>> {
    let gz = flate2::read::GzDecoder::new(std::fs::File::open(path).unwrap());
    let mut reader = csv::Reader::from_reader(gz);
    let header = reader.headers().unwrap().clone();
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == *n)
                .unwrap_or_else(|| panic!("{n}"))
        })
        .collect();
    let mut cols = vec![Vec::new(); names.len()];
    for r in reader.records() {
        let r = r.unwrap();
        for (c, i) in cols.iter_mut().zip(&idx) {
            c.push(r[*i].parse::<f64>().unwrap_or(f64::NAN));
        }
    }
    cols
}

/// The verdict word of the claims table's row at `place` (its last cell, before the colon).
fn verdict_of(claims: &str, place: &str) -> String {
    let line = claims
        .lines()
        .find(|l| l.starts_with(&format!("| {place} |")))
        .unwrap_or_else(|| panic!("no row `{place}` in\n{claims}"));
    let cell = line.trim_end_matches('|').rsplit(" | ").next().unwrap().trim();
    cell.split(':').next().unwrap().to_owned()
}

/// The claims table says what each claim's rule (`sim::verdict`, unit-tested) says of numbers this
/// test recomputes from the run's own CSVs and the sweep's own rows, not from the table.
fn claims_are_the_rules_applied_to_numbers_recomputed_from_the_files(out: &std::path::Path, claims: &str) {
    use sim::verdict as rule;
    let largest = |v: &[Vec<f64>]| {
        v.iter()
            .flatten()
            .fold(0.0_f64, |m, x| m.max(x.abs()))
            .to_degrees()
    };
    // Figs. 2-3.
    let h = gz_columns(
        &out.join("hover.csv.gz"),
        &[
            "true phi [rad]",
            "true theta [rad]",
            "true psi [rad]",
            "true p [rad/s]",
            "true q [rad/s]",
            "true r [rad/s]",
        ],
    );
    let want = rule::trim_holds(largest(&h[..3]), largest(&h[3..]));
    assert_eq!(verdict_of(claims, "§5, Figs. 2–3"), want.word());
    // Figs. 4-5: the roll at the end.
    let d = gz_columns(&out.join("disturbance.csv.gz"), &["true phi [rad]"]);
    let end = d[0].last().unwrap().to_degrees();
    assert_eq!(
        verdict_of(claims, "§5, Figs. 4–5"),
        rule::disturbance_destabilises(end).word()
    );
    // Figs. 10-11: horizontal RMSE of the CSVs' 100 Hz rows (the metrics use every step; the
    // verdict compares the two, which the decimation does not turn over at the measured gap).
    let rmse = |file: &str| {
        let c = gz_columns(
            &out.join(file),
            &["true x [m]", "true y [m]", "ref x [m]", "ref y [m]"],
        );
        let n = c[0].len() as f64;
        let sum: f64 = (0..c[0].len())
            .map(|k| (c[0][k] - c[2][k]).powi(2) + (c[1][k] - c[3][k]).powi(2))
            .sum();
        (sum / n).sqrt()
    };
    let (pida, gf) = (rmse("spiral.csv.gz"), rmse("spiral_gf.csv.gz"));
    eprintln!("spiral RMSE from the CSVs: PIDA {pida:.4} m, PIDA-GF {gf:.4} m");
    assert_eq!(
        verdict_of(claims, "§5, Figs. 10–11"),
        rule::gf_spiral_closer(gf, pida).word()
    );
    // Fig. 6: the shipped record's first and last best values.
    let record = std::fs::read_to_string(support::root().join("gains/pida-tuned.convergence.csv")).unwrap();
    let best: Vec<f64> = record
        .lines()
        .skip(1)
        .map(|l| l.split_once(',').unwrap().1.parse().unwrap())
        .collect();
    let want = rule::sdsa_converges(best[0], *best.last().unwrap());
    assert_eq!(verdict_of(claims, "§5, Fig. 6"), want.word());
    // The missing-measurement sweep: its ranking from its own rows (dropout_sweep.json).
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("dropout_sweep.json")).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    let mut conditions: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r["latency"].as_f64().unwrap(), r["dropout"].as_f64().unwrap()))
        .collect();
    conditions.dedup();
    conditions.sort_by(|a, b| a.partial_cmp(b).unwrap());
    conditions.dedup();
    assert_eq!(conditions.len(), 6, "2 latencies x 3 missing fractions");
    let (mut lossy, mut wins) = (0, 0);
    for (latency, dropout) in conditions {
        let entries: Vec<rule::SweepEntry<'_>> = rows
            .iter()
            .filter(|r| r["latency"].as_f64() == Some(latency) && r["dropout"].as_f64() == Some(dropout))
            .map(|r| rule::SweepEntry {
                estimator: r["estimator"].as_str().unwrap(),
                stopped: !r["stopped_at"].is_null(),
                attitude_rms: r["channels"].as_array().unwrap()[..3]
                    .iter()
                    .map(|c| c["rms_error"].as_f64().unwrap())
                    .sum(),
            })
            .collect();
        assert_eq!(
            entries.len(),
            3,
            "PIDA, PIDA-GF, PIDA-EKF at {dropout} / {latency}"
        );
        let best = rule::sweep_best(&entries).unwrap();
        if dropout > 0.0 || latency > 0.0 {
            lossy += 1;
            wins += usize::from(best.estimator == "PIDA-GF");
        }
        let cell = format!("{:.0} % / {:.0} ms: ", dropout * 100.0, latency * 1e3);
        let at = claims.find(&cell).unwrap_or_else(|| panic!("{cell}"));
        let tail = &claims[at..];
        let said = &tail[..tail.find(')').unwrap()];
        assert!(
            said.ends_with(&format!("(best {}", best.estimator)),
            "{said}: best is {}",
            best.estimator
        );
    }
    assert!(
        claims.contains(&format!("PIDA-GF best in {wins} of {lossy} lossy conditions")),
        "the sweep's rows give {wins} of {lossy}"
    );
    assert_eq!(
        verdict_of(claims, "§5 (before Fig. 7)"),
        rule::gf_best_when_lossy(wins, lossy).word()
    );
    // §4: the payload's mass from gf-params' CSV over the last 20 s, and the altitude steady-state
    // error (mean |final reference − altitude| over the last second) with it and with the plain GF.
    let c = gz_columns(
        &out.join("step-payload_gf-params.csv.gz"),
        &["t [s]", "est mass [kg]"],
    );
    let late: Vec<f64> = (0..c[0].len())
        .filter(|&k| c[0][k] >= 20.0)
        .map(|k| c[1][k])
        .collect();
    let mean = late.iter().sum::<f64>() / late.len() as f64;
    let ss = |file: &str| {
        let c = gz_columns(
            &out.join(file),
            &["t [s]", "ref altitude [m]", "true altitude [m]"],
        );
        let (end, target) = (*c[0].last().unwrap(), *c[1].last().unwrap());
        let tail: Vec<f64> = (0..c[0].len())
            .filter(|&k| c[0][k] >= end - 1.0)
            .map(|k| (target - c[2][k]).abs())
            .collect();
        tail.iter().sum::<f64>() / tail.len() as f64
    };
    let (with, plain) = (ss("step-payload_gf-params.csv.gz"), ss("step-payload_gf.csv.gz"));
    eprintln!(
        "step-payload from the CSVs: mass {mean:.4} kg, altitude steady-state {with:.4} m, plain GF {plain:.4} m"
    );
    // scenarios/step-payload.toml: the plant 15 % over the 0.8 kg model.
    let want = rule::payload_found(mean, 0.92, Some(with), Some(plain));
    assert_eq!(verdict_of(claims, "§4, §5 (last paragraph)"), want.word());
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
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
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

/// Fig. 6 without --tune draws the shipped record; the record is re-derived here: the first 25
/// iterations of the command in gains/pida-tuned.toml's provenance (its seed, scenarios, start and
/// bounds), run again, give the record's first 25 rows bit for bit (the first improvement is at
/// iteration 24, so the prefix includes a descent).
#[test]
fn the_shipped_convergence_record_is_what_its_provenance_command_runs() {
    let gains: toml::Table =
        toml::from_str(&std::fs::read_to_string(support::root().join("gains/pida-tuned.toml")).unwrap())
            .unwrap();
    let command = gains["provenance"]["command"].as_str().unwrap();
    let mut args: Vec<String> = command.split_whitespace().map(str::to_owned).collect();
    assert_eq!(args.remove(0), "pida");
    let iters = args.iter().position(|a| a == "--iters").unwrap();
    args[iters + 1] = "25".into();
    let out = tempdir("fig6");
    support::ok(
        pida()
            .current_dir(support::root())
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap(),
    );
    let again = std::fs::read_to_string(out.join("convergence.csv")).unwrap();
    let shipped = std::fs::read_to_string(support::root().join("gains/pida-tuned.convergence.csv")).unwrap();
    let prefix: Vec<&str> = shipped.lines().take(26).collect();
    let again: Vec<&str> = again.lines().collect();
    assert_eq!(again, prefix);
    assert_ne!(prefix[1], prefix[25], "the prefix includes a descent");
    let _ = std::fs::remove_dir_all(&out);
}

/// What a user flies without `--gains` is the best gains shipped for the law: the tuned cascade
/// and SE(3) (0.0177 m each on seed 1), not their hand-designed starts (0.0369 m and 0.0276 m).
/// The RMSE is recomputed from the CSV's truth and reference columns, as the metrics define it
/// (horizontal distance).
#[test]
fn the_default_cascade_and_se3_fly_the_tuned_gains_on_the_spiral() {
    let out = tempdir("defaults");
    for controller in ["cascade", "se3"] {
        let o = pida()
            .args(["fly", "spiral", "--controller", controller])
            .args(["--transport", "in-process", "--seed", "1", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        support::ok(o);
        let mut reader = csv::Reader::from_path(out.join(format!("spiral_{controller}.csv"))).unwrap();
        let header = reader.headers().unwrap().clone();
        let col = |name: &str| header.iter().position(|h| h == name).unwrap();
        let (x, y, rx, ry) = (
            col("true x [m]"),
            col("true y [m]"),
            col("ref x [m]"),
            col("ref y [m]"),
        );
        let (mut sum, mut n) = (0.0, 0.0);
        for r in reader.records() {
            let r = r.unwrap();
            let v = |i: usize| r[i].parse::<f64>().unwrap();
            sum += (v(x) - v(rx)).powi(2) + (v(y) - v(ry)).powi(2);
            n += 1.0;
        }
        let rmse = (sum / n).sqrt();
        eprintln!("{controller}: default spiral RMSE {rmse:.4} m");
        assert!(
            rmse <= 0.02,
            "{controller}: the default flies {rmse} m on the spiral"
        );
    }
}

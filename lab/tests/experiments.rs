//! The experiments through the library. The paper (`lab::paper::run`, what `pida paper` runs, with
//! the command line's defaults): every figure drawn, the sweep's table, the claims table's verdicts
//! recomputed from the written files, and the committed docs/paper.md equal to what the run writes.
//! The controllers' benchmark (`lab::bench::controllers`): one finite row per combination. One
//! test binary, so that the two long tests run side by side.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use lab::paper::PaperArgs;
use support::{Scratch, facts};

#[test]
fn paper_runs_the_open_loop_experiments_into_one_folder() {
    let scratch = Scratch::new("paper");
    let out = scratch.0.clone();
    lab::paper::run(&PaperArgs {
        out: out.clone(),
        seed: None,
        tune: false,
        lockstep: flight::LockstepArgs::default(),
    })
    .unwrap();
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
    facts::claims_are_the_rules_applied_to_numbers_recomputed_from_the_files(&out, &claims);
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
}

#[test]
fn bench_controllers_writes_one_finite_row_per_combination() {
    let scratch = Scratch::new("bench-controllers");
    let out = scratch.0.clone();
    // Every combination, each scenario cut to 4 s: the table's shape and finiteness are what is
    // checked here, not the numbers of record (`pida bench controllers` without --duration).
    lab::bench::controllers(&out, 1, Some(4.0)).unwrap();
    let rows: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("bench_controllers.json")).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    // 6 gains sets (paper, pida-tuned, cascade, cascade-tuned, se3, se3-tuned) × 7 scenarios ×
    // 3 estimators.
    assert_eq!(rows.len(), 6 * 7 * 3);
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
        let trajectory = !o["scenario"].as_str().unwrap().starts_with("step");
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
        6 * 7 * 3
    );
    let scenarios: std::collections::BTreeSet<&str> =
        rows.iter().map(|r| r["scenario"].as_str().unwrap()).collect();
    assert!(
        scenarios.contains("spiral-wind") && scenarios.contains("step-gust"),
        "the bench flies in wind too: {scenarios:?}"
    );
}

#[test]
fn bench_air_writes_its_two_ratios_from_one_run() {
    let scratch = Scratch::new("bench-air");
    lab::bench_air::run(&scratch.0, 1).unwrap();
    let rows: serde_json::Value =
        serde_json::from_slice(&std::fs::read(scratch.0.join("bench_air.json")).unwrap()).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 2, "the closed loop and the plant alone");
    for r in rows {
        let (off, on, ratio) = (
            r["off_us_per_step"].as_f64().unwrap(),
            r["on_us_per_step"].as_f64().unwrap(),
            r["ratio"].as_f64().unwrap(),
        );
        assert!(off > 0.0 && on > 0.0 && off.is_finite() && on.is_finite(), "{r}");
        assert!((ratio - on / off).abs() < 1e-12, "{r}");
    }
    let md = std::fs::read_to_string(scratch.0.join("bench_air.md")).unwrap();
    assert_eq!(
        md.lines()
            .filter(|l| l.starts_with("| ") && !l.starts_with("| what"))
            .count(),
        2
    );
}

/// `pida bench components`: every row's FMU answered the native component's inputs to the bit
/// (the benchmark fails otherwise) and its numbers are one run's.
#[test]
fn bench_components_times_each_component_native_and_as_its_fmu() {
    let scratch = Scratch::new("bench-components");
    let rows = lab::bench_components::run(&scratch.0).unwrap();
    let names: Vec<&str> = rows.iter().map(|r| r.component.as_str()).collect();
    assert_eq!(
        names,
        [
            "controller pida",
            "controller pida, watched (another tool's FMU)",
            "controller cascade",
            "controller se3",
            "estimator none",
            "estimator ekf",
            "estimator pf"
        ]
    );
    for r in &rows {
        assert!(r.native_us > 0.0 && r.fmu_us > 0.0, "{r:?}");
        assert!((r.ratio - r.fmu_us / r.native_us).abs() < 1e-12, "{r:?}");
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(scratch.0.join("bench_components.json")).unwrap()).unwrap();
    assert_eq!(json.as_array().unwrap().len(), rows.len());
}

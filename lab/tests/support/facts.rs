//! The paper's claims table checked as facts: each verdict recomputed from the run's own files
//! with the rule of `sim::verdict` (used by `experiments.rs`).

/// Columns of a gzip CSV of the results, by header name.
pub fn gz_columns(path: &std::path::Path, names: &[&str]) -> Vec<Vec<f64>> {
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
pub fn verdict_of(claims: &str, place: &str) -> String {
    let line = claims
        .lines()
        .find(|l| l.starts_with(&format!("| {place} |")))
        .unwrap_or_else(|| panic!("no row `{place}` in\n{claims}"));
    let cell = line.trim_end_matches('|').rsplit(" | ").next().unwrap().trim();
    cell.split(':').next().unwrap().to_owned()
}

/// The claims table says what each claim's rule (`sim::verdict`, unit-tested) says of numbers this
/// test recomputes from the run's own CSVs and the sweep's own rows, not from the table.
pub fn claims_are_the_rules_applied_to_numbers_recomputed_from_the_files(
    out: &std::path::Path,
    claims: &str,
) {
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
    let record = std::fs::read_to_string(super::root().join("gains/pida-tuned.convergence.csv")).unwrap();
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

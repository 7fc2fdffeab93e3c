//! What a user gets without asking: the default gains of each law, and the shipped tuning record
//! re-derived from the command its gains file says wrote it.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use support::{pida, tempdir};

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

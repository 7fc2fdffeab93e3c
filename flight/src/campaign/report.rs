//! `pida campaign report`: the comparison figures of a merged campaign, one per scenario and
//! metric, a box per controller and estimator over the seeds and perturbations (completed runs).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::merge::quantile;
use crate::figures::{BoxRow, boxes};
use crate::{Context, Result};

/// The metrics drawn: column, axis label, log axis.
const METRICS: [(&str, &str, bool); 5] = [
    ("position_rmse", "position RMSE (m)", true),
    ("time_saturated", "time saturated (s)", false),
    ("roll_settling_time", "roll settling time (s)", false),
    ("altitude_settling_time", "altitude settling time (s)", false),
    ("estimator_nees", "estimator NEES (12 when honest)", true),
];

/// Draws the figures of the merged table in `merged` (its results.csv) into `<out>/figures/`;
/// returns the files written.
pub fn report(merged: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let csv_path = merged.join("results.csv");
    let mut reader = csv::Reader::from_path(&csv_path)
        .with_context(|| format!("reading {} (merge first)", csv_path.display()))?;
    let header = reader
        .headers()
        .with_context(|| format!("reading {}", csv_path.display()))?
        .clone();
    let col = |name: &str| -> Result<usize> {
        header.iter().position(|h| h == name).ok_or_else(|| {
            crate::Error::msg(format!(
                "{}: no column `{name}`: not a merged campaign",
                csv_path.display()
            ))
        })
    };
    let (sc, ctl, est, outcome) = (
        col("scenario")?,
        col("controller")?,
        col("estimator")?,
        col("outcome")?,
    );
    let metric_cols: Vec<usize> = METRICS.iter().map(|(m, _, _)| col(m)).collect::<Result<_>>()?;
    // (scenario, metric) → (controller / estimator) → values.
    let mut values: BTreeMap<(String, usize), BTreeMap<String, Vec<f64>>> = BTreeMap::new();
    for (line, record) in reader.records().enumerate() {
        let r = record.with_context(|| format!("{}: row {}", csv_path.display(), line + 2))?;
        if &r[outcome] != "completed" {
            continue;
        }
        for (k, &c) in metric_cols.iter().enumerate() {
            if r[c].is_empty() {
                continue;
            }
            let v: f64 = r[c].parse().map_err(|e| {
                crate::Error::msg(format!(
                    "{}: row {}: `{}`: {e}",
                    csv_path.display(),
                    line + 2,
                    &r[c]
                ))
            })?;
            values
                .entry((r[sc].to_owned(), k))
                .or_default()
                .entry(format!("{} / {}", &r[ctl], &r[est]))
                .or_default()
                .push(v);
        }
    }
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut files = Vec::new();
    for ((scenario, k), groups) in values {
        let (metric, label, log) = METRICS[k];
        let rows: Vec<BoxRow> = groups
            .into_iter()
            .map(|(g, mut v)| {
                v.sort_by(f64::total_cmp);
                let q = |p| quantile(&v, p).unwrap_or(f64::NAN);
                BoxRow {
                    label: g,
                    n: v.len(),
                    quantiles: [q(0.1), q(0.25), q(0.5), q(0.75), q(0.9)],
                }
            })
            .collect();
        let path = dir.join(format!("{scenario}_{metric}.png"));
        boxes(
            &path,
            &format!("{scenario}: {label}, 10/25/50/75/90th percentiles"),
            label,
            &rows,
            log,
        )?;
        files.push(path);
    }
    Ok(files)
}

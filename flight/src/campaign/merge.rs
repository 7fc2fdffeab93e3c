//! Merging results folders into one table: `results.parquet` (Apache Parquet), `results.csv` and
//! `summary.md` (medians and percentiles per scenario, controller and estimator).
//!
//! Rows are in plan order (the manifest's) and every value is formatted from the result files alone,
//! so the three files are byte-identical whatever the shard count, the order the runs were flown in,
//! the machine or the backend (local, Slurm, Kubernetes) that flew them. A run found in two folders
//! must have the same result in both (a campaign is deterministic: a difference is a bug, named).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, RecordBatch, StringArray, UInt64Array};
use arrow_schema::{DataType, Field, Schema};

use super::run::{Manifest, RunResult, read_result, result_path};
use crate::{Context, Result};

/// The channels of a result, in table order.
const CHANNELS: [&str; 4] = ["roll", "pitch", "yaw", "altitude"];

/// Rows per Parquet row group and per read batch: the merge holds one batch of results at a time
/// (and the few numbers the summary needs of every run), so a 10⁷-run campaign merges in bounded
/// memory.
const BATCH: usize = 65_536;

/// What [`merge`] wrote.
#[derive(Debug, Clone)]
pub struct Merged {
    /// Rows written.
    pub rows: usize,
    /// Runs of the plan without a result (only with `partial`).
    pub missing: usize,
    /// The files written.
    pub files: Vec<PathBuf>,
}

/// A real-valued column's value of a result (none: empty in the CSV, null in Parquet).
type RealOf = Box<dyn Fn(&RunResult) -> Option<f64>>;

/// One column of the table.
enum Column {
    Text(&'static str, fn(&RunResult) -> String),
    Int(&'static str, fn(&RunResult) -> u64),
    Real(String, RealOf),
}

impl Column {
    fn name(&self) -> &str {
        match self {
            Self::Text(n, _) | Self::Int(n, _) => n,
            Self::Real(n, _) => n,
        }
    }
}

/// The table's columns: the axes, the outcome, then the metrics. `perturbed` are the names of the
/// campaign's perturbed parameters (each a column `perturb_<name>`).
fn columns(perturbed: &[String]) -> Vec<Column> {
    let mut c = vec![
        Column::Text("campaign", |r| r.campaign.clone()),
        Column::Text("id", |r| r.id.clone()),
        Column::Text("scenario", |r| r.scenario.clone()),
        Column::Text("controller", |r| r.controller.clone()),
        Column::Text("estimator", |r| r.estimator.clone()),
        Column::Int("seed", |r| r.seed),
    ];
    for name in perturbed {
        let n = name.clone();
        c.push(Column::Real(
            format!("perturb_{name}"),
            Box::new(move |r| r.perturbation.get(&n).copied()),
        ));
    }
    c.push(Column::Text("outcome", |r| r.outcome.clone()));
    c.push(Column::Text("outcome_detail", |r| r.outcome_detail.clone()));
    c.push(Column::Real("duration".into(), Box::new(|r| Some(r.duration))));
    c.push(Column::Real(
        "position_rmse".into(),
        Box::new(|r| r.position_rmse),
    ));
    c.push(Column::Real(
        "position_max_error".into(),
        Box::new(|r| r.position_max_error),
    ));
    c.push(Column::Real(
        "time_saturated".into(),
        Box::new(|r| Some(r.time_saturated)),
    ));
    for ch in CHANNELS {
        c.push(Column::Real(
            format!("{ch}_overshoot_pct"),
            Box::new(move |r| r.channels.get(ch).and_then(|c| c.overshoot_pct)),
        ));
        c.push(Column::Real(
            format!("{ch}_settling_time"),
            Box::new(move |r| r.channels.get(ch).and_then(|c| c.settling_time)),
        ));
        c.push(Column::Real(
            format!("{ch}_rms_error"),
            Box::new(move |r| r.channels.get(ch).map(|c| c.rms_error)),
        ));
    }
    c.push(Column::Real(
        "estimator_nees".into(),
        Box::new(|r| r.estimator_nees),
    ));
    c.push(Column::Real(
        "estimator_diverged_s".into(),
        Box::new(|r| r.estimator_diverged_s),
    ));
    c
}

/// The metrics the summary reports, with their unit.
const SUMMARY: [(&str, &str); 8] = [
    ("position_rmse", "m"),
    ("position_max_error", "m"),
    ("time_saturated", "s"),
    ("roll_settling_time", "s"),
    ("altitude_settling_time", "s"),
    ("roll_overshoot_pct", "%"),
    ("altitude_overshoot_pct", "%"),
    ("estimator_nees", ""),
];

/// A CSV field: a finite number in Rust's shortest round-trip form, nothing for none.
fn real(v: Option<f64>) -> String {
    v.map(|v| format!("{v}")).unwrap_or_default()
}

/// Finds run `id`'s result in `dirs`: the one valid file (the same bytes wherever it is found).
fn find(dirs: &[PathBuf], id: &str) -> Result<Option<(RunResult, Vec<u8>)>> {
    let mut found: Option<(RunResult, Vec<u8>, PathBuf)> = None;
    for d in dirs {
        let p = result_path(d, id);
        if !p.exists() {
            continue;
        }
        let r = read_result(&p)?;
        let bytes = std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?;
        if let Some((_, b, q)) = &found {
            crate::ensure!(
                *b == bytes,
                "run {id} has different results in {} and {} (the same run flown twice must give the \
                 same bits)",
                q.display(),
                p.display()
            );
        } else {
            found = Some((r, bytes, p));
        }
    }
    Ok(found.map(|(r, b, _)| (r, b)))
}

/// Merges the results folders `dirs` (one campaign: the same manifest in each) into `out`. Every
/// run of the plan must have a result unless `partial`. Each file is written atomically.
pub fn merge(dirs: &[PathBuf], out: &Path, partial: bool) -> Result<Merged> {
    crate::ensure!(!dirs.is_empty(), "merge: no results folder given");
    let manifest = Manifest::read(&dirs[0])?;
    for d in &dirs[1..] {
        let m = Manifest::read(d)?;
        crate::ensure!(
            m == manifest,
            "{} holds another plan than {} (campaign `{}`, {} runs vs `{}`, {} runs)",
            d.display(),
            dirs[0].display(),
            m.campaign,
            m.runs.len(),
            manifest.campaign,
            manifest.runs.len()
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let csv_path = out.join("results.csv");
    let parquet_path = out.join("results.parquet");
    let md_path = out.join("summary.md");
    let (csv_tmp, parquet_tmp) = (
        crate::temporary_beside(&csv_path),
        crate::temporary_beside(&parquet_path),
    );
    let result = write_tables(dirs, &manifest, partial, &csv_tmp, &parquet_tmp);
    let (rows, missing, groups, perturbed) = match result {
        Ok(v) => v,
        Err(e) => {
            let _ = std::fs::remove_file(&csv_tmp);
            let _ = std::fs::remove_file(&parquet_tmp);
            return Err(e);
        }
    };
    let md = summary(&manifest, rows, missing, &perturbed, &groups);
    for (tmp, path) in [(&csv_tmp, &csv_path), (&parquet_tmp, &parquet_path)] {
        std::fs::rename(tmp, path).with_context(|| format!("writing {}", path.display()))?;
    }
    crate::write_atomic(&md_path, md)?;
    Ok(Merged {
        rows,
        missing,
        files: vec![parquet_path, csv_path, md_path],
    })
}

/// Per (scenario, controller, estimator): the runs, those lost, and each summary metric's values
/// over the completed runs.
#[derive(Default)]
struct Group {
    runs: usize,
    lost: usize,
    values: BTreeMap<&'static str, Vec<f64>>,
}

type Groups = BTreeMap<(String, String, String), Group>;

/// What the tables' pass returns: rows written, runs missing, the summary's groups, the perturbed
/// parameters' names.
type Tables = (usize, usize, Groups, Vec<String>);

fn write_tables(
    dirs: &[PathBuf],
    manifest: &Manifest,
    partial: bool,
    csv_tmp: &Path,
    parquet_tmp: &Path,
) -> Result<Tables> {
    let mut csv =
        csv::Writer::from_path(csv_tmp).with_context(|| format!("writing {}", csv_tmp.display()))?;
    let mut parquet: Option<(parquet::arrow::ArrowWriter<std::fs::File>, Arc<Schema>)> = None;
    let mut cols: Option<Vec<Column>> = None;
    let mut perturbed: Vec<String> = Vec::new();
    let mut groups = Groups::new();
    let (mut rows, mut missing) = (0, Vec::new());
    for chunk in manifest.runs.chunks(BATCH) {
        let mut batch = Vec::with_capacity(chunk.len());
        for id in chunk {
            match find(dirs, id)? {
                Some((r, _)) => {
                    crate::ensure!(
                        r.campaign == manifest.campaign,
                        "{}: a result of campaign `{}`, not `{}`",
                        result_path(&dirs[0], id).display(),
                        r.campaign,
                        manifest.campaign
                    );
                    batch.push(r);
                }
                None => missing.push(id.clone()),
            }
        }
        if !partial && !missing.is_empty() {
            crate::bail!(
                "{} of {} runs have no result (first: {}); run the missing shards (`pida campaign \
                 status` lists them) or merge with --partial",
                missing.len(),
                manifest.runs.len(),
                missing.iter().take(5).cloned().collect::<Vec<_>>().join(", ")
            );
        }
        if batch.is_empty() {
            continue;
        }
        if cols.is_none() {
            perturbed = batch[0].perturbation.keys().cloned().collect();
            let c = columns(&perturbed);
            csv.write_record(c.iter().map(Column::name))?;
            cols = Some(c);
        }
        let c = cols.as_ref().ok_or_else(|| crate::Error::msg("no columns"))?;
        for r in &batch {
            crate::ensure!(
                r.perturbation.keys().eq(perturbed.iter()),
                "{}: perturbs {:?}, the campaign's other runs {:?}",
                result_path(&dirs[0], &r.id).display(),
                r.perturbation.keys().collect::<Vec<_>>(),
                perturbed
            );
            csv.write_record(c.iter().map(|col| match col {
                Column::Text(_, f) => f(r),
                Column::Int(_, f) => f(r).to_string(),
                Column::Real(_, f) => real(f(r)),
            }))?;
            let g = groups
                .entry((r.scenario.clone(), r.controller.clone(), r.estimator.clone()))
                .or_default();
            g.runs += 1;
            if r.outcome != "completed" {
                g.lost += 1;
                continue;
            }
            for (name, _) in SUMMARY {
                if let Some(Column::Real(_, f)) = c.iter().find(|col| col.name() == name)
                    && let Some(v) = f(r)
                {
                    g.values.entry(name).or_default().push(v);
                }
            }
        }
        let arrays: Vec<ArrayRef> = c
            .iter()
            .map(|col| -> ArrayRef {
                match col {
                    Column::Text(_, f) => Arc::new(StringArray::from_iter_values(batch.iter().map(f))),
                    Column::Int(_, f) => Arc::new(UInt64Array::from_iter_values(batch.iter().map(f))),
                    Column::Real(_, f) => Arc::new(Float64Array::from_iter(batch.iter().map(f))),
                }
            })
            .collect();
        if parquet.is_none() {
            let schema = Arc::new(Schema::new(
                c.iter()
                    .map(|col| match col {
                        Column::Text(n, _) => Field::new(*n, DataType::Utf8, false),
                        Column::Int(n, _) => Field::new(*n, DataType::UInt64, false),
                        Column::Real(n, _) => Field::new(n.as_str(), DataType::Float64, true),
                    })
                    .collect::<Vec<_>>(),
            ));
            let file = std::fs::File::create(parquet_tmp)
                .with_context(|| format!("writing {}", parquet_tmp.display()))?;
            let props = parquet::file::properties::WriterProperties::builder()
                .set_created_by(format!("pida-cosim {}", env!("CARGO_PKG_VERSION")))
                .set_compression(parquet::basic::Compression::SNAPPY)
                .set_max_row_group_row_count(Some(BATCH))
                .build();
            let w = parquet::arrow::ArrowWriter::try_new(file, schema.clone(), Some(props))
                .map_err(|e| crate::Error::msg(format!("{}: {e}", parquet_tmp.display())))?;
            parquet = Some((w, schema));
        }
        if let Some((w, schema)) = parquet.as_mut() {
            let rb = RecordBatch::try_new(schema.clone(), arrays)
                .map_err(|e| crate::Error::msg(format!("{}: {e}", parquet_tmp.display())))?;
            w.write(&rb)
                .map_err(|e| crate::Error::msg(format!("{}: {e}", parquet_tmp.display())))?;
        }
        rows += batch.len();
    }
    crate::ensure!(rows > 0, "no run has a result yet: nothing to merge");
    csv.flush()?;
    if let Some((w, _)) = parquet {
        w.close()
            .map_err(|e| crate::Error::msg(format!("{}: {e}", parquet_tmp.display())))?;
    }
    Ok((rows, missing.len(), groups, perturbed))
}

/// The `p`-quantile of sorted `v` by linear interpolation between the closest ranks (Hyndman and
/// Fan's type 7, numpy's default).
pub fn quantile(v: &[f64], p: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let h = (v.len() - 1) as f64 * p;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    Some(v[lo] + (h - lo as f64) * (v[hi] - v[lo]))
}

/// A number with four significant digits (the summary's precision; the table keeps every bit).
fn sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

/// "p50 [p10, p90]" of `v`.
fn spread(v: &mut [f64]) -> String {
    v.sort_by(f64::total_cmp);
    match (quantile(v, 0.5), quantile(v, 0.1), quantile(v, 0.9)) {
        (Some(m), Some(lo), Some(hi)) => format!("{} [{}, {}]", sig(m), sig(lo), sig(hi)),
        _ => "–".to_owned(),
    }
}

fn summary(
    manifest: &Manifest,
    rows: usize,
    missing: usize,
    perturbed: &[String],
    groups: &Groups,
) -> String {
    let lost: usize = groups.values().map(|g| g.lost).sum();
    let mut s = String::new();
    let _ = writeln!(s, "# Campaign `{}`\n", manifest.campaign);
    let _ = writeln!(
        s,
        "{rows} runs of {} planned ({missing} missing), {lost} lost (the plant refused a step: \
         tumbled or crashed). Each cell is the median [10th, 90th percentile] over the completed \
         runs of that row (seeds{}), linear interpolation between ranks; `–`: no value (a metric of \
         another kind of scenario).\n",
        manifest.runs.len(),
        if perturbed.is_empty() {
            String::new()
        } else {
            format!(" and perturbations of {}", perturbed.join(", "))
        }
    );
    let scenarios: Vec<&String> = {
        let mut v: Vec<&String> = groups.keys().map(|k| &k.0).collect();
        v.dedup();
        v
    };
    for sc in scenarios {
        let rows: Vec<(&(String, String, String), &Group)> =
            groups.iter().filter(|(k, _)| &k.0 == sc).collect();
        // The metrics this scenario has at all.
        let metrics: Vec<(&str, &str)> = SUMMARY
            .iter()
            .copied()
            .filter(|(m, _)| {
                rows.iter()
                    .any(|(_, g)| g.values.get(m).is_some_and(|v| !v.is_empty()))
            })
            .collect();
        let _ = writeln!(s, "## {sc}\n");
        let head: Vec<String> = metrics
            .iter()
            .map(|(m, u)| {
                if u.is_empty() {
                    m.to_string()
                } else {
                    format!("{m} ({u})")
                }
            })
            .collect();
        let _ = writeln!(
            s,
            "| controller | estimator | runs | lost | {} |",
            head.join(" | ")
        );
        let _ = writeln!(s, "|---|---|---:|---:|{}", "---:|".repeat(metrics.len()));
        for ((_, c, e), g) in &rows {
            let cells: Vec<String> = metrics
                .iter()
                .map(|(m, _)| spread(&mut g.values.get(m).cloned().unwrap_or_default()))
                .collect();
            let _ = writeln!(
                s,
                "| {c} | {e} | {} | {} | {} |",
                g.runs,
                g.lost,
                cells.join(" | ")
            );
        }
        // The same over each component alone.
        for (axis, pick) in [("controller", 1usize), ("estimator", 2)] {
            let mut by: BTreeMap<&str, Group> = BTreeMap::new();
            for (k, g) in &rows {
                let name = if pick == 1 { k.1.as_str() } else { k.2.as_str() };
                let e = by.entry(name).or_default();
                e.runs += g.runs;
                e.lost += g.lost;
                for (m, v) in &g.values {
                    e.values.entry(m).or_default().extend(v);
                }
            }
            if by.len() < 2 {
                continue;
            }
            let _ = writeln!(s, "\nBy {axis}, over the rest:\n");
            let _ = writeln!(s, "| {axis} | runs | lost | {} |", head.join(" | "));
            let _ = writeln!(s, "|---|---:|---:|{}", "---:|".repeat(metrics.len()));
            for (name, g) in by {
                let cells: Vec<String> = metrics
                    .iter()
                    .map(|(m, _)| spread(&mut g.values.get(m).cloned().unwrap_or_default()))
                    .collect();
                let _ = writeln!(s, "| {name} | {} | {} | {} |", g.runs, g.lost, cells.join(" | "));
            }
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_between_ranks_as_numpy_does() {
        // numpy.percentile([1, 2, 3, 4], [10, 50, 90]) = [1.3, 2.5, 3.7].
        let v = [1.0, 2.0, 3.0, 4.0];
        for (p, want) in [(0.1, 1.3), (0.5, 2.5), (0.9, 3.7), (0.0, 1.0), (1.0, 4.0)] {
            assert!((quantile(&v, p).unwrap() - want).abs() < 1e-12, "p = {p}");
        }
        assert_eq!(quantile(&[7.0], 0.9), Some(7.0));
        assert_eq!(quantile(&[], 0.5), None);
        assert_eq!(sig(0.012345), "0.01235");
        assert_eq!(sig(1234.4), "1234");
        assert_eq!(sig(12.0), "12.00");
    }
}

//! A results folder: the flights of one command written as they land (CSV, metrics, MCAP, figures,
//! handovers, the lockstep summary), an aborted one under `.incomplete` names beside an earlier
//! complete result that it never touches, and the metrics table of all of them.

use std::path::{Path, PathBuf};

use controller::{ControllerGains, ControllerKind};
use scenario::Scenario;
use sim::EstimatorKind;
use sim::report::RunMetrics;

use crate::{Context, Result, bail, figures as plots, fly as run, live, lockstep, mcap_out, write_atomic};

/// `<name>_overlay_<tag>.png` of `runs`, and for the spiral also the 2D trajectory overlay.
pub fn overlay_figures(
    out: &Path,
    name: &str,
    tag: &str,
    title: &str,
    runs: &[(&str, &[sim::Sample])],
) -> Result<Vec<PathBuf>> {
    let f = out.join(format!("{name}_overlay_{tag}.png"));
    plots::overlay(&f, &format!("{name}: {title}"), runs)?;
    let mut files = vec![f];
    if name == "spiral" {
        let f = out.join(format!("spiral_overlay_{tag}_trajectory.png"));
        plots::trajectory_overlay(&f, &format!("spiral: 2D trajectory, {title}"), runs)?;
        files.push(f);
    }
    Ok(files)
}

/// Who flies: the gains, their label (metrics, output names), and an optional tag for output names.
#[derive(Clone, Copy)]
pub struct Who<'a> {
    /// The controller and its gains.
    pub gains: &'a ControllerGains,
    /// Their label (metrics, output names).
    pub label: &'a str,
    /// A tag for output names instead of the label (`step_pida-tuned.csv`).
    pub tag: Option<&'a str>,
}

impl<'a> Who<'a> {
    /// `gains` under `label`, untagged.
    pub fn new(gains: &'a ControllerGains, label: &'a str) -> Self {
        Self {
            gains,
            label,
            tag: None,
        }
    }
}

/// The samples of the flights a caller asked [`fly_many`] to keep, by scenario name.
pub type Kept = std::collections::HashMap<String, Vec<sim::Sample>>;

/// Loads every scenario first (so a bad file fails before anything is written), then flies each,
/// writing its results as it lands; returns the metrics, and the samples of the scenarios in `keep`.
pub fn fly_many(
    names: &[String],
    who: Who<'_>,
    seed: Option<u64>,
    out: &Path,
    estimator: EstimatorKind,
    lockstep: &lockstep::LockstepArgs,
    keep: &[String],
) -> Result<(Vec<RunMetrics>, Kept)> {
    let Who { gains, label, tag } = who;
    let scenarios = names
        .iter()
        .map(|n| Scenario::load(n))
        .collect::<Result<Vec<_>, _>>()?;
    if lockstep.record.is_some() && (scenarios.len() != 1 || lockstep.transport != lockstep::Transport::Zenoh)
    {
        bail!("--record records one scenario flown over zenoh");
    }
    if lockstep.output.mcap.is_some() && scenarios.len() != 1 {
        bail!("--mcap writes one scenario's flight");
    }
    let files = lockstep.output.files();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    lockstep.output.view.start(
        false,
        lockstep::secs("--startup-timeout", lockstep.startup_timeout)?,
    )?;
    let (mut all, mut kept) = (Vec::new(), Kept::new());
    for scenario in &scenarios {
        let seed = seed.unwrap_or(scenario.seed);
        // Runs with an estimator are named after it too (step_gf.csv next to step.csv), and so are
        // runs of another controller than PIDA (spiral_se3.csv, after its gains' label) and tagged
        // runs (step_pida-tuned.csv), so that a comparison in one folder overwrites nothing.
        let base = match tag {
            Some(t) => format!("{}_{t}", scenario.name),
            None if gains.kind() == ControllerKind::Pida => scenario.name.clone(),
            None => format!("{}_{label}", scenario.name),
        };
        let (stem, variant) = match estimator {
            EstimatorKind::None => (base, label.to_owned()),
            e => (format!("{base}_{}", e.name()), format!("{label}+{}", e.name())),
        };
        let flight = run::fly(scenario, gains, &variant, seed, estimator, lockstep)?;
        let (csv_name, other) = files.csv_names(&stem);
        let csv = out.join(csv_name);
        let partial = out.join(files.csv_names(&format!("{stem}.incomplete")).0);
        let why = out.join(format!("{stem}.incomplete.txt"));
        if let sim::Outcome::Aborted(e) = &flight.end {
            // Keep what was recorded, under a name no one mistakes for a finished run. The rule for
            // an earlier complete result of the same name: it stays, whole (CSV, figures, metrics),
            // beside the incomplete one; a failure never destroys a good result.
            run::write_csv(&partial, &flight.samples, files)?;
            write_atomic(
                &why,
                format!(
                    "incomplete: {} of {} samples\n{e}\n",
                    flight.samples.len(),
                    scenario.steps() + 1
                ),
            )?;
            let kept = if csv.exists() {
                format!("; the earlier complete {} is untouched", csv.display())
            } else {
                String::new()
            };
            bail!(
                "{}: {e}; the {} samples recorded are in {} (marked incomplete){kept}",
                scenario.name,
                flight.samples.len(),
                partial.display()
            );
        }
        let _ = std::fs::remove_file(&partial);
        let _ = std::fs::remove_file(&why);
        run::write_csv(&csv, &flight.samples, files)?;
        let _ = std::fs::remove_file(out.join(other));
        let mcap = match &lockstep.output.mcap {
            Some(p) => Some(p.clone()),
            None => files.mcap_per_flight.then(|| out.join(format!("{stem}.mcap"))),
        };
        if let Some(path) = &mcap {
            let mut setup = std::collections::BTreeMap::new();
            setup.insert("scenario".to_owned(), scenario.name.clone());
            setup.insert("seed".to_owned(), seed.to_string());
            setup.insert("controller".to_owned(), variant.clone());
            setup.insert("estimator".to_owned(), estimator.name().to_owned());
            setup.insert("period_s".to_owned(), scenario.period.to_string());
            setup.insert("csv".to_owned(), csv.display().to_string());
            setup.insert("every".to_owned(), files.every.to_string());
            if let Some(r) = &flight.lockstep {
                setup.insert("fmu_guid".to_owned(), r.guid.clone());
                setup.insert("run".to_owned(), r.run.clone());
            }
            mcap_out::write(
                path,
                &flight.samples,
                scenario.period,
                (files.every, files.mcap_per_flight),
                &setup,
            )?;
        }
        let figures = plots::flight_figures(out, &stem, &stem, &flight.samples)?;
        let json = out.join(format!("{stem}_metrics.json"));
        write_atomic(&json, serde_json::to_string_pretty(&flight.metrics)?)?;
        if let Some(r) = &flight.lockstep {
            // The CSV's companion: which steps came from a replacement, and whether with the dead
            // peer's memory ("handed over without state at step k" otherwise).
            let handovers = out.join(format!("{stem}_handovers.txt"));
            if r.handovers.is_empty() {
                let _ = std::fs::remove_file(&handovers);
            } else {
                let mut text = String::new();
                for h in &r.handovers {
                    eprintln!("bridge: {}", h.line());
                    if !h.with_state {
                        text.push_str(&format!("handed over without state at step {}: ", h.k));
                    }
                    text.push_str(&h.line());
                    text.push('\n');
                }
                write_atomic(&handovers, text)?;
            }
            let summary = LockstepSummary::from(r);
            write_atomic(
                &out.join(format!("{stem}_lockstep.json")),
                serde_json::to_string_pretty(&summary)?,
            )?;
        }
        let via = match &flight.lockstep {
            Some(r) => format!(
                " (zenoh lockstep, run {}, {:.2} s wall, {} refused)",
                r.run,
                r.wall.as_secs_f64(),
                r.rejected.total()
            ),
            None => " (in-process)".to_owned(),
        };
        match &flight.end {
            sim::Outcome::Completed => println!(
                "{}: {} steps, seed {seed}{via}: {}",
                scenario.name,
                scenario.steps(),
                csv.display()
            ),
            sim::Outcome::Stopped { t, reason } => {
                println!(
                    "{}: stopped at t = {t} s ({reason}){via}; the record up to there is kept: {}",
                    scenario.name,
                    csv.display()
                )
            }
            sim::Outcome::Aborted(_) => {}
        }
        println!("  figures: {}", figures.join(", "));
        all.push(flight.metrics);
        if keep.contains(&scenario.name) {
            kept.insert(scenario.name.clone(), flight.samples);
        }
    }
    Ok((all, kept))
}

/// `pida fly` and `pida bridge`: the flights, then the metrics table of all of them.
pub fn fly_and_report(
    names: &[String],
    who: Who<'_>,
    seed: Option<u64>,
    out: &Path,
    estimator: EstimatorKind,
    lockstep: &lockstep::LockstepArgs,
) -> Result<()> {
    let (metrics, _) = fly_many(names, who, seed, out, estimator, lockstep, &[])?;
    write_metrics(out, &metrics)?;
    live::report();
    println!("results written to {}", out.display());
    Ok(())
}

/// Prints the metrics table of `metrics` and writes it as metrics.md and metrics.json in `out`.
pub fn write_metrics(out: &Path, metrics: &[RunMetrics]) -> Result<()> {
    let refs: Vec<&RunMetrics> = metrics.iter().collect();
    let table = run::metrics_table(&refs);
    println!("{table}");
    write_atomic(&out.join("metrics.md"), &table)?;
    write_atomic(&out.join("metrics.json"), serde_json::to_string_pretty(metrics)?)?;
    Ok(())
}

/// What `pida bridge` writes next to the CSV: the lockstep run's report.
#[derive(serde::Serialize, serde::Deserialize)]
pub struct LockstepSummary {
    /// Run id.
    pub run: String,
    /// Samples recorded.
    pub samples: u64,
    /// Wall time of the stepping, s.
    pub wall_s: f64,
    /// Refusals by reason.
    pub rejected: bridge::Rejected,
    /// The peers: role and name.
    pub peers: Vec<(String, String)>,
    /// The FMU's GUID.
    pub fmu_guid: String,
    /// The FMI version of the FMU the coordinator hosted (2 or 3; 0 in summaries written before
    /// it was reported).
    #[serde(default)]
    pub fmi_version: u32,
    /// Peers replaced mid-run (step, time, old and new peer, with or without state, inputs
    /// replayed, pause).
    #[serde(default)]
    pub handovers: Vec<bridge::handover::HandoverRecord>,
}

impl From<&bridge::Report> for LockstepSummary {
    fn from(r: &bridge::Report) -> Self {
        Self {
            run: r.run.clone(),
            samples: r.samples,
            wall_s: r.wall.as_secs_f64(),
            rejected: r.rejected,
            peers: r.peers.iter().map(|(a, b)| (a.to_string(), b.clone())).collect(),
            fmu_guid: r.guid.clone(),
            fmi_version: r.fmi_version,
            handovers: r.handovers.clone(),
        }
    }
}

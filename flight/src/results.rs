//! A results folder: the flights of one command written as they land (CSV, metrics, MCAP, figures,
//! handovers, the lockstep summary), an aborted one under `.incomplete` names beside an earlier
//! complete result that it never touches, and the metrics table of all of them.

use std::path::{Path, PathBuf};

use controller::{ControllerGains, ControllerKind};
use scenario::Scenario;
use sim::EstimatorKind;
use sim::report::RunMetrics;

use crate::fly::{FlightSpec, Sinks};
use crate::live::Live;
use crate::{
    Context, Flight, Result, bail, figures as plots, fly as run, live, lockstep, mcap_out, write_atomic,
};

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

/// The most samples a flight's figures are drawn from (a flight that a caller does not keep whole):
/// every step of a 16 s flight at 1 kHz, a uniform decimation of a longer one (every 2nd, 4th, …
/// step), 9.5 MB whatever the length.
pub const FIGURE_SAMPLES: usize = 1 << 14;

/// What one flight writes while it flies; the first error stops the writing and is reported when
/// it lands.
struct Recorder {
    csv: Option<run::CsvOut>,
    mcap: Option<mcap_out::McapOut>,
    error: Option<crate::Error>,
}

impl Recorder {
    fn push(&mut self, s: &sim::Sample) {
        if self.error.is_some() {
            return;
        }
        let mut result = self.csv.as_mut().map_or(Ok(()), |c| c.push(s));
        if result.is_ok()
            && let Some(m) = self.mcap.as_mut()
        {
            result = m.push(&mcap_out::Frame::of(s));
        }
        if let Err(e) = result {
            self.error = Some(e);
        }
    }
}

/// The samples of the flights a caller asked [`ResultsFolder::fly`] to keep, by scenario name.
pub type Kept = std::collections::HashMap<String, Vec<sim::Sample>>;

/// A results folder: it owns the output names (`<scenario>[_<label>|_<tag>][_<estimator>]`), the
/// files of each flight, their `.incomplete` variants and the metrics table.
pub struct ResultsFolder<'a> {
    out: PathBuf,
    lockstep: &'a lockstep::LockstepArgs,
    sinks: Sinks<'a>,
    airframe: Option<scenario::Airframe>,
}

/// One flight's names in the folder: the file stem and the label its metrics carry.
struct Names {
    stem: String,
    variant: String,
}

impl<'a> ResultsFolder<'a> {
    /// The folder `out` for flights over `lockstep`, each offered to `live`. It is created (if
    /// missing) by the first flight, once its scenarios are known good: a refused input writes
    /// nothing.
    pub fn create(out: &Path, lockstep: &'a lockstep::LockstepArgs, live: Option<&'a Live>) -> Result<Self> {
        Ok(Self {
            out: out.to_path_buf(),
            lockstep,
            sinks: Sinks {
                live,
                pace: lockstep.output.pace,
            },
            airframe: None,
        })
    }

    /// Where it is.
    pub fn path(&self) -> &Path {
        &self.out
    }

    /// Its flights on `airframe` (a name from `airframes/` or a file) instead of each scenario's
    /// own: the airframe's values replace the plant's, and the outputs are named
    /// `<scenario>-<airframe>`.
    pub fn on_airframe(mut self, airframe: Option<&str>) -> Result<Self> {
        self.airframe = airframe.map(scenario::Airframe::load).transpose()?;
        Ok(self)
    }

    /// The transport and output options its flights fly with.
    pub fn lockstep(&self) -> &'a lockstep::LockstepArgs {
        self.lockstep
    }

    /// What watches its flights.
    pub fn sinks(&self) -> Sinks<'a> {
        self.sinks
    }

    /// Loads every scenario first (so a bad file fails before anything is written), then flies
    /// each, writing its results as it lands; returns the metrics, and the samples of the scenarios
    /// in `keep`.
    pub fn fly(
        &self,
        names: &[String],
        who: Who<'_>,
        seed: Option<u64>,
        estimator: EstimatorKind,
        keep: &[String],
    ) -> Result<(Vec<RunMetrics>, Kept)> {
        let lockstep = self.lockstep;
        let mut scenarios = names
            .iter()
            .map(|n| Scenario::load(n))
            .collect::<Result<Vec<_>, _>>()?;
        if let Some(a) = &self.airframe {
            scenarios = scenarios
                .into_iter()
                .map(|sc| {
                    let name = format!("{}-{}", sc.name, a.name);
                    let mut sc = sc.with_airframe(a, "--airframe")?;
                    sc.name = name;
                    Ok(sc)
                })
                .collect::<Result<Vec<_>>>()?;
        }
        if lockstep.record.is_some()
            && (scenarios.len() != 1 || lockstep.transport != lockstep::Transport::Zenoh)
        {
            bail!("--record records one scenario flown over zenoh");
        }
        if lockstep.output.mcap.is_some() && scenarios.len() != 1 {
            bail!("--mcap writes one scenario's flight");
        }
        std::fs::create_dir_all(&self.out).with_context(|| format!("creating {}", self.out.display()))?;
        let (mut all, mut kept) = (Vec::new(), Kept::new());
        for scenario in &scenarios {
            let seed = seed.unwrap_or(scenario.seed);
            let n = Self::names(scenario, who, estimator);
            let spec = FlightSpec {
                scenario,
                gains: who.gains,
                label: &n.variant,
                seed,
                estimator,
                lockstep,
            };
            let flight = self.fly_one(&spec, &n.stem, keep.contains(&scenario.name))?;
            all.push(flight.metrics);
            if keep.contains(&scenario.name) {
                kept.insert(scenario.name.clone(), flight.samples);
            }
        }
        Ok((all, kept))
    }

    /// Runs with an estimator are named after it too (step_gf.csv next to step.csv), and so are runs
    /// of another controller than PIDA (spiral_se3.csv, after its gains' label) and tagged runs
    /// (step_pida-tuned.csv), so that a comparison in one folder overwrites nothing.
    fn names(scenario: &Scenario, who: Who<'_>, estimator: EstimatorKind) -> Names {
        let (stem, variant) = names(scenario, who, estimator);
        Names { stem, variant }
    }

    /// Flies one flight, its CSV and MCAP written while it flies (under temporary names), its
    /// figures drawn from at most [`FIGURE_SAMPLES`] of its samples unless `keep_all`: what the
    /// process holds does not grow with the steps. Then its files ([`ResultsFolder::write`]).
    fn fly_one(&self, spec: &FlightSpec<'_>, stem: &str, keep_all: bool) -> Result<Flight> {
        let files = self.lockstep.output.files();
        let csv = self.out.join(files.csv_names(stem).0);
        let mut recorder = Recorder {
            csv: Some(run::CsvOut::create(&csv, files)?),
            mcap: self.mcap_out(spec, stem)?,
            error: None,
        };
        let keep = if keep_all {
            run::Keep::All
        } else {
            run::Keep::AtMost(FIGURE_SAMPLES)
        };
        // A failure before the first step drops the recorder, and its temporary files with it.
        let flight = run::fly_into(spec, self.sinks, keep, &mut |s| recorder.push(s))?;
        self.write(spec, stem, &flight, recorder)?;
        Ok(flight)
    }

    /// Completes one flight's files: an aborted one's record as `.incomplete` (and an error), a
    /// finished one's CSV, MCAP, figures, metrics and, over zenoh, its handovers and lockstep report.
    fn write(&self, spec: &FlightSpec<'_>, stem: &str, flight: &Flight, recorder: Recorder) -> Result<()> {
        let (out, scenario, files) = (&self.out, spec.scenario, self.lockstep.output.files());
        let (csv_name, other) = files.csv_names(stem);
        let csv = out.join(csv_name);
        let partial = out.join(files.csv_names(&format!("{stem}.incomplete")).0);
        let why = out.join(format!("{stem}.incomplete.txt"));
        let Recorder {
            csv: csv_out,
            mcap,
            error,
        } = recorder;
        if let Some(e) = error {
            // The disk refused a row (full, gone): nothing of this flight is kept, nothing earlier
            // is touched (the temporary files go with the writers).
            return Err(crate::Error::Context {
                context: format!("{}: its files could not be written", scenario.name),
                source: Box::new(e),
            });
        }
        let csv_out = csv_out.ok_or_else(|| crate::msg!("{}: no CSV writer", scenario.name))?;
        if let sim::Outcome::Aborted(e) = &flight.end {
            // Keep what was recorded, under a name no one mistakes for a finished run. The rule for
            // an earlier complete result of the same name: it stays, whole (CSV, figures, metrics),
            // beside the incomplete one; a failure never destroys a good result. (The MCAP of an
            // aborted flight is not kept: its temporary file goes.)
            drop(mcap);
            csv_out.finish(&partial)?;
            write_atomic(
                &why,
                format!(
                    "incomplete: {} of {} samples\n{e}\n",
                    flight.steps,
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
                flight.steps,
                partial.display()
            );
        }
        let _ = std::fs::remove_file(&partial);
        let _ = std::fs::remove_file(&why);
        csv_out.finish(&csv)?;
        let _ = std::fs::remove_file(out.join(other));
        if let Some(m) = mcap {
            self.finish_mcap(spec, m, &csv, flight)?;
        }
        let figures = plots::flight_figures(out, stem, stem, &flight.samples)?;
        let json = out.join(format!("{stem}_metrics.json"));
        write_atomic(&json, serde_json::to_string_pretty(&flight.metrics)?)?;
        if let Some(r) = &flight.lockstep {
            self.write_lockstep(stem, r)?;
        }
        say_flown(spec, &csv, flight);
        println!("  figures: {}", figures.join(", "));
        Ok(())
    }

    /// The flight's MCAP file (`--mcap FILE`, or `<stem>.mcap` for `pida paper`), started before it
    /// flies.
    fn mcap_out(&self, spec: &FlightSpec<'_>, stem: &str) -> Result<Option<mcap_out::McapOut>> {
        let files = self.lockstep.output.files();
        let path = match &self.lockstep.output.mcap {
            Some(p) => p.clone(),
            None if files.mcap_per_flight => self.out.join(format!("{stem}.mcap")),
            None => return Ok(None),
        };
        let shape = mcap_out::Shape {
            period: Some(spec.scenario.period),
            every: files.every,
            measurements: true,
            compact: files.mcap_per_flight,
        };
        let out = mcap_out::McapOut::undescribed(&path, shape)
            .with_context(|| format!("writing MCAP {}", path.display()))?;
        Ok(Some(out))
    }

    /// Describes the flown MCAP (the setup as metadata) and gives it its name.
    fn finish_mcap(
        &self,
        spec: &FlightSpec<'_>,
        mut mcap: mcap_out::McapOut,
        csv: &Path,
        flight: &Flight,
    ) -> Result<()> {
        let (scenario, files) = (spec.scenario, self.lockstep.output.files());
        let mut setup = std::collections::BTreeMap::new();
        setup.insert("scenario".to_owned(), scenario.name.clone());
        setup.insert("seed".to_owned(), spec.seed.to_string());
        setup.insert("controller".to_owned(), spec.label.to_owned());
        setup.insert("estimator".to_owned(), spec.estimator.name().to_owned());
        setup.insert("period_s".to_owned(), scenario.period.to_string());
        setup.insert("csv".to_owned(), csv.display().to_string());
        setup.insert("every".to_owned(), files.every.to_string());
        if let Some(r) = &flight.lockstep {
            setup.insert("fmu_guid".to_owned(), r.guid.clone());
            setup.insert("run".to_owned(), r.run.clone());
        }
        mcap.describe(&setup)?;
        mcap.finish()
    }

    /// The CSV's companions over zenoh: which steps came from a replacement, and whether with the
    /// dead peer's memory ("handed over without state at step k" otherwise); the run's report.
    fn write_lockstep(&self, stem: &str, r: &bridge::Report) -> Result<()> {
        let handovers = self.out.join(format!("{stem}_handovers.txt"));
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
        write_atomic(
            &self.out.join(format!("{stem}_lockstep.json")),
            serde_json::to_string_pretty(&LockstepSummary::from(r))?,
        )
    }

    /// Prints the metrics table of `metrics` and writes it as metrics.md and metrics.json.
    pub fn write_metrics(&self, metrics: &[RunMetrics]) -> Result<()> {
        std::fs::create_dir_all(&self.out).with_context(|| format!("creating {}", self.out.display()))?;
        let refs: Vec<&RunMetrics> = metrics.iter().collect();
        let table = run::metrics_table(&refs);
        println!("{table}");
        write_atomic(&self.out.join("metrics.md"), &table)?;
        write_atomic(
            &self.out.join("metrics.json"),
            serde_json::to_string_pretty(metrics)?,
        )?;
        Ok(())
    }
}

/// The line a finished flight prints.
fn say_flown(spec: &FlightSpec<'_>, csv: &Path, flight: &Flight) {
    let (scenario, seed) = (spec.scenario, spec.seed);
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
        sim::Outcome::Stopped { t, reason } => println!(
            "{}: stopped at t = {t} s ({reason}){via}; the record up to there is kept: {}",
            scenario.name,
            csv.display()
        ),
        sim::Outcome::Aborted(_) => {}
    }
}

/// `pida fly` and `pida bridge`: the live view if asked, the flights, then the metrics table of all
/// of them.
pub fn fly_and_report(
    names: &[String],
    who: Who<'_>,
    seed: Option<u64>,
    out: &Path,
    estimator: EstimatorKind,
    lockstep: &lockstep::LockstepArgs,
    airframe: Option<&str>,
) -> Result<()> {
    let wait = lockstep::secs("--startup-timeout", lockstep.startup_timeout)?;
    let live = lockstep.output.view.start(false, wait, &lockstep.cancel)?;
    let folder = ResultsFolder::create(out, lockstep, live.as_ref())?.on_airframe(airframe)?;
    let (metrics, _) = folder.fly(names, who, seed, estimator, &[])?;
    folder.write_metrics(&metrics)?;
    live::report(live.as_ref());
    println!("results written to {}", out.display());
    Ok(())
}

/// A flight's names in a results folder: the file stem (`<scenario>[_<label>|_<tag>][_<estimator>]`)
/// and the label its metrics carry (`cascade+ekf`).
pub fn names(scenario: &Scenario, who: Who<'_>, estimator: EstimatorKind) -> (String, String) {
    let Who { gains, label, tag } = who;
    let base = match tag {
        Some(t) => format!("{}_{t}", scenario.name),
        None if gains.kind() == ControllerKind::Pida => scenario.name.clone(),
        None => format!("{}_{label}", scenario.name),
    };
    match estimator {
        EstimatorKind::None => (base, label.to_owned()),
        e => (format!("{base}_{}", e.name()), format!("{label}+{}", e.name())),
    }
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

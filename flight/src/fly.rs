//! One recorded flight: run the episode, write the CSV, compute the metrics.

use std::fmt::Write as _;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use crate::{Context, Result};
use controller::ControllerGains;
use plant::STATE_NAMES;
use scenario::Scenario;
use sim::report::RunMetrics;
use sim::{Episode, EstimatorKind, Outcome, Sample};

use crate::lockstep::{LockstepArgs, Transport};

/// A finished flight.
pub struct Flight {
    /// The samples it kept ([`Keep`]): every one, steps 0..=N (fewer when stopped or aborted), or
    /// a uniform decimation of them.
    pub samples: Vec<Sample>,
    /// How many samples it flew (handed to the caller's sink), kept or not.
    pub steps: u64,
    /// Metrics.
    pub metrics: RunMetrics,
    /// How it ended.
    pub end: Outcome,
    /// The lockstep run's report (zenoh transport only).
    pub lockstep: Option<bridge::Report>,
}

/// A flight described as a value: what flies, with what, and how its components talk.
#[derive(Clone, Copy)]
pub struct FlightSpec<'a> {
    /// The scenario.
    pub scenario: &'a Scenario,
    /// The controller and its gains.
    pub gains: &'a ControllerGains,
    /// The label its metrics carry (`paper`, `se3+gf`).
    pub label: &'a str,
    /// The seed of every random draw.
    pub seed: u64,
    /// The estimator between the sensors and the controller.
    pub estimator: EstimatorKind,
    /// Transport (in process or a zenoh lockstep), encoding, FMU, zenoh, recording, cancel flag.
    pub lockstep: &'a LockstepArgs,
}

/// What watches a flight while it flies, besides its results: neither changes a bit of it.
#[derive(Clone, Copy, Default)]
pub struct Sinks<'a> {
    /// The live view its steps are offered to.
    pub live: Option<&'a crate::live::Live>,
    /// At most this many times real time (0: as fast as it goes).
    pub pace: f64,
}

/// What a flight keeps of its samples in memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// Every sample: for a caller that reads them whole (the Python package's arrays, the paper's
    /// figures).
    All,
    /// At most this many (at least 2): every step while they fit, then every 2nd, 4th, … step,
    /// halved in place whenever the buffer fills. What figures need (a plot is a few thousand
    /// pixels wide), in memory bounded whatever the run's length.
    AtMost(usize),
}

/// The samples of [`Keep`], kept as they come.
struct Kept {
    keep: Keep,
    /// Every `stride`-th step is kept.
    stride: u64,
    samples: Vec<Sample>,
}

impl Kept {
    fn new(keep: Keep, steps: u64) -> Self {
        let cap = match keep {
            Keep::All => steps as usize + 1,
            Keep::AtMost(n) => n.max(2).min(steps as usize + 1),
        };
        Self {
            keep,
            stride: 1,
            samples: Vec::with_capacity(cap),
        }
    }

    fn push(&mut self, s: &Sample) {
        if !s.k.is_multiple_of(self.stride) {
            return;
        }
        self.samples.push(*s);
        if let Keep::AtMost(n) = self.keep
            && self.samples.len() > n.max(2)
        {
            let wider = self.stride * 2;
            self.samples.retain(|s| s.k.is_multiple_of(wider));
            self.stride = wider;
        }
    }
}

/// Flies `spec`, keeping every sample, its steps offered to `sinks` as they come. The lockstep
/// options' cancel flag stops it at its next step (an aborted flight that keeps what it flew, or,
/// before step 0, [`crate::Error::Interrupted`]).
pub fn fly(spec: &FlightSpec<'_>, sinks: Sinks<'_>) -> Result<Flight> {
    fly_into(spec, sinks, Keep::All, &mut |_| {})
}

/// Flies `spec` as [`fly`] does, handing every sample to `each` as it comes (a CSV or MCAP
/// written while flying) and keeping only what `keep` says: the metrics are accumulated as it
/// flies ([`sim::report::Running`]), so with [`Keep::AtMost`] its memory does not grow with the
/// steps.
pub fn fly_into(
    spec: &FlightSpec<'_>,
    sinks: Sinks<'_>,
    keep: Keep,
    each: &mut dyn FnMut(&Sample),
) -> Result<Flight> {
    let FlightSpec {
        scenario,
        gains,
        label,
        seed,
        estimator,
        lockstep,
    } = *spec;
    let mut kept = Kept::new(keep, scenario.steps());
    let mut running = sim::report::Running::new(scenario);
    let (live, mut pacer) = (sinks.live, crate::live::Pacer::new(sinks.pace));
    let period = scenario.period;
    // What every step does: accumulated, handed on, kept or not, offered to the live view, paced.
    let mut keep = |s: &Sample| {
        running.push(s);
        each(s);
        kept.push(s);
        if let Some(l) = live {
            let f = crate::mcap_out::Frame::of(s);
            l.offer(f, f.ns(period));
        }
        pacer.wait(s.t);
    };
    let (end, us, report) = match lockstep.transport {
        Transport::Zenoh if !lockstep.schedule.is_sequential() && !scenario.swap.is_empty() => {
            return Err(crate::Error::msg(format!(
                "--schedule {}: scenario {} plans controller swaps, which the zenoh lockstep makes by handing the controller over, and a handover does not carry the Jacobi hold; fly it with --transport in-process",
                lockstep.schedule.name(),
                scenario.name
            )));
        }
        Transport::InProcess
            if lockstep.controller_fmu.is_some()
                || lockstep.estimator_fmu.is_some()
                || lockstep.schedule != sim::Schedule::Sequential =>
        {
            let fmus = lockstep.component_fmus()?;
            let e = crate::fmu_component::AnyEstimator::new(scenario, seed, estimator, &fmus)?;
            let c = crate::fmu_component::AnyController::new(scenario, gains, estimator, &fmus, true)?;
            let mut episode =
                Episode::with_components(scenario, seed, e, c)?.with_schedule(lockstep.schedule);
            let end = in_process_end(
                episode.run_unless(&lockstep.cancel, &mut keep),
                &running,
                scenario,
            )?;
            (end, episode_estimator_us(&episode), None)
        }
        Transport::InProcess => {
            let mut episode = Episode::flying(scenario, gains, seed, estimator)?;
            let stop = lockstep.cancel.clone();
            let end = match episode.run_unless(&stop, &mut keep) {
                Some(outcome) => outcome,
                // Before step 0 nothing ran: an error that touches nothing, as for any other failure
                // before the first step.
                None if running.samples() == 0 => {
                    return Err(crate::Error::Interrupted(format!(
                        "before {} started",
                        scenario.name
                    )));
                }
                None => Outcome::Aborted(format!(
                    "interrupted (Ctrl-C) at step {} (t = {} s)",
                    running.samples(),
                    running.samples() as f64 * scenario.period
                )),
            };
            (end, Some(episode.estimator_seconds_per_update() * 1e6), None)
        }
        Transport::Zenoh => {
            let r = crate::lockstep::fly_zenoh(scenario, gains, seed, estimator, lockstep, &mut keep);
            match r {
                Ok((r, us)) => (r.outcome.clone(), us, Some(r)),
                // A run that failed before its first step (no peers, a bad zenoh configuration, no FMU)
                // is an error, not an aborted flight: there is nothing to keep, and nothing may be
                // touched.
                Err(e) if running.samples() == 0 => return Err(e),
                Err(e) => (Outcome::Aborted(format!("{e:#}")), None, None),
            }
        }
    };
    let mut metrics = running.metrics(label, seed);
    metrics.estimator_us_per_update = us;
    Ok(Flight {
        samples: kept.samples,
        steps: running.samples(),
        metrics,
        end,
        lockstep: report,
    })
}

/// How an in-process flight ended: its outcome, or (stopped by the cancel flag) an aborted flight
/// that keeps what it flew, or before step 0 [`crate::Error::Interrupted`].
fn in_process_end(
    end: Option<Outcome>,
    running: &sim::report::Running,
    scenario: &Scenario,
) -> Result<Outcome> {
    match end {
        Some(outcome) => Ok(outcome),
        None if running.samples() == 0 => Err(crate::Error::Interrupted(format!(
            "before {} started",
            scenario.name
        ))),
        None => Ok(Outcome::Aborted(format!(
            "interrupted (Ctrl-C) at step {} (t = {} s)",
            running.samples(),
            running.samples() as f64 * scenario.period
        ))),
    }
}

/// The mean estimator update of an episode with an FMU slot, µs (ours only).
fn episode_estimator_us(
    e: &Episode<crate::fmu_component::AnyEstimator, crate::fmu_component::AnyController>,
) -> Option<f64> {
    e.estimator().seconds_per_update().map(|s| s * 1e6)
}

fn header() -> Vec<String> {
    let mut h: Vec<String> = [
        "t [s]",
        "ref phi [rad]",
        "ref theta [rad]",
        "ref psi [rad]",
        "ref altitude [m]",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    h.push("ref x [m]".into());
    h.push("ref y [m]".into());
    h.extend(STATE_NAMES.iter().map(|s| format!("true {s}")));
    h.push("true altitude [m]".into());
    for s in [
        "meas phi [rad]",
        "meas theta [rad]",
        "meas psi [rad]",
        "meas p [rad/s]",
        "meas q [rad/s]",
        "meas r [rad/s]",
        "meas altitude [m]",
        "meas x [m]",
        "meas y [m]",
        "meas z [m]",
    ] {
        h.push(s.into());
    }
    h.extend(STATE_NAMES.iter().map(|s| format!("est {s}")));
    for s in [
        "u_phi [N*m]",
        "u_theta [N*m]",
        "u_psi [N*m]",
        "u_T [N]",
        "F1 [N]",
        "F2 [N]",
        "F3 [N]",
        "F4 [N]",
        "mixer saturated [0/1]",
        "roll disturbance [rad/s^2]",
        "est mass [kg]",
        "est roll bias [rad/s^2]",
    ] {
        h.push(s.into());
    }
    h.extend(STATE_NAMES.iter().map(|s| format!("sigma {s}")));
    h.push("estimator diverged [0/1]".into());
    h
}

/// Writes the CSV of `samples` to `path`, through a temporary file renamed into place when complete
/// (a failure never leaves half a CSV, nor destroys an earlier complete one).
/// Every `files.every`-th step is kept; `files.gzip` compresses it (the caller names it `.csv.gz`).
pub fn write_csv(path: &Path, samples: &[Sample], files: crate::output::Files) -> Result<()> {
    let mut out = CsvOut::create(path, files)?;
    for s in samples {
        out.push(s)?;
    }
    out.finish(path)
}

/// The CSV's writer, plain or gzip-compressed (boxed: one allocation per flight keeps the
/// writer's hundreds of bytes out of [`CsvOut`]).
enum CsvSink {
    Plain(Box<csv::Writer<BufWriter<File>>>),
    Gzip(Box<csv::Writer<flate2::write::GzEncoder<BufWriter<File>>>>),
}

/// A flight's CSV written row by row while it flies, under a temporary name beside its final one,
/// renamed by [`CsvOut::finish`] (to the complete name, or to the `.incomplete` one for an aborted
/// flight); dropped unfinished, the temporary file goes. Every sample is one row: missing values
/// (a dropped sensor, no position reference, no controller) are empty fields; numbers are Rust's
/// shortest round-trip form, so the file is exact.
pub struct CsvOut {
    sink: Option<CsvSink>,
    every: u64,
    tmp: std::path::PathBuf,
    field: String,
    values: Vec<Option<f64>>,
}

impl CsvOut {
    /// Starts the CSV that will be named `path` (or another name in its folder), with the header
    /// row; every `files.every`-th step, gzip if `files.gzip`.
    pub fn create(path: &Path, files: crate::output::Files) -> Result<Self> {
        let tmp = crate::temporary_beside(path);
        let file = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let mut sink = if files.gzip {
            CsvSink::Gzip(Box::new(csv::Writer::from_writer(flate2::write::GzEncoder::new(
                BufWriter::new(file),
                flate2::Compression::default(),
            ))))
        } else {
            CsvSink::Plain(Box::new(csv::Writer::from_writer(BufWriter::new(file))))
        };
        let header = header();
        let written = match &mut sink {
            CsvSink::Plain(w) => w.write_record(&header),
            CsvSink::Gzip(w) => w.write_record(&header),
        };
        let out = Self {
            sink: Some(sink),
            every: files.every.max(1),
            tmp,
            field: String::new(),
            values: Vec::with_capacity(header.len()),
        };
        written.with_context(|| format!("writing {}", out.tmp.display()))?;
        Ok(out)
    }

    /// Writes `s` as a row if its step is one the file keeps.
    pub fn push(&mut self, s: &Sample) -> Result<()> {
        if !s.k.is_multiple_of(self.every) {
            return Ok(());
        }
        let Some(sink) = self.sink.as_mut() else {
            return Ok(());
        };
        let (field, values) = (&mut self.field, &mut self.values);
        let result = match sink {
            CsvSink::Plain(w) => write_row(w, s, field, values),
            CsvSink::Gzip(w) => write_row(w, s, field, values),
        };
        result.with_context(|| format!("writing {}", self.tmp.display()))
    }

    /// Completes the file and names it `path`.
    pub fn finish(mut self, path: &Path) -> Result<()> {
        let Some(sink) = self.sink.take() else {
            return Ok(());
        };
        let flushed: Result<()> = (|| {
            match sink {
                CsvSink::Plain(w) => {
                    let w = (*w).into_inner().map_err(|e| crate::msg!("{}", e.error()))?;
                    w.into_inner().map_err(|e| e.into_error())?;
                }
                CsvSink::Gzip(w) => {
                    let gz = (*w).into_inner().map_err(|e| crate::msg!("{}", e.error()))?;
                    gz.finish()?.into_inner().map_err(|e| e.into_error())?;
                }
            }
            Ok(())
        })();
        flushed.with_context(|| format!("writing {}", self.tmp.display()))?;
        // Drop removes the temporary file if this fails.
        std::fs::rename(&self.tmp, path).with_context(|| format!("writing {}", path.display()))
    }
}

impl Drop for CsvOut {
    fn drop(&mut self) {
        // Not finished (an error, an interrupt) or not renamed: the temporary file goes.
        if self.tmp.exists() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `s` as one row: its fields in the header's order, an empty field for a missing value,
/// numbers in Rust's shortest round-trip form. `field` and `values` are the caller's buffers, so
/// that a row allocates nothing.
fn write_row<W: std::io::Write>(
    w: &mut csv::Writer<W>,
    s: &Sample,
    field: &mut String,
    values: &mut Vec<Option<f64>>,
) -> std::result::Result<(), csv::Error> {
    values.clear();
    row(s, values);
    for v in values.iter() {
        field.clear();
        if let Some(v) = v {
            let _ = write!(field, "{v}");
        }
        w.write_field(field.as_bytes())?;
    }
    w.write_record(None::<&[u8]>)
}

/// The CSV of `samples` (header and one row each, as [`CsvOut`] writes them) in memory: a
/// campaign run's trace, which may travel from a worker before it is written.
pub fn csv_bytes(samples: &[Sample]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header())?;
    let (mut field, mut values) = (String::new(), Vec::new());
    for s in samples {
        write_row(&mut w, s, &mut field, &mut values)?;
    }
    w.into_inner().map_err(|e| crate::msg!("{}", e.error()))
}

/// One sample's CSV fields in the header's order (`None`: an empty field).
fn row(s: &Sample, out: &mut Vec<Option<f64>>) {
    out.push(Some(s.t));
    let att_ref = s.command.map_or(s.setpoint.attitude, |c| c.attitude_ref);
    out.extend(att_ref.iter().map(|a| Some(*a)));
    out.push(Some(s.setpoint.altitude));
    out.push(s.setpoint.position.map(|p| p[0]));
    out.push(s.setpoint.position.map(|p| p[1]));
    out.extend(s.truth.x.iter().map(|v| Some(*v)));
    out.push(Some(s.truth.altitude()));
    let m = &s.measurement;
    out.extend((0..3).map(|k| m.attitude.map(|a| a[k])));
    out.extend((0..3).map(|k| m.rates.map(|a| a[k])));
    out.push(m.altitude);
    out.extend((0..3).map(|k| m.position.map(|a| a[k])));
    out.extend(s.estimate.x.iter().map(|v| Some(*v)));
    out.extend((0..4).map(|k| s.command.map(|c| c.wrench[k])));
    out.extend(s.thrust.iter().map(|f| Some(*f)));
    out.push(s.command.map(|c| f64::from(u8::from(c.saturated))));
    out.push(Some(s.disturbance));
    out.push(s.parameters.map(|p| p.mass));
    out.push(s.parameters.map(|p| p.roll_bias));
    out.extend((0..12).map(|i| s.sigma.map(|v| v[i])));
    out.push(s.health.map(|h| f64::from(u8::from(h == sim::Health::Diverged))));
}

/// The samples as the CSV's columns: the header's names and one vector per column, NaN where the
/// CSV's field is empty (what the Python package returns as NumPy arrays).
pub fn columns(samples: &[Sample]) -> (Vec<String>, Vec<Vec<f64>>) {
    let names = header();
    let mut cols = vec![Vec::with_capacity(samples.len()); names.len()];
    let mut values = Vec::with_capacity(names.len());
    for s in samples {
        values.clear();
        row(s, &mut values);
        for (c, v) in cols.iter_mut().zip(&values) {
            c.push(v.unwrap_or(f64::NAN));
        }
    }
    (names, cols)
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.digits$}"))
}

/// A Markdown table of metrics, one row per run and channel.
pub fn metrics_table(runs: &[&RunMetrics]) -> String {
    let mut s = String::from(
        "| scenario | variant | channel | overshoot [%] | settling [s] | bound [s] | ratio | ss error | rms error | peak effort | rms effort | saturated [s] | jitter |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in runs {
        for c in &r.channels {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {:.3} | {:.3e} |",
                r.scenario,
                r.label,
                c.channel,
                opt(c.overshoot_pct, 2),
                opt(c.settling_time, 3),
                opt(c.settling_bound, 3),
                opt(c.settling_ratio, 2),
                c.steady_state_error,
                c.rms_error,
                c.peak_effort,
                c.rms_effort,
                c.time_saturated,
                c.jitter,
            );
        }
        let est: Vec<String> = r
            .estimation_rmse
            .iter()
            .map(|(n, v)| format!("{n} {v:.2e}"))
            .collect();
        let mut consistency = String::new();
        if let Some(nees) = r.estimator_nees {
            let _ = write!(consistency, "; NEES {nees:.1} (12 if its σ are honest)");
        }
        if let Some(d) = r.estimator_diverged_s {
            let _ = write!(consistency, "; diverged {d:.3} s");
        }
        let _ = writeln!(
            s,
            "| {} | {} | estimation RMSE | {} ({:.1} µs/update{consistency}) | | | | | | | | | |",
            r.scenario,
            r.label,
            est.join(", "),
            r.estimator_us_per_update.unwrap_or(0.0)
        );
        if let (Some(rmse), Some(max)) = (r.position_rmse, r.position_max_error) {
            let _ = writeln!(
                s,
                "| {} | {} | position | RMSE {rmse:.4} m, max {max:.4} m | | | | | | | | | |",
                r.scenario, r.label
            );
        }
    }
    s
}

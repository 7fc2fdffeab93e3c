//! Open-loop flights: every rotor at hover trim, the plant and its sensors recorded at every step.

use std::fmt::Write as _;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use plant::{Measurement, Plant, STATE_NAMES, hover_trim};
use scenario::Scenario;

/// What one run did, for the summary table.
pub struct Summary {
    /// Scenario name.
    pub name: String,
    /// Seed used.
    pub seed: u64,
    /// The CSV written.
    pub csv: PathBuf,
    /// Steps taken.
    pub steps: u64,
    /// Simulated time reached, s.
    pub time: f64,
    /// Largest |φ|, |θ| over the run, degrees.
    pub max_roll_deg: f64,
    /// Largest |θ| over the run, degrees.
    pub max_pitch_deg: f64,
    /// Largest distance from the initial position, m.
    pub max_drift: f64,
    /// Why the run stopped before its duration, if it did.
    pub stopped: Option<String>,
}

/// Column headers, with units.
fn header() -> Vec<String> {
    let mut h = vec!["t [s]".to_owned()];
    h.extend(STATE_NAMES.iter().map(|s| (*s).to_owned()));
    h.push("altitude [m]".into());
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
        "F1 [N]",
        "F2 [N]",
        "F3 [N]",
        "F4 [N]",
        "roll disturbance [rad/s^2]",
    ] {
        h.push(s.into());
    }
    h
}

/// Writes one row; a missing measurement is an empty field. Reuses `buf` so the loop does not allocate.
fn write_row(
    w: &mut csv::Writer<BufWriter<File>>,
    buf: &mut String,
    plant: &Plant,
    m: &Measurement,
) -> csv::Result<()> {
    let mut field = |w: &mut csv::Writer<BufWriter<File>>, v: Option<f64>| {
        buf.clear();
        if let Some(v) = v {
            // `{}` prints the shortest string that parses back to the same f64: the CSV is exact.
            let _ = write!(buf, "{v}");
        }
        w.write_field(buf.as_bytes())
    };
    field(w, Some(plant.time()))?;
    for v in plant.state().x.iter() {
        field(w, Some(*v))?;
    }
    field(w, Some(plant.state().altitude()))?;
    for k in 0..3 {
        field(w, m.attitude.map(|a| a[k]))?;
    }
    for k in 0..3 {
        field(w, m.rates.map(|a| a[k]))?;
    }
    field(w, m.altitude)?;
    for k in 0..3 {
        field(w, m.position.map(|a| a[k]))?;
    }
    for f in plant.applied_thrust() {
        field(w, Some(f))?;
    }
    field(w, Some(plant.roll_disturbance()))?;
    w.write_record(None::<&[u8]>)
}

/// Flies `scenario` open loop with `seed` and writes `<out>/<name>.csv`. A run that the plant stops
/// (e.g. a tumbling vehicle reaching the Euler singularity) keeps every row up to that point and says
/// why in the summary.
pub fn run(scenario: &Scenario, seed: u64, out: &Path) -> Result<Summary> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let csv_path = out.join(format!("{}.csv", scenario.name));
    let file = File::create(&csv_path).with_context(|| format!("creating {}", csv_path.display()))?;
    let mut w = csv::Writer::from_writer(BufWriter::new(file));
    w.write_record(header())?;

    let params = scenario.plant_params();
    let thrust = hover_trim(&params);
    let initial = scenario.initial_state();
    let mut plant =
        Plant::new(params, initial, seed).with_context(|| format!("scenario `{}`", scenario.name))?;
    let mut buf = String::new();
    let mut summary = Summary {
        name: scenario.name.clone(),
        seed,
        csv: csv_path.clone(),
        steps: 0,
        time: 0.0,
        max_roll_deg: 0.0,
        max_pitch_deg: 0.0,
        max_drift: 0.0,
        stopped: None,
    };
    let m = plant.measure();
    write_row(&mut w, &mut buf, &plant, &m)?;
    for _ in 0..scenario.steps() {
        if let Err(e) = plant.step(thrust, scenario.period) {
            summary.stopped = Some(e.to_string());
            break;
        }
        let m = plant.measure();
        write_row(&mut w, &mut buf, &plant, &m)?;
        let s = plant.state();
        summary.steps += 1;
        summary.max_roll_deg = summary.max_roll_deg.max(s.euler()[0].abs().to_degrees());
        summary.max_pitch_deg = summary.max_pitch_deg.max(s.euler()[1].abs().to_degrees());
        summary.max_drift = summary.max_drift.max((s.position() - initial.position()).norm());
    }
    summary.time = plant.time();
    w.flush()
        .with_context(|| format!("writing {}", csv_path.display()))?;
    Ok(summary)
}

/// A Markdown table of runs.
pub fn summary_table(runs: &[Summary]) -> String {
    let mut s = String::from(
        "| scenario | seed | steps | t end [s] | max abs roll [deg] | max abs pitch [deg] | max drift [m] | csv | note |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for r in runs {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3} | {:.6} | {:.6} | {:.6} | {} | {} |",
            r.name,
            r.seed,
            r.steps,
            r.time,
            r.max_roll_deg,
            r.max_pitch_deg,
            r.max_drift,
            r.csv.display(),
            r.stopped.as_deref().unwrap_or("completed"),
        );
    }
    s
}

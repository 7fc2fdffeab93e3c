//! `pida paper`: the paper's experiments, every figure of the paper under its number
//! (`fig02_…` … `fig12_…`) beside our own, the missing-measurement sweep, and the claims table
//! (`paper.md`, committed as docs/paper.md for the default seed).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use controller::{ControllerGains, PidaGains};
use flight::{Context, Result};
use scenario::{BUILTIN, Scenario};
use sim::report::RunMetrics;
use sim::{EstimatorKind, Sample};

use flight::results::{Kept, ResultsFolder, Who, overlay_figures};
use flight::{figures as plots, load_controller, lockstep, write_atomic};

/// The convergence record of the SDSA run that produced gains/pida-tuned.toml (its command is the
/// first line of that file), drawn as Fig. 6 when `pida paper` runs without `--tune`.
pub const SHIPPED_CONVERGENCE: &str = include_str!("../../gains/pida-tuned.convergence.csv");

/// The paper's figures, in order: file name and the paper's caption. Fig. 1 (the coordinate
/// systems) is a drawing, not a result.
pub const PAPER_FIGURES: [(&str, &str); 11] = [
    (
        "fig02_rates_initial.png",
        "Fig. 2: Angular velocity at initial state",
    ),
    (
        "fig03_attitude_initial.png",
        "Fig. 3: Roll, Pitch and Yaw angle for initial state",
    ),
    (
        "fig04_rates_disturbed.png",
        "Fig. 4: Angular velocity in noisy environment without controller",
    ),
    (
        "fig05_attitude_disturbed.png",
        "Fig. 5: Roll, Pitch and Yaw angle for noisy environment without controller",
    ),
    (
        "fig06_sdsa_convergence.png",
        "Fig. 6: Performance of SDSA versus iteration",
    ),
    (
        "fig07_attitude_step_pida_vs_gf.png",
        "Fig. 7: Controller response to the change of Roll, Pitch and Yaw angle for PIDA and PIDA associated with GF",
    ),
    (
        "fig08_rates_step_pida_vs_gf.png",
        "Fig. 8: Controller response to the change of Angular velocity PIDA and PIDA associated with GF",
    ),
    (
        "fig09_altitude_step_pida_vs_gf.png",
        "Fig. 9: Controller response to the change of Altitude PIDA and PIDA associated with GF",
    ),
    (
        "fig10_trajectory_2d_spiral_pida_vs_gf.png",
        "Fig. 10: 2D trajectory of drone under uncertainties for PIDA and PIDA-GF (to scale)",
    ),
    (
        "fig11_trajectory_3d_spiral_pida_vs_gf.png",
        "Fig. 11: 3D trajectory of drone under uncertainties for PIDA and PIDA-GF (to scale)",
    ),
    (
        "fig12_spiral_responses_pida_vs_gf.png",
        "Fig. 12: Drone responses in the spiral trajectory",
    ),
];

/// The `pida paper` options.
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct PaperArgs {
    /// Results folder (created if missing).
    #[cfg_attr(feature = "cli", arg(long, default_value = "results"))]
    pub out: PathBuf,
    /// Seed for every random draw (default: each scenario's own seed).
    #[cfg_attr(feature = "cli", arg(long))]
    pub seed: Option<u64>,
    /// Also run SDSA with the paper's budget (979 iterations) on the step experiment with the
    /// paper's objective, into `<out>/tune`, and draw Fig. 6 from it (several minutes); without it
    /// Fig. 6 draws the convergence record shipped beside gains/pida-tuned.toml.
    #[cfg_attr(feature = "cli", arg(long))]
    pub tune: bool,
    /// Transport and zenoh options.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub lockstep: lockstep::LockstepArgs,
}

/// The flights the figures and claims are made of.
pub struct Flown<'a> {
    /// Open loop at trim, noise-free (Figs. 2-3).
    pub hover: &'a [Sample],
    /// Open loop with the roll disturbance (Figs. 4-5).
    pub disturbance: &'a [Sample],
    /// The step with PIDA and with PIDA-GF (Figs. 7-9).
    pub step: [&'a [Sample]; 2],
    /// The spiral with PIDA and with PIDA-GF (Figs. 10-12).
    pub spiral: [&'a [Sample]; 2],
    /// `step-payload` (the plant 15 % heavier than the model) with PIDA-GF and with PIDA-GF
    /// estimating the parameters.
    pub payload: [&'a [Sample]; 2],
    /// `step` (no payload) with PIDA-GF estimating the parameters.
    pub step_gf_params: &'a [Sample],
    /// `step-payload`'s plant mass and the mass the flight stack is built with, kg (from the
    /// scenario file, so no number of the table is typed in twice).
    pub payload_masses: (f64, f64),
}

/// Runs everything `pida paper` does.
pub fn run(a: &PaperArgs) -> Result<()> {
    if a.lockstep.output.mcap.is_some() {
        flight::bail!(
            "pida paper writes an MCAP per flight (<name>.mcap beside its CSV); --mcap FILE is for one flight (pida fly)"
        );
    }
    let mut paper_lockstep = a.lockstep.clone();
    paper_lockstep.output.paper = true;
    let (out, seed, lockstep) = (&a.out, a.seed, &paper_lockstep);
    let wait = flight::lockstep::secs("--startup-timeout", lockstep.startup_timeout)?;
    let live = lockstep.output.view.start(false, wait, &lockstep.cancel)?;
    let folder = ResultsFolder::create(out, lockstep, live.as_ref())?;
    // Every flight is flown once and written as it lands (an interrupted or aborted one leaves its
    // `.incomplete.*` files); the overlays and figures reuse the samples of the flights they show.
    let (gains, label) = load_controller(None, None)?;
    let all: Vec<String> = BUILTIN.iter().map(|(n, _)| (*n).to_owned()).collect();
    let closed: Vec<String> = vec!["step".into(), "spiral".into()];
    let flights: Vec<String> = vec!["step".into(), "spiral".into(), "step-realistic-c".into()];
    let paper = Who::new(&gains, &label);
    let keep: Vec<String> = all.iter().chain(&flights).cloned().collect();
    let (mut metrics, mut raw) = folder.fly(&all, paper, seed, EstimatorKind::None, &keep)?;
    let (gf_metrics, mut gf) = folder.fly(&closed, paper, seed, EstimatorKind::Gf, &closed)?;
    metrics.extend(gf_metrics.iter().cloned());

    // The GF's parameter estimation: an unmodelled payload, and the step without one.
    let payload = vec!["step-payload".to_owned()];
    let step_only = vec!["step".to_owned()];
    let (m, payload_gf) = folder.fly(&payload, paper, seed, EstimatorKind::Gf, &payload)?;
    metrics.extend(m);
    let (m, payload_gfp) = folder.fly(&payload, paper, seed, EstimatorKind::GfParams, &payload)?;
    metrics.extend(m);
    let (m, step_gfp) = folder.fly(&step_only, paper, seed, EstimatorKind::GfParams, &step_only)?;
    metrics.extend(m);

    let convergence = convergence_record(a)?;
    fn got<'k>(k: &'k Kept, name: &str) -> Result<&'k [Sample]> {
        k.get(name)
            .map(Vec::as_slice)
            .with_context(|| format!("the flight `{name}` the paper's figures need was not kept"))
    }
    let flown = Flown {
        hover: got(&raw, "hover")?,
        disturbance: got(&raw, "disturbance")?,
        step: [got(&raw, "step")?, got(&gf, "step")?],
        spiral: [got(&raw, "spiral")?, got(&gf, "spiral")?],
        payload: [
            got(&payload_gf, "step-payload")?,
            got(&payload_gfp, "step-payload")?,
        ],
        step_gf_params: got(&step_gfp, "step")?,
        payload_masses: {
            let sc = Scenario::load("step-payload")?;
            (sc.plant_params().mass, sc.model_params().mass)
        },
    };
    let mut figures = paper_figures(out, &flown, &convergence)?;
    figures.extend(parameter_figures(out, &flown)?);
    let sweep = crate::sweep::run(&folder, seed, &gains)?;
    let claims = crate::claims::table(&crate::claims::Inputs {
        flown: &flown,
        metrics: &metrics,
        convergence: &convergence,
        sweep: &sweep,
    });
    write_atomic(&out.join("paper.md"), &claims)?;

    for name in &closed {
        // Our overlay of PIDA vs PIDA-GF with the reference, per scenario.
        let (Some(a), Some(b)) = (raw.get(name), gf.remove(name)) else {
            continue;
        };
        let runs = [("PIDA", &a[..]), ("PIDA-GF", &b[..])];
        figures.extend(overlay_figures(out, name, "gf", "PIDA vs PIDA-GF", &runs)?);
    }
    // The paper's literal law (derivative and acceleration on the error) against ours.
    let literal_gains = ControllerGains::Pida(PidaGains::paper_literal());
    let literal = Who {
        gains: &literal_gains,
        label: "paper-literal",
        tag: Some("paper-literal"),
    };
    let (m, lit) = folder.fly(&step_only, literal, seed, EstimatorKind::None, &step_only)?;
    metrics.extend(m);
    if let (Some(ours), Some(literal)) = (raw.get("step"), lit.get("step")) {
        let f = out.join("step_overlay_derivative_mode.png");
        plots::overlay(
            &f,
            "step: D/A terms on the measurement (paper.toml) vs on the error (the paper's literal law)",
            &[("on the measurement", ours), ("on the error (literal)", literal)],
        )?;
        figures.push(f);
    }
    drop(lit);
    // The PIDA tuned for flight beside the paper's gains, and the step again on rotors with a
    // realistic yaw coefficient (scenarios/step-realistic-c.toml) with both.
    let tuned =
        ControllerGains::from_toml_str(controller::lineup::PIDA_TUNED_GAINS, "gains/pida-tuned.toml")?;
    let who = Who {
        gains: &tuned,
        label: "pida-tuned",
        tag: Some("pida-tuned"),
    };
    let (m, mut t) = folder.fly(&flights, who, seed, EstimatorKind::None, &flights)?;
    metrics.extend(m);
    let (m, r) = folder.fly(&flights[2..], paper, seed, EstimatorKind::None, &flights)?;
    metrics.extend(m);
    raw.extend(r);
    for name in &flights {
        let (Some(a), Some(b)) = (raw.remove(name), t.remove(name)) else {
            continue;
        };
        let runs = [("paper gains", &a[..]), ("PIDA tuned", &b[..])];
        let title = "the paper's gains vs gains/pida-tuned.toml";
        figures.extend(overlay_figures(out, name, "tuned", title, &runs)?);
    }
    folder.write_metrics(&metrics)?;
    flight::live::report(live.as_ref());
    for f in figures {
        println!("figure: {}", f.display());
    }
    println!("claims: {}", out.join("paper.md").display());
    println!("results written to {}", out.display());
    Ok(())
}

/// A convergence record: (iteration, best objective) and where it comes from.
pub struct Convergence {
    /// The points.
    pub record: Vec<(f64, f64)>,
    /// What produced it.
    pub source: String,
    /// The same, short enough for a figure title.
    pub short: String,
}

/// Parses "iteration,best objective" rows (the format `pida tune` writes).
pub fn parse_convergence(text: &str, source: &str, short: &str) -> Result<Convergence> {
    let mut record = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let parse = || -> Option<(f64, f64)> {
            let (a, b) = line.split_once(',')?;
            let (a, b) = (a.trim().parse::<f64>().ok()?, b.trim().parse::<f64>().ok()?);
            (a.is_finite() && b.is_finite()).then_some((a, b))
        };
        record.push(parse().with_context(|| format!("{source}, line {}: `{line}`", i + 1))?);
    }
    if record.is_empty() {
        flight::bail!("{source}: no iterations");
    }
    Ok(Convergence {
        record,
        source: source.to_owned(),
        short: short.to_owned(),
    })
}

fn convergence_record(a: &PaperArgs) -> Result<Convergence> {
    if !a.tune {
        return parse_convergence(
            SHIPPED_CONVERGENCE,
            "gains/pida-tuned.convergence.csv (the SDSA run behind gains/pida-tuned.toml)",
            "the run behind gains/pida-tuned.toml",
        );
    }
    // The paper's tuning experiment: the noisy step, the paper's objective, i_max = 979.
    let dir = a.out.join("tune");
    let mut argv = vec![
        "tune".to_owned(),
        "step".to_owned(),
        "--iters".to_owned(),
        "979".to_owned(),
    ];
    argv.extend(["--objective".to_owned(), "paper".to_owned(), "--out".to_owned()]);
    argv.push(dir.display().to_string());
    if let Some(s) = a.seed {
        argv.extend(["--seed".to_owned(), s.to_string()]);
    }
    let defaults = flight::tune::TuneArgs::default();
    flight::tune::run(flight::tune::TuneArgs {
        scenario: vec!["step".to_owned()],
        iters: 979,
        objective: tuner::objective::ObjectiveKind::Paper,
        out: dir.clone(),
        seed: a.seed.unwrap_or(defaults.seed),
        ..defaults
    })?;
    let path = dir.join("convergence.csv");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    parse_convergence(
        &text,
        &format!("{} (`pida {}`)", path.display(), argv.join(" ")),
        "pida paper --tune: the step, the paper's objective",
    )
}

/// Every figure of the paper, named in [`PAPER_FIGURES`]; returns the files written.
pub fn paper_figures(out: &Path, f: &Flown<'_>, convergence: &Convergence) -> Result<Vec<PathBuf>> {
    let [att0, att1, att2] = &plots::ATTITUDE;
    let [p, q, r] = &plots::RATES;
    let [north, east] = &plots::POSITION;
    let path = |i: usize| out.join(PAPER_FIGURES[i].0);
    let title = |i: usize| PAPER_FIGURES[i].1;
    let one = |s| [("true", s)];
    plots::runs_panels(&path(0), title(0), &one(f.hover), &[p, q, r])?;
    plots::runs_panels(&path(1), title(1), &one(f.hover), &[att0, att1, att2])?;
    plots::runs_panels(&path(2), title(2), &one(f.disturbance), &[p, q, r])?;
    plots::runs_panels(&path(3), title(3), &one(f.disturbance), &[att0, att1, att2])?;
    plots::convergence(
        &path(4),
        &format!("{} ({})", title(4), convergence.short),
        "SDSA best",
        &convergence.record,
    )?;
    let step = [("PIDA", f.step[0]), ("PIDA-GF", f.step[1])];
    plots::runs_panels(&path(5), title(5), &step, &[att0, att1, att2])?;
    plots::runs_panels(&path(6), title(6), &step, &[p, q, r])?;
    plots::runs_panels(&path(7), title(7), &step, &[&plots::ALTITUDE])?;
    let spiral = [("PIDA", f.spiral[0]), ("PIDA-GF", f.spiral[1])];
    plots::trajectory_overlay(&path(8), title(8), &spiral)?;
    plots::trajectory_3d_overlay(&path(9), title(9), &spiral)?;
    plots::runs_panels(
        &path(10),
        title(10),
        &spiral,
        &[north, east, &plots::ALTITUDE, att0, att1, att2],
    )?;
    Ok((0..PAPER_FIGURES.len()).map(path).collect())
}

/// The GF's parameter estimation: the mass estimate against time with and without a payload
/// (`step-payload_mass.png`), and the payload flight with the plain GF and with `gf-params`
/// (`step-payload_overlay_gf-params.png`).
fn parameter_figures(out: &Path, f: &Flown<'_>) -> Result<Vec<PathBuf>> {
    let mass = |s: &[Sample]| -> Vec<(f64, f64)> {
        s.iter()
            .filter_map(|x| x.parameters.map(|p| (x.t, p.mass)))
            .collect()
    };
    let flat = |s: &[Sample], v: f64| -> Vec<(f64, f64)> { s.iter().map(|x| (x.t, v)).collect() };
    let (payload, nominal) = (f.payload[1], f.step_gf_params);
    let (plant, model) = f.payload_masses;
    let path = out.join("step-payload_mass.png");
    plots::panels(
        &path,
        &format!(
            "gf-params: mass estimate (step-payload: plant {plant} kg; step: plant {model} kg; both modelled as {model} kg)"
        ),
        "t [s]",
        &[plots::Panel {
            y_label: "mass [kg]".into(),
            lines: vec![
                plots::Line {
                    label: "estimate, step-payload".into(),
                    color: plotters::style::RGBColor(31, 119, 180),
                    points: mass(payload),
                },
                plots::Line {
                    label: "estimate, step".into(),
                    color: plotters::style::RGBColor(214, 39, 40),
                    points: mass(nominal),
                },
                plots::Line {
                    label: format!("{plant} kg"),
                    color: plotters::style::RGBColor(0, 0, 0),
                    points: flat(payload, plant),
                },
                plots::Line {
                    label: format!("{model} kg"),
                    color: plotters::style::RGBColor(120, 120, 120),
                    points: flat(payload, model),
                },
            ],
        }],
    )?;
    let overlay = out.join("step-payload_overlay_gf-params.png");
    plots::overlay(
        &overlay,
        "step-payload (plant 15 % heavier than the model): PIDA-GF vs PIDA-GF estimating the mass",
        &[("PIDA-GF", f.payload[0]), ("PIDA-GF (gf-params)", f.payload[1])],
    )?;
    Ok(vec![path, overlay])
}

/// The metrics of `scenario` flown with `label`, if flown.
pub fn find<'a>(metrics: &'a [RunMetrics], scenario: &str, label: &str) -> Option<&'a RunMetrics> {
    metrics
        .iter()
        .find(|m| m.scenario == scenario && m.label == label)
}

/// Fixed-precision text for a table (or "–" for none).
pub fn num(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".to_owned(), |x| format!("{x:.digits$}"))
}

/// A markdown table row.
pub fn row(cells: &[String]) -> String {
    let mut s = String::from("|");
    for c in cells {
        // A `|` inside a cell (|φ|) would end it.
        let _ = write!(s, " {} |", c.replace('|', "\\|"));
    }
    s.push('\n');
    s
}

/// The scenario `name` with its own seed, or `seed`.
pub fn seed_of(scenario: &Scenario, seed: Option<u64>) -> u64 {
    seed.unwrap_or(scenario.seed)
}

//! The controller line-up in the closed loop: SE(3)'s exponential tracking, stability of every
//! controller at hover, the shipped gains against the flight targets, the tuned gains' provenance.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use controller::lineup::{CASCADE_GAINS, CASCADE_TUNED_GAINS, PIDA_TUNED_GAINS, SE3_GAINS, SE3_TUNED_GAINS};

/// `gains/pida-flight-start.toml`: the hand-designed start of the PIDA tuning.
const PIDA_FLIGHT_START: &str = include_str!("../../gains/pida-flight-start.toml");
use controller::{ControllerGains, ControllerKind, Setpoint};
use plant::{Params, State};
use scenario::Scenario;
use sim::tuning::{Bounds, Provenance, TuningProblem};
use sim::{ControllerComponent, ControllerSlot, Decision, Episode, EstimatorKind, EstimatorSlot};

/// The controller flying a copy of the reference shifted by `offset` north: the vehicle starts off
/// its (shifted) trajectory and must converge to it.
struct Shifted {
    inner: ControllerSlot,
    offset: f64,
}

impl ControllerComponent for Shifted {
    fn control(&mut self, k: u64, t: f64, sp: &Setpoint, est: &State) -> Decision {
        let mut sp = *sp;
        if let Some(p) = &mut sp.position {
            p[0] += self.offset;
        }
        self.inner.control(k, t, &sp, est)
    }
}

/// Lee et al.'s tracking error converges exponentially: noise-free, started 0.3 m off the spiral,
/// log |e| falls on a straight line (R² > 0.98) at the rate of the design's slowest translational
/// mode, Re of s² + k_v s + k_x = 0 (within 25 %: the attitude loop and the command low-pass lag it).
/// The hand-designed gains, Lee et al.'s law as published (no integral): the tuned default adds an
/// integral (ki > 0), whose slow pole the second-order design rate does not describe.
#[test]
fn se3_tracking_error_decays_exponentially_at_its_design_rate() {
    let mut sc = Scenario::load("spiral").unwrap();
    sc.environment.roll_disturbance = false;
    sc.environment.sensor_noise = false;
    sc.duration = 6.0;
    let gains = ControllerGains::from_toml_str(SE3_GAINS, "se3").unwrap();
    let ControllerGains::Se3(g) = &gains else { panic!() };
    assert_eq!(
        (g.ki, g.ki_z),
        (0.0, 0.0),
        "the design rate is for the law without integral"
    );
    let disc = g.kv * g.kv - 4.0 * g.kx;
    let design = if disc >= 0.0 {
        (g.kv - disc.sqrt()) / 2.0
    } else {
        g.kv / 2.0
    };
    let offset = 0.3;
    // Noise-free sensors through the pass-through estimator; the law's observer gives the velocity.
    let controller = Shifted {
        inner: ControllerSlot::new(&sc, &gains, EstimatorKind::None),
        offset,
    };
    let estimator = EstimatorSlot::new(&sc, 1, EstimatorKind::None);
    let mut ep = Episode::with_components(&sc, 1, estimator, controller).unwrap();
    let mut pts = Vec::new();
    ep.run(|s| {
        let [n, e] = s.setpoint.position.unwrap();
        let err = (s.truth.x[0] - n - offset).hypot(s.truth.x[1] - e);
        if (0.5..=3.5).contains(&s.t) {
            pts.push((s.t, err.ln()));
        }
    });
    let n = pts.len() as f64;
    let (mt, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mt).powi(2)).sum();
    let syy: f64 = pts.iter().map(|p| (p.1 - my).powi(2)).sum();
    let slope = sxy / sxx;
    let r2 = sxy * sxy / (sxx * syy);
    eprintln!(
        "se3: error decays at {:.3} 1/s (design {design:.3}), R² {r2:.4}",
        -slope
    );
    assert!(r2 > 0.98, "not exponential: R² {r2}");
    assert!(
        (-slope / design - 1.0).abs() < 0.25,
        "decay rate {:.3} 1/s against the design's {design:.3}",
        -slope
    );
}

#[test]
fn every_shipped_controller_is_stable_at_hover_and_the_paper_gains_only_in_continuous_time() {
    let params = Params::default();
    let at = State::hover(0.0, 0.0, 50.0, 0.0);
    // Every gains file but the paper's: the defaults (tuned), their hand-designed starts, the
    // tuned PIDA.
    for (file, text) in [
        ("cascade-tuned", CASCADE_TUNED_GAINS),
        ("se3-tuned", SE3_TUNED_GAINS),
        ("pida-tuned", PIDA_TUNED_GAINS),
        ("cascade", CASCADE_GAINS),
        ("se3", SE3_GAINS),
        ("pida-flight-start", PIDA_FLIGHT_START),
    ] {
        let g = ControllerGains::from_toml_str(text, file).unwrap();
        let r = sim::stability::sampled_loop(&params, &g, &at, 1e-3).unwrap();
        assert!(
            r.spectral_radius < 1.0,
            "{file}: spectral radius {}",
            r.spectral_radius
        );
    }
    // The paper's gains: the continuous law is stable (the analytic linearisation), the law sampled
    // at 1 kHz is not: its fastest continuous mode (about 2000 rad/s, damping 0.04) is beyond what a
    // 1 ms period with a zero-order hold can carry. That is why it chatters on the limits in flight.
    let paper = ControllerGains::shipped(ControllerKind::Pida);
    let analytic = sim::stability::analyse(&params, paper.pida().unwrap(), &at).unwrap();
    assert!(analytic.closed_loop_stable);
    let sampled = sim::stability::sampled_loop(&params, &paper, &at, 1e-3).unwrap();
    assert!(sampled.spectral_radius > 1.0, "{}", sampled.spectral_radius);
}

/// Every gains file against the flight targets, on seed 1, estimator `none` (the benchmark has the
/// medians over five seeds). The defaults a user flies (`shipped`) must be the tuned files; each
/// file's spiral bound sits about 15 % above what it measures on this seed (the flight is
/// deterministic: the margin is for a change elsewhere that should move it, e.g. the plant's
/// integrator, not for noise), so a regression of a fifth fails.
#[test]
fn the_shipped_gains_fly_the_step_and_the_spiral_within_the_targets() {
    let step = Scenario::load("step").unwrap();
    let spiral = Scenario::load("spiral").unwrap();
    let file = |t: &str, name: &str| ControllerGains::from_toml_str(t, name).unwrap();
    // What `pida fly --controller cascade|se3` flies without --gains is the tuned file.
    assert_eq!(
        ControllerGains::shipped(ControllerKind::Cascade),
        file(CASCADE_TUNED_GAINS, "cascade-tuned")
    );
    assert_eq!(
        ControllerGains::shipped(ControllerKind::Se3),
        file(SE3_TUNED_GAINS, "se3-tuned")
    );
    for (name, g, rmse_target) in [
        (
            "cascade (default, tuned)",
            ControllerGains::shipped(ControllerKind::Cascade),
            0.020,
        ),
        (
            "se3 (default, tuned)",
            ControllerGains::shipped(ControllerKind::Se3),
            0.020,
        ),
        ("cascade hand-designed", file(CASCADE_GAINS, "cascade"), 0.043),
        ("se3 hand-designed", file(SE3_GAINS, "se3"), 0.032),
        ("pida-tuned", file(PIDA_TUNED_GAINS, "pida-tuned"), 0.036),
    ] {
        let f = sim::lineup::fly(&spiral, &g, 1, EstimatorKind::None).unwrap();
        let (m, done) = (f.metrics, f.completed);
        assert!(done);
        let rmse = m.position_rmse.unwrap();
        eprintln!("{name}: spiral RMSE {rmse:.4} m (bound {rmse_target} m)");
        assert!(rmse <= rmse_target, "{name}: spiral RMSE {rmse}");
        let sat = m.channels[0].time_saturated / spiral.duration;
        assert!(sat <= 0.02, "{name}: spiral saturated {sat}");
        let f = sim::lineup::fly(&step, &g, 1, EstimatorKind::None).unwrap();
        let (m, done) = (f.metrics, f.completed);
        assert!(done);
        let sat = m.channels[0].time_saturated / step.duration;
        assert!(sat <= 0.02, "{name}: step saturated {sat}");
        for c in &m.channels {
            let (os, ts, b) = (
                c.overshoot_pct.unwrap(),
                c.settling_time.unwrap_or(f64::INFINITY),
                c.settling_bound.unwrap(),
            );
            let limit = match c.channel {
                "roll" | "pitch" => 2.0,
                "yaw" => 1.5 * b,
                _ => 2.0 * b,
            };
            assert!(
                os <= 5.0 && ts <= limit,
                "{name} {}: {os} %, {ts} s (limit {limit} s)",
                c.channel
            );
        }
    }
}

/// The tuned gains files were written by `pida tune`: its [provenance] names the scenarios,
/// objective, weights and estimator, and re-evaluating the shipped gains on the recorded seed gives
/// the recorded objective, bit for bit.
#[test]
fn the_tuned_gains_objective_is_the_recorded_number() {
    for (file, text) in [
        ("gains/pida-tuned.toml", PIDA_TUNED_GAINS),
        ("gains/cascade-tuned.toml", CASCADE_TUNED_GAINS),
        ("gains/se3-tuned.toml", SE3_TUNED_GAINS),
    ] {
        let prov: Provenance = Provenance::from_gains_file(text, file)
            .unwrap()
            .expect("a [provenance] table");
        let gains = ControllerGains::from_toml_str(text, file).unwrap();
        assert_eq!(prov.controller, gains.kind().name());
        let scenarios: Vec<Scenario> = prov
            .scenarios
            .iter()
            .map(|n| Scenario::load(n).unwrap())
            .collect();
        let bounds = Bounds::from_toml_str(sim::tuning::DEFAULT_BOUNDS, "bounds").unwrap();
        let problem = TuningProblem {
            scenario: scenarios[0].clone(),
            extra: scenarios[1..].to_vec(),
            weights: prov.weights,
            base: gains.clone(),
            bounds,
            kind: prov.objective_kind,
            estimator: prov.estimator.parse().unwrap(),
        };
        let f = problem.cost(&gains, prov.evaluation_seed);
        assert_eq!(
            f.to_bits(),
            prov.objective.to_bits(),
            "{file}: {f} against the recorded {}",
            prov.objective
        );
        command_is_the_documented_one_and_says_what_the_provenance_says(file, &prov);
    }
}

/// The provenance's command is, word for word, the one the README documents for that file, and
/// its flags are the provenance's fields (so the command reproduces what the table describes).
fn command_is_the_documented_one_and_says_what_the_provenance_says(file: &str, prov: &Provenance) {
    let readme = include_str!("../../README.md");
    // The README's block joins each command's two lines with `\` and ends it with `# <file>`.
    let documented = readme
        .replace("\\\n", " ")
        .lines()
        .find(|l| l.trim_end().ends_with(&format!("# {file}")))
        .map(|l| {
            l.split('#')
                .next()
                .unwrap()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ")
        })
        .unwrap_or_else(|| panic!("README documents no command for {file}"));
    assert_eq!(prov.command, documented, "{file}");
    let words: Vec<&str> = prov.command.split_whitespace().collect();
    assert_eq!(&words[..2], ["pida", "tune"], "{file}");
    let flag = |name: &str| -> &str {
        let i = words
            .iter()
            .position(|w| *w == name)
            .unwrap_or_else(|| panic!("{file}: no {name}"));
        words[i + 1]
    };
    assert_eq!(words[2], prov.scenarios.join(","), "{file}");
    assert_eq!(flag("--controller"), prov.controller, "{file}");
    assert_eq!(flag("--iters").parse::<u64>().unwrap(), prov.iterations, "{file}");
    assert_eq!(flag("--seed").parse::<u64>().unwrap(), prov.tuning_seed, "{file}");
    assert_eq!(flag("--estimator"), prov.estimator, "{file}");
    let objective: tuner::objective::ObjectiveKind =
        serde_json::from_value(serde_json::Value::String(flag("--objective").to_owned())).unwrap();
    assert_eq!(objective, prov.objective_kind, "{file}");
}

//! The closed loop on the paper's experiments.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use controller::{DerivativeOn, PidaGains};
use plant::Params;
use scenario::{Control, Scenario};
use sim::report::{RunMetrics, metrics};
use sim::{Episode, Outcome, Sample};

fn fly(scenario: &Scenario, gains: &PidaGains, seed: u64) -> (Vec<Sample>, Outcome, RunMetrics) {
    let mut ep = Episode::new(scenario, gains, seed).unwrap();
    let mut samples = Vec::new();
    let outcome = ep.run(|s| samples.push(*s));
    let m = metrics(scenario, "test", seed, &samples);
    (samples, outcome, m)
}

#[test]
fn controlled_hover_without_noise_holds_within_a_millimetre_for_60_s() {
    let mut hover = Scenario::load("hover").unwrap();
    hover.control = Control::Pida;
    let (samples, outcome, _) = fly(&hover, &PidaGains::paper(), 1);
    assert_eq!(outcome, Outcome::Completed);
    assert_eq!(samples.len(), 60_001);
    for s in &samples {
        let d = (s.truth.position() - samples[0].truth.position()).norm();
        assert!(d < 1e-3, "moved {d} m at t = {}", s.t);
    }
}

#[test]
fn the_controller_keeps_the_disturbed_attitude_bounded_where_it_diverges_without() {
    let open = Scenario::load("disturbance").unwrap();
    let mut closed = open.clone();
    closed.control = Control::Pida;
    let max_roll = |samples: &[Sample]| {
        samples
            .iter()
            .map(|s| s.truth.euler()[0].abs())
            .fold(0.0, f64::max)
    };
    for seed in 1..=3 {
        let (a, _, _) = fly(&open, &PidaGains::paper(), seed);
        let (b, outcome, _) = fly(&closed, &PidaGains::paper(), seed);
        assert_eq!(outcome, Outcome::Completed);
        let (open_roll, closed_roll) = (max_roll(&a), max_roll(&b));
        assert!(
            open_roll > 5f64.to_radians(),
            "seed {seed}: open loop reached only {open_roll} rad"
        );
        assert!(
            closed_roll < 1f64.to_radians(),
            "seed {seed}: closed loop reached {closed_roll} rad"
        );
    }
}

fn settled(m: &RunMetrics, channel: &str) -> (f64, f64) {
    let c = m.channels.iter().find(|c| c.channel == channel).unwrap();
    (
        c.settling_time
            .unwrap_or_else(|| panic!("{channel} did not settle: {c:?}")),
        c.settling_bound.unwrap(),
    )
}

#[test]
fn the_noise_free_step_settles_in_every_channel_no_faster_than_physics_allows() {
    let mut step = Scenario::load("step").unwrap();
    step.environment.sensor_noise = false;
    step.environment.roll_disturbance = false;
    let (_, outcome, m) = fly(&step, &PidaGains::paper(), 1);
    assert_eq!(outcome, Outcome::Completed);
    for ch in ["roll", "pitch", "yaw", "altitude"] {
        let (ts, bound) = settled(&m, ch);
        assert!(
            ts >= bound,
            "{ch} settled in {ts} s, faster than the bang-bang bound {bound} s"
        );
    }
    let roll = &m.channels[0];
    assert!(roll.overshoot_pct.unwrap() < 10.0, "{roll:?}");
}

#[test]
fn the_noisy_step_settles_in_roll_pitch_and_altitude_and_moves_yaw() {
    let step = Scenario::load("step").unwrap();
    let (samples, outcome, m) = fly(&step, &PidaGains::paper(), 1);
    assert_eq!(outcome, Outcome::Completed);
    for ch in ["roll", "pitch", "altitude"] {
        settled(&m, ch);
    }
    // Yaw has 2.4e-4 N·m of authority against a noise gain of 1.7e5 N·m/rad (see plant::Params):
    // without an estimator it creeps; it must still go most of the way.
    let yaw_end = samples.last().unwrap().truth.euler()[2];
    assert!(
        yaw_end > 0.5 * 30f64.to_radians(),
        "yaw reached only {yaw_end} rad"
    );
}

#[test]
fn the_spiral_is_tracked_with_a_bounded_position_error() {
    let spiral = Scenario::load("spiral").unwrap();
    let (samples, outcome, m) = fly(&spiral, &PidaGains::paper(), 1);
    assert_eq!(outcome, Outcome::Completed);
    let rmse = m.position_rmse.unwrap();
    assert!(rmse < 0.3, "position RMSE {rmse} m");
    assert!(m.position_max_error.unwrap() < 1.5);
    let last = samples.last().unwrap();
    assert!(
        (last.truth.altitude() - last.setpoint.altitude).abs() < 0.5,
        "altitude lost on the spiral"
    );
}

#[test]
fn the_same_seed_gives_bit_identical_runs_and_another_seed_does_not() {
    let step = Scenario::load("step").unwrap();
    let (a, _, _) = fly(&step, &PidaGains::paper(), 7);
    let (b, _, _) = fly(&step, &PidaGains::paper(), 7);
    let (c, _, _) = fly(&step, &PidaGains::paper(), 8);
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn the_shipped_kp_values_are_what_the_documented_search_finds() {
    let params = Params::default();
    for (gains, mode) in [
        (PidaGains::paper(), DerivativeOn::Measurement),
        (PidaGains::paper_literal(), DerivativeOn::Error),
    ] {
        assert_eq!(gains.derivative_on, mode);
        for (name, axis, channel, size) in sim::axis::paper_axes(&params, &gains) {
            let (kp, _) = sim::axis::choose_kp(&axis, channel, mode, size, (0.01, 1000.0));
            assert!(
                (kp - channel.kp).abs() <= 0.01 * channel.kp,
                "{mode:?} {name}: shipped kp {} but the search finds {kp}",
                channel.kp
            );
        }
    }
}

#[test]
fn in_the_noisy_step_pida_gf_flies_with_less_attitude_jitter_than_raw_measurements() {
    use sim::EstimatorKind;
    let step = Scenario::load("step").unwrap();
    let g = PidaGains::paper();
    let run = |k: EstimatorKind| {
        let mut ep = Episode::with_estimator(&step, &g, 1, k).unwrap();
        let mut samples = Vec::new();
        assert_eq!(ep.run(|s| samples.push(*s)), Outcome::Completed);
        (metrics(&step, k.name(), 1, &samples), samples)
    };
    let (raw, _) = run(EstimatorKind::None);
    let (gf, gf_samples) = run(EstimatorKind::Gf);
    for c in 0..2 {
        let (a, b) = (raw.channels[c].jitter, gf.channels[c].jitter);
        assert!(
            b < 0.7 * a,
            "{}: jitter with GF {b} vs raw {a}",
            raw.channels[c].channel
        );
    }
    // The GF's attitude estimate is better than the raw sensor (3e-4 rad).
    let phi = gf.estimation_rmse.iter().find(|(n, _)| n == "phi").unwrap().1;
    assert!(phi < 2.5e-4, "GF roll RMSE {phi}");
    // With the GF in the loop roll and pitch still settle.
    for c in 0..2 {
        assert!(gf.channels[c].settling_time.is_some(), "{:?}", gf.channels[c]);
    }
    // Same seed, same estimates.
    let (_, again) = run(EstimatorKind::Gf);
    assert_eq!(gf_samples, again);
}

#[test]
fn every_estimator_flies_the_noisy_step_without_losing_the_vehicle() {
    use sim::EstimatorKind;
    let step = Scenario::load("step").unwrap();
    let g = PidaGains::paper();
    for k in EstimatorKind::ALL {
        let mut ep = Episode::with_estimator(&step, &g, 2, k).unwrap();
        let mut last = None;
        assert_eq!(ep.run(|s| last = Some(*s)), Outcome::Completed, "{}", k.name());
        let s = last.unwrap();
        // Roll and pitch end at their commands within a degree, altitude within 2 m.
        assert!(
            (s.truth.euler()[0] - (-5f64).to_radians()).abs() < 1f64.to_radians(),
            "{}",
            k.name()
        );
        assert!(
            (s.truth.euler()[1] - 10f64.to_radians()).abs() < 1f64.to_radians(),
            "{}",
            k.name()
        );
        assert!(
            (s.truth.altitude() - 20.0).abs() < 2.0,
            "{}: altitude {}",
            k.name(),
            s.truth.altitude()
        );
    }
}

#[test]
fn the_tuning_objective_penalises_an_unstable_gain_set() {
    use sim::tuning::{Bounds, DEFAULT_BOUNDS, TuningProblem};
    let step = Scenario::load("step").unwrap();
    let p = TuningProblem {
        scenario: step,
        extra: Vec::new(),
        weights: sim::tuning::Weights::default(),
        base: PidaGains::paper().into(),
        bounds: Bounds::from_toml_str(DEFAULT_BOUNDS, "bounds").unwrap(),
        kind: tuner::objective::ObjectiveKind::Paper,
        estimator: sim::EstimatorKind::None,
    };
    let good = p.cost(&PidaGains::paper().into(), 1);
    let mut bad = PidaGains::paper();
    bad.roll.kd = 0.0;
    bad.roll.ka = 0.0;
    let unstable = p.cost(&bad.into(), 1);
    assert!(
        unstable >= good + tuner::objective::UNSETTLED_PENALTY,
        "unstable {unstable}, paper {good}"
    );
    // The shipped bounds hold the shipped gains.
    let (lo, hi) = p.bounds.vectors();
    for ((v, l), h) in sim::tuning::to_vector(&PidaGains::paper())
        .iter()
        .zip(&lo)
        .zip(&hi)
    {
        assert!(v >= l && v <= h);
    }
}

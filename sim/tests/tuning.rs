//! SDSA on the quadcopter: tuning the step experiment from the paper's gains.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use controller::PidaGains;
use scenario::Scenario;
use sim::tuning::{Bounds, DEFAULT_BOUNDS, TuningProblem, from_vector, to_vector};
use sim::{Episode, EstimatorKind};
use tuner::objective::ObjectiveKind;
use tuner::{Sdsa, SdsaConfig};

#[test]
fn tuning_the_step_lowers_the_objective_and_meets_the_roll_and_pitch_targets() {
    let step = Scenario::load("step").unwrap();
    let p = TuningProblem {
        scenario: step.clone(),
        extra: Vec::new(),
        // The one-sided form of the paper's objective (overshoot below 5 % is free, which is what the
        // assertions below ask for), without the saturation term.
        weights: sim::tuning::Weights {
            saturation: 0.0,
            ..sim::tuning::Weights::default()
        },
        base: PidaGains::paper().into(),
        bounds: Bounds::from_toml_str(DEFAULT_BOUNDS, "bounds").unwrap(),
        kind: ObjectiveKind::OneSided,
        estimator: EstimatorKind::None,
    };
    let x0 = to_vector(&PidaGains::paper());
    let mut s = Sdsa::new(
        &p,
        SdsaConfig {
            max_iterations: 40,
            ..SdsaConfig::default()
        },
        Some(&x0),
        1,
    );
    s.run(&p, |_| {}, || false);
    let tuned = from_vector(&PidaGains::paper(), s.best().0);
    let (before, after) = (
        p.cost(&PidaGains::paper().into(), step.seed),
        p.cost(&tuned.clone().into(), step.seed),
    );
    assert!(after < before, "objective {before} -> {after}");
    let mut ep = Episode::new(&step, &tuned, step.seed).unwrap();
    let mut samples = Vec::new();
    ep.run(|x| samples.push(*x));
    let m = sim::report::metrics(&step, "tuned", step.seed, &samples);
    for c in &m.channels[..2] {
        let (os, ts) = (c.overshoot_pct.unwrap(), c.settling_time.unwrap());
        assert!(
            os <= 5.0 && ts <= 2.0,
            "{}: overshoot {os} %, settling {ts} s",
            c.channel
        );
    }
    // Yaw and altitude: what the actuators allow, reported against the bang-bang bound.
    for c in &m.channels[2..] {
        if let (Some(ts), Some(b)) = (c.settling_time, c.settling_bound) {
            assert!(ts >= b, "{} settled faster than physics allows", c.channel);
        }
    }
}

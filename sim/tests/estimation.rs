//! The estimators in the loop, read against the true states and their own stated σ: the targets
//! that make an estimator fit to fly on (consistency, accuracy, latency, parameters, model error).
//! Each assertion can fail: the previous GF had a diagonal NEES of 2.8e4 and lost the altitude at
//! a 0.5 % mass error; the previous EKF lagged a 20 ms latency by 20 ms.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use controller::ControllerGains;
use scenario::Scenario;
use sim::EstimatorKind;
use sim::estimation::{EstimatorFlight, fly};

fn pida_tuned() -> ControllerGains {
    ControllerGains::from_toml_str(
        include_str!("../../gains/pida-tuned.toml"),
        "gains/pida-tuned.toml",
    )
    .unwrap()
}

fn flight(scenario: &Scenario, kind: EstimatorKind, seed: u64) -> EstimatorFlight {
    let f = fly(scenario, &pida_tuned(), kind, seed).unwrap();
    assert!(
        f.held,
        "{} with {} (seed {seed}) lost the vehicle: {f:?}",
        scenario.name,
        kind.name()
    );
    f
}

/// The plant `pct` % heavier than the model.
fn mass_error(name: &str, pct: f64) -> Scenario {
    let mut sc = Scenario::load(name).unwrap();
    let m = sc.model_params().mass;
    sc.model.mass = Some(m);
    sc.plant.mass = m * (1.0 + pct / 100.0);
    sc
}

#[test]
fn the_ekf_is_consistent_and_accurate_on_step_and_spiral() {
    for name in ["step", "spiral"] {
        let sc = Scenario::load(name).unwrap();
        for seed in 1..=3 {
            let f = flight(&sc, EstimatorKind::Ekf, seed);
            let c = &f.consistency;
            let nees = c.nees.unwrap();
            // Honest σ: a time-averaged NEES between half and twice its dimension, every state's
            // (error/σ)² within 0.3–3, issue 28's band (a filter claiming 3× too little spread reads 9).
            assert!((6.0..24.0).contains(&nees), "{name} seed {seed}: NEES {nees}");
            for (i, v) in c.normalised.unwrap().iter().enumerate() {
                assert!((0.3..3.0).contains(v), "{name} seed {seed}: state {i} (e/σ)² {v}");
            }
            // Accuracy: altitude and roll well below the sensors' 5 mm and 3e-4 rad.
            assert!(
                c.rmse[2] < 5e-4,
                "{name} seed {seed}: altitude RMSE {}",
                c.rmse[2]
            );
            assert!(c.rmse[6] < 4e-5, "{name} seed {seed}: roll RMSE {}", c.rmse[6]);
            assert_eq!(
                f.diverged,
                Some(0.0),
                "{name} seed {seed}: a healthy flight flagged"
            );
        }
    }
}

#[test]
fn the_ekf_fuses_late_samples_at_their_stamp() {
    let base = Scenario::load("step").unwrap();
    let on_time = flight(&base, EstimatorKind::Ekf, 1);
    for ms in [20u32, 50, 100] {
        let mut sc = base.clone();
        sc.plant.latency_periods = ms;
        let f = flight(&sc, EstimatorKind::Ekf, 1);
        // No lag of the latency's size (the previous EKF's was the latency); what is left is the
        // roll disturbance of the last L ms, which no sample has told yet.
        assert!(f.roll_lag.abs() <= 0.004 + 1e-12, "{ms} ms: lag {} s", f.roll_lag);
        if ms == 20 {
            assert!(f.roll_lag.abs() <= 0.001 + 1e-12, "20 ms: lag {} s", f.roll_lag);
        }
        // The mixer saturates no longer than without latency (39.9 s of 40 at 20 ms before).
        assert!(
            f.saturated <= on_time.saturated + 0.02,
            "{ms} ms: saturated {} s",
            f.saturated
        );
        // And the present's σ stay honest.
        let nees = f.consistency.nees.unwrap();
        assert!(nees < 24.0, "{ms} ms: NEES {nees}");
    }
}

/// What is left of the lag at 100 ms is the roll disturbance, no estimator's: with it off, the
/// delayed EKF's roll estimate has no lag (0 ± 1 ms) and an error near the on-time filter's with
/// every controller of the line-up. With it on, the shift that fits best is 19–20 ms behind the
/// cascade and SE(3) laws (4 ms behind PIDA): the last 100 ms of a white torque, which no sample
/// has told yet, is not predictable from anything the filter has, and the stiff laws answer the
/// told part of it quickly, so the best fit leans on the past.
#[test]
fn at_100_ms_of_latency_the_ekf_has_no_lag_but_the_untold_disturbance() {
    for file in ["pida-tuned", "cascade-tuned", "se3-tuned"] {
        let path = format!("{}/../gains/{file}.toml", env!("CARGO_MANIFEST_DIR"));
        let gains = ControllerGains::from_toml_str(&std::fs::read_to_string(&path).unwrap(), &path).unwrap();
        let mut sc = Scenario::load("step").unwrap();
        sc.plant.latency_periods = 100;
        sc.environment.roll_disturbance = false;
        let f = fly(&sc, &gains, EstimatorKind::Ekf, 1).unwrap();
        assert!(f.held, "{file}: lost the vehicle");
        assert!(f.roll_lag.abs() <= 0.001 + 1e-12, "{file}: lag {} s", f.roll_lag);
        // On time with the disturbance: 3.3e-5 rad; measured here 7.6e-5 (a late sample's noise
        // is brought forward through 100 ms of the model); with the disturbance 1.8e-3.
        assert!(
            f.consistency.rmse[6] < 1e-4,
            "{file}: roll RMSE {}",
            f.consistency.rmse[6]
        );
    }
}

#[test]
fn ekf_params_finds_the_mass_and_leaves_a_correct_one_alone() {
    // The 15 % payload: within 1 % by 2 s, within 0.2 % over the last half.
    let f = flight(
        &Scenario::load("step-payload").unwrap(),
        EstimatorKind::EkfParams,
        1,
    );
    let plant = 0.92;
    let at2 = f.mass_at_2s.unwrap();
    assert!((at2 / plant - 1.0).abs() < 0.01, "mass at 2 s {at2}");
    let (_, late) = f.mass.unwrap();
    assert!(
        (late / plant - 1.0).abs() < 0.002,
        "mass over the last half {late}"
    );
    // Correctly modelled airframes: the estimate stays within 0.2 % of 0.8 kg.
    for name in ["step", "spiral"] {
        for seed in 1..=3 {
            let f = flight(&Scenario::load(name).unwrap(), EstimatorKind::EkfParams, seed);
            let (_, late) = f.mass.unwrap();
            assert!(
                (late / 0.8 - 1.0).abs() < 0.002,
                "{name} seed {seed}: mass {late}"
            );
        }
    }
}

#[test]
fn the_gf_is_consistent_estimates_velocity_and_holds_a_5_percent_mass_error() {
    let sc = Scenario::load("step").unwrap();
    let gf = flight(&sc, EstimatorKind::Gf, 1);
    let ekf = flight(&sc, EstimatorKind::Ekf, 1);
    let nees = gf.consistency.nees.unwrap();
    assert!(nees <= 24.0, "GF diagonal NEES {nees} (2.8e4 before)");
    let vel = |f: &EstimatorFlight| {
        let e = &f.consistency.rmse;
        (e[3].powi(2) + e[4].powi(2) + e[5].powi(2)).sqrt()
    };
    assert!(
        vel(&gf) <= 2.0 * vel(&ekf),
        "GF velocity RMSE {} vs EKF {}",
        vel(&gf),
        vel(&ekf)
    );
    // Roll rate better than the raw gyro's 3e-3 rad/s.
    assert!(
        gf.consistency.rmse[9] < 3e-3,
        "GF roll-rate RMSE {}",
        gf.consistency.rmse[9]
    );
    // Model error: the previous GF lost the altitude at +0.5 %; this one holds +5 % (the flight
    // held, the altitude estimate within centimetres) and says it is out of its band.
    for pct in [0.5, 5.0] {
        let f = flight(&mass_error("step", pct), EstimatorKind::Gf, 1);
        assert!(
            f.consistency.rmse[2] < 0.05,
            "+{pct} %: altitude RMSE {}",
            f.consistency.rmse[2]
        );
    }
}

#[test]
fn gf_params_holds_every_flight_on_correct_and_wrong_airframes() {
    for name in ["step", "spiral", "step-payload", "step_dropout"] {
        let f = flight(&Scenario::load(name).unwrap(), EstimatorKind::GfParams, 1);
        // Before: 30.7 m (step) and 137 m (spiral) of altitude error on correct airframes.
        assert!(
            f.consistency.rmse[2] < 0.05,
            "{name}: altitude RMSE {}",
            f.consistency.rmse[2]
        );
    }
}

#[test]
fn a_diverging_estimator_says_so() {
    // The GF and the PF on a 15 % payload they do not know of (neither has a mass state) fly on a
    // model that is wrong; their flags must rise, and stay down on the correctly modelled flight.
    // The PF watched nothing before (a flight 600 m off in altitude said nothing).
    for kind in [EstimatorKind::Gf, EstimatorKind::Pf] {
        let f = fly(&mass_error("step", 15.0), &pida_tuned(), kind, 1).unwrap();
        assert!(
            f.diverged.unwrap() > 1.0,
            "{} at +15 %: flagged {:?} s",
            kind.name(),
            f.diverged
        );
        let healthy = fly(&Scenario::load("step").unwrap(), &pida_tuned(), kind, 1).unwrap();
        assert_eq!(
            healthy.diverged,
            Some(0.0),
            "a healthy {} flight flagged",
            kind.name()
        );
    }
}

/// A start the estimators are wrong about (`[model.initial]`, what a campaign's `initial_*`
/// offsets write): each filter begins from the believed start, not from the truth (its first
/// estimate, after fusing one noisy sample, lies between the two, where a filter told the truth
/// starts at the truth), and the filters that fuse the position sensor find the vehicle within
/// seconds.
#[test]
fn the_filters_start_where_they_are_told_and_find_the_true_start() {
    let mut told = Scenario::load("hold-noise").unwrap();
    told.duration = 6.0;
    told.initial.position[0] += 1.5;
    let mut wrong = told.clone();
    wrong.model.initial = Some(Scenario::load("hold-noise").unwrap().initial);
    let (truth, believed) = (wrong.initial_state().x[0], wrong.believed_initial_state().x[0]);
    assert_eq!(truth, believed + 1.5);
    let gains = pida_tuned();
    let fly = |sc: &Scenario, kind| {
        let mut ep = sim::Episode::flying(sc, &gains, 3, kind).unwrap();
        let mut samples = Vec::new();
        assert_eq!(ep.run(|s| samples.push(*s)), sim::Outcome::Completed);
        samples
    };
    for kind in [EstimatorKind::Ekf, EstimatorKind::Gf] {
        let (a, b) = (fly(&told, kind), fly(&wrong, kind));
        let name = kind.name();
        assert_eq!(a[0].truth.x, b[0].truth.x, "{name}: the same vehicle");
        let x0 = b[0].estimate.x[0];
        assert!(
            (a[0].estimate.x[0] - truth).abs() < 0.05,
            "{name}: told the truth, it starts at {} (truth {truth})",
            a[0].estimate.x[0]
        );
        assert!(
            x0 > believed && x0 < truth - 0.05,
            "{name}: its first estimate {x0} is not between the believed start {believed} and the truth {truth}"
        );
        let worst = b
            .iter()
            .filter(|s| s.t >= 4.0)
            .fold(0.0_f64, |m, s| m.max((s.estimate.x[0] - s.truth.x[0]).abs()));
        assert!(worst < 0.2, "{name}: still {worst} m off the truth after 4 s");
    }
}

//! Replay conformance: every estimator run offline on the same recorded flights, read against the
//! recorded truth and its own stated σ. The flights are recorded with the controller on the raw
//! measurements (the pass-through estimator), so they are the same for every estimator under test
//! and no controller can mask an estimator's error (in the loop, a filter's error moves the
//! vehicle and so the truth it is compared with). Recorded from a seed, the plant being
//! bit-reproducible: the same recording on every machine.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use controller::ControllerGains;
use plant::state::{P, PHI, U, V, W, X, Y, Z};
use scenario::Scenario;
use sim::consistency::{Consistency, ConsistencyReport};
use sim::{Episode, EstimatorComponent, EstimatorKind, EstimatorSlot, Sample};

/// A recorded flight: each step's sample (truth and measurement) and the thrust the plant applied
/// over the step before it (what an estimator is given with the measurement).
struct Recording {
    scenario: Scenario,
    seed: u64,
    steps: Vec<(Sample, [f64; 4])>,
}

fn record(scenario: Scenario, seed: u64) -> Recording {
    let gains =
        ControllerGains::from_toml_str(include_str!("../../gains/pida-tuned.toml"), "pida-tuned").unwrap();
    let mut ep = Episode::flying(&scenario, &gains, seed, EstimatorKind::None).unwrap();
    let mut steps = Vec::new();
    for _ in 0..scenario.steps() {
        let applied = ep.plant().applied_thrust();
        let (s, result) = ep.step();
        result.unwrap();
        steps.push((s, applied));
    }
    Recording {
        scenario,
        seed,
        steps,
    }
}

/// What a replay says of an estimator.
struct Replayed {
    report: ConsistencyReport,
    max_altitude_error: f64,
    max_position_error: f64,
}

fn replay(rec: &Recording, kind: EstimatorKind) -> Replayed {
    let mut est = EstimatorSlot::new(&rec.scenario, rec.seed, kind);
    let mut c = Consistency::new(1.0);
    let (mut max_alt, mut max_pos) = (0.0_f64, 0.0_f64);
    for (s, applied) in &rec.steps {
        let estimate = est.estimate(s.k, &s.measurement, applied);
        let sample = Sample {
            estimate,
            sigma: est.sigma(),
            ..*s
        };
        c.push(&sample);
        let (e, t) = (&sample.estimate.x, &sample.truth.x);
        max_alt = max_alt.max((sample.estimate.altitude() - sample.truth.altitude()).abs());
        max_pos = max_pos.max((e[X] - t[X]).hypot(e[Y] - t[Y]));
    }
    Replayed {
        report: c.report(),
        max_altitude_error: max_alt,
        max_position_error: max_pos,
    }
}

fn velocity_rmse(r: &ConsistencyReport) -> f64 {
    (r.rmse[U].powi(2) + r.rmse[V].powi(2) + r.rmse[W].powi(2)).sqrt()
}

/// The default EKF and the GF on the recorded step and spiral, seed 1: per-state accuracy and the
/// consistency of their σ. Bounds: the estimator issue's targets where it sets one (EKF altitude
/// ≤ 5e-4 m, roll ≤ 4e-5 rad; GF NEES ≤ 24, velocity ≤ 2× the EKF's, roll rate below the raw
/// gyro's 3e-3 rad/s); NEES within [6, 24] for the EKF (12 when every σ is exact; ours are about
/// √2 too large on the channels the plant drives with no noise, the price of a process-noise
/// margin, as `estimator/tests/consistency.rs` derives: in the loop 8.2–8.8).
#[test]
fn replayed_on_recorded_flights_the_ekf_and_the_gf_are_accurate_and_consistent() {
    for name in ["step", "spiral"] {
        let rec = record(Scenario::load(name).unwrap(), 1);
        let ekf = replay(&rec, EstimatorKind::Ekf);
        let gf = replay(&rec, EstimatorKind::Gf);
        let (e, g) = (&ekf.report, &gf.report);
        let (en, gn) = (e.nees.unwrap(), g.nees.unwrap());
        eprintln!(
            "{name}: ekf altitude {:.2e} m, roll {:.2e} rad, velocity {:.2e} m/s, p {:.2e} rad/s, NEES {en:.1}, (e/σ)² {:.2}–{:.2}",
            e.rmse[Z],
            e.rmse[PHI],
            velocity_rmse(e),
            e.rmse[P],
            e.normalised.unwrap().iter().fold(f64::INFINITY, |m, v| m.min(*v)),
            e.normalised.unwrap().iter().fold(0.0_f64, |m, v| m.max(*v)),
        );
        eprintln!(
            "{name}: gf altitude {:.2e} m, roll {:.2e} rad, velocity {:.2e} m/s, p {:.2e} rad/s, NEES {gn:.1}",
            g.rmse[Z],
            g.rmse[PHI],
            velocity_rmse(g),
            g.rmse[P],
        );
        eprintln!("{name}: ekf (e/σ)² per state {:.2?}", e.normalised.unwrap());
        eprintln!("{name}: gf (e/σ)² per state {:.2?}", g.normalised.unwrap());
        assert!(e.rmse[Z] <= 5e-4, "{name}: ekf altitude {}", e.rmse[Z]);
        assert!(e.rmse[PHI] <= 4e-5, "{name}: ekf roll {}", e.rmse[PHI]);
        assert!((6.0..=24.0).contains(&en), "{name}: ekf NEES {en}");
        assert!(gn <= 24.0, "{name}: gf NEES {gn}");
        assert!(
            velocity_rmse(g) <= 2.0 * velocity_rmse(e),
            "{name}: gf velocity {} against the ekf's {}",
            velocity_rmse(g),
            velocity_rmse(e)
        );
        assert!(
            g.rmse[P] < 3.0e-3,
            "{name}: gf roll rate {} not below the gyro's",
            g.rmse[P]
        );
    }
}

/// The plant heavier than every estimator's model by 0.5, 1, 2 and 5 %, recorded on the step: each
/// filter keeps lock (its altitude and position estimates within 0.5 m of the truth all the way,
/// the in-loop rule of `pida bench estimators`) and its NEES stays below 2,000 (a lost filter's
/// runs to 1e4 and beyond; the plain GF with the 15 % payload in the loop: 1.5e4). The GF this one
/// replaced lost the altitude at 0.5 %. Measured (seed 1): the EKFs estimate the mass as a state,
/// altitude within 7 mm and NEES 8.6 at every error; the GF 2.3–8.0 cm, gf-params 4.1–4.7 cm.
/// The filters that estimate the mass (ekf, ekf-params, gf-params) also keep honest σ: NEES ≤ 24
/// at every error (measured 8.6 and 11.4–11.5). KNOWN SHORTFALL, tracked in issue 28: the plain
/// GF's σ do not follow a model error it has no state for (NEES 334 at +0.5 %, 1,330 at +5 %),
/// although it holds lock.
#[test]
fn replayed_with_the_plant_heavier_than_the_model_every_filter_keeps_lock() {
    // The four mass errors are independent flights and replays: side by side, on every core.
    std::thread::scope(|s| {
        for pct in [0.5, 1.0, 2.0, 5.0] {
            s.spawn(move || keeps_lock_with_the_plant_heavier_by(pct));
        }
    });
}

fn keeps_lock_with_the_plant_heavier_by(pct: f64) {
    {
        let mut sc = Scenario::load("step").unwrap();
        let m = sc.model_params().mass;
        sc.model.mass = Some(m);
        sc.plant.mass = m * (1.0 + pct / 100.0);
        let rec = record(sc, 1);
        for kind in [
            EstimatorKind::Ekf,
            EstimatorKind::EkfParams,
            EstimatorKind::Gf,
            EstimatorKind::GfParams,
        ] {
            let r = replay(&rec, kind);
            let nees = r.report.nees.unwrap_or(f64::NAN);
            eprintln!(
                "+{pct} %: {} max altitude error {:.3} m, position {:.3} m, NEES {nees:.1}",
                kind.name(),
                r.max_altitude_error,
                r.max_position_error
            );
            assert!(
                r.max_altitude_error < 0.5 && r.max_position_error < 0.5,
                "+{pct} %: {} lost lock: altitude {} m, position {} m",
                kind.name(),
                r.max_altitude_error,
                r.max_position_error
            );
            assert!(nees <= 2000.0, "+{pct} %: {} NEES {nees}", kind.name());
            // The filters that estimate the mass also state honest σ whatever the error.
            if kind != EstimatorKind::Gf {
                assert!(nees <= 24.0, "+{pct} %: {} NEES {nees}", kind.name());
            }
        }
    }
}

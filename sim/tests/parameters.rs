//! The GF's parameter estimation in the loop (the paper's "integrated estimation of the observed
//! states and parameters"): on `step-payload` the plant is 15 % heavier than the model everyone is
//! built with; `gf-params` must find the mass within 2 % and its controller, which takes the
//! estimate, must hold the altitude better than with the plain GF.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use controller::{ControllerGains, PidaGains};
use scenario::Scenario;
use sim::{Episode, EstimatorKind, Sample, report};

fn fly(sc: &Scenario, kind: EstimatorKind) -> Vec<Sample> {
    let mut e = Episode::flying(sc, &ControllerGains::Pida(PidaGains::paper()), sc.seed, kind).unwrap();
    let mut samples = Vec::new();
    e.run(|s| samples.push(*s));
    samples
}

#[test]
fn gf_params_finds_an_unmodelled_payload_and_the_altitude_error_falls() {
    let sc = Scenario::load("step-payload").unwrap();
    assert_eq!((sc.plant_params().mass, sc.model_params().mass), (0.92, 0.8));
    let with = fly(&sc, EstimatorKind::GfParams);
    let without = fly(&sc, EstimatorKind::Gf);
    assert!(
        without.iter().all(|s| s.parameters.is_none()),
        "the plain GF estimates no parameter"
    );
    // The estimate, from the model's 0.8 kg, towards the plant's 0.92 kg: its mean over the last
    // 20 s within 0.5 % and every value within 1 % (issue 28's target: 0.2 % after 20 s; measured
    // below, in the note).
    let late: Vec<f64> = with
        .iter()
        .filter(|s| s.t >= 20.0)
        .map(|s| s.parameters.unwrap().mass)
        .collect();
    let mean = late.iter().sum::<f64>() / late.len() as f64;
    let worst = late.iter().fold(0.0_f64, |m, x| m.max((x / 0.92 - 1.0).abs()));
    eprintln!(
        "step-payload: gf-params mass {mean:.4} kg over the last 20 s ({:+.2} %, worst {:.2} %)",
        (mean / 0.92 - 1.0) * 100.0,
        worst * 100.0
    );
    assert!(
        (mean / 0.92 - 1.0).abs() < 0.005,
        "mass estimate over the last 20 s {mean} kg"
    );
    assert!(
        worst < 0.01,
        "the mass estimate wandered {:.2} % from 0.92 kg",
        worst * 100.0
    );
    assert!(
        late.iter().all(|m| m.is_finite() && *m > 0.8),
        "the estimate left towards the payload"
    );
    // The plain GF holds this flight (its altitude estimate within 15 cm of the truth: 8.2 cm
    // measured; the GF this one replaced was 592 m off), so the comparison below is between two
    // flights that fly, not with a lost one.
    let est_alt = |samples: &[Sample]| {
        let e: Vec<f64> = samples
            .iter()
            .map(|s| s.estimate.altitude() - s.truth.altitude())
            .collect();
        (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt()
    };
    let (ea, eb) = (est_alt(&with), est_alt(&without));
    eprintln!("step-payload altitude estimate RMSE: gf-params {ea:.4} m, gf {eb:.4} m");
    assert!(eb < 0.15, "the plain GF lost the altitude: {eb} m");
    let ss = |samples: &[Sample]| report::metrics(&sc, "", sc.seed, samples).channels[3].steady_state_error;
    let (a, b) = (ss(&with), ss(&without));
    eprintln!("step-payload altitude steady-state error: gf-params {a:.4} m, gf {b:.4} m");
    assert!(
        a.abs() < 0.1 && a.abs() < b.abs(),
        "altitude steady-state error: gf-params {a} m, gf {b} m"
    );
}

/// What `gf-params` does on a correctly modelled airframe, flown on seed 1: mean and worst relative
/// mass error over the last 20 s, altitude estimate-vs-truth RMSE (m), and the altitude
/// steady-state error (m) of that flight and of the same flight with the EKF.
fn on_correct_model(name: &str) -> (f64, f64, f64, f64, f64) {
    let sc = Scenario::load(name).unwrap();
    assert_eq!(sc.plant_params().mass, sc.model_params().mass);
    let model = sc.model_params().mass;
    let with = fly(&sc, EstimatorKind::GfParams);
    let late: Vec<f64> = with
        .iter()
        .filter(|s| s.t >= 20.0)
        .map(|s| s.parameters.unwrap().mass)
        .collect();
    let mean = late.iter().sum::<f64>() / late.len() as f64 / model - 1.0;
    let worst = late.iter().fold(0.0_f64, |m, x| m.max((x / model - 1.0).abs()));
    let e: Vec<f64> = with
        .iter()
        .map(|s| s.estimate.altitude() - s.truth.altitude())
        .collect();
    let est_rmse = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
    let ss = |samples: &[Sample]| report::metrics(&sc, "", sc.seed, samples).channels[3].steady_state_error;
    let (ss_with, ss_ekf) = (ss(&with), ss(&fly(&sc, EstimatorKind::Ekf)));
    eprintln!(
        "{name}: gf-params mass {:+.2} % on average (worst {:.2} %), altitude estimate RMSE {est_rmse:.4} m, steady-state {ss_with:.4} m (with the EKF {ss_ekf:.4} m)",
        mean * 100.0,
        worst * 100.0
    );
    (mean, worst, est_rmse, ss_with, ss_ekf)
}

/// On correctly modelled airframes the parameter individuals do no harm: the flight held (altitude
/// estimate within 3 mm RMS of the truth: 0.8 / 0.7 mm measured, 4.8 mm before its GF's process
/// noise covered the mass estimate's error), the altitude steady-state error within 0.03 m of the
/// same flight with the EKF (the paper's gains leave 0.15 m on the climbing spiral whatever the
/// estimator: 0.157 m with none, 0.155 with the EKF and the GF), the mass within 0.2 % on average
/// (issue 28's target) and 1 % at worst. Before each gene was selected on its own output, the mass
/// sat +1.45 % / +2.38 % heavy (worst 2.8 % / 4.6 %); before the GF's redesign the step's altitude
/// estimate was 30.7 m off.
#[test]
fn gf_params_does_no_harm_on_correctly_modelled_airframes() {
    for name in ["step", "spiral"] {
        let (mean, worst, est_rmse, ss, ss_ekf) = on_correct_model(name);
        assert!(
            est_rmse < 0.003,
            "{name}: altitude estimate {est_rmse} m RMS from the truth"
        );
        assert!(
            ss.abs() <= ss_ekf.abs() + 0.03,
            "{name}: altitude steady-state error {ss} m, {ss_ekf} m with the EKF"
        );
        assert!(
            mean.abs() < 0.002,
            "{name}: mass {:+.2} % on average",
            mean * 100.0
        );
        assert!(worst < 0.01, "{name}: the mass wandered {:.2} %", worst * 100.0);
    }
}

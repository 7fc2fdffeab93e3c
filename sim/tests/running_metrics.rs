//! The metrics a flight accumulates while it flies ([`sim::report::Running`], which keeps no
//! sample) equal, to the bit, those computed at the end from every recorded sample with the slice
//! functions of `tuner::metrics` (independently tested against analytic responses), on real flights
//! of every kind of reference and estimator, and on the edge cases (no sample, one, two, a run cut
//! before its step settles); and they stay flat in memory over 10⁶ samples.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use controller::{ControllerGains, ControllerKind};
use scenario::{Reference, Scenario};
use sim::report::{CHANNELS, RunMetrics, Running, axis_accelerations};
use sim::{Episode, EstimatorKind, Outcome, Sample};
use tuner::metrics::{
    ChannelMetrics, jitter, overshoot_pct, rms, rms_diff, settling_bound, settling_time, steady_state_error,
};

/// The metrics of a whole record, from the slice functions (what a flight computed before it
/// streamed them).
fn from_slices(scenario: &Scenario, label: &str, seed: u64, samples: &[Sample]) -> RunMetrics {
    let params = scenario.plant_params();
    let response = |s: &Sample, c: usize| {
        if c < 3 {
            s.truth.euler()[c]
        } else {
            s.truth.altitude()
        }
    };
    let reference = |s: &Sample, c: usize| {
        if c < 3 {
            s.command
                .map_or(s.setpoint.attitude[c], |cmd| cmd.attitude_ref[c])
        } else {
            s.setpoint.altitude
        }
    };
    let t: Vec<f64> = samples.iter().map(|s| s.t).collect();
    let time_saturated = samples
        .iter()
        .filter(|s| s.command.is_some_and(|c| c.saturated))
        .count() as f64
        * scenario.period;
    let mut channels = Vec::new();
    for (c, name) in CHANNELS.iter().enumerate() {
        let y: Vec<f64> = samples.iter().map(|s| response(s, c)).collect();
        let r: Vec<f64> = samples.iter().map(|s| reference(s, c)).collect();
        let u: Vec<f64> = samples
            .iter()
            .map(|s| s.command.map_or(0.0, |cmd| cmd.wrench[c]))
            .collect();
        let (mut overshoot, mut settling, mut bound) = (None, None, None);
        if let Reference::Step {
            delay,
            roll_deg,
            pitch_deg,
            yaw_deg,
            altitude,
        } = scenario.reference
        {
            let y0 = y.first().copied().unwrap_or(0.0);
            let target = [
                roll_deg.to_radians(),
                pitch_deg.to_radians(),
                yaw_deg.to_radians(),
                altitude,
            ][c];
            let band = 0.02 * (target - y0).abs();
            overshoot = overshoot_pct(&t, &y, y0, target, delay);
            settling = settling_time(&t, &y, target, band, delay);
            let (a_go, a_stop) = axis_accelerations(&params, c, target - y0);
            bound = Some(settling_bound(target - y0, band, a_go, a_stop));
        }
        channels.push(ChannelMetrics {
            channel: name,
            overshoot_pct: overshoot,
            settling_time: settling,
            settling_bound: bound,
            settling_ratio: settling
                .zip(bound)
                .map(|(s, b)| if b > 0.0 { s / b } else { f64::INFINITY }),
            steady_state_error: steady_state_error(&t, &y, r.last().copied().unwrap_or(0.0), 1.0),
            rms_error: rms_diff(&r, &y),
            peak_effort: u.iter().fold(0.0_f64, |m, v| m.max(v.abs())),
            rms_effort: rms(&u),
            time_saturated,
            jitter: jitter(&y),
        });
    }
    let err: Vec<f64> = samples
        .iter()
        .filter_map(|s| {
            s.setpoint
                .position
                .map(|[n, e]| ((s.truth.x[0] - n).powi(2) + (s.truth.x[1] - e).powi(2)).sqrt())
        })
        .collect();
    let any_position = !err.is_empty();
    use plant::state::{P, PHI, PSI, Q, R, THETA, W};
    let est = |name: &str, f: &dyn Fn(&Sample) -> f64| {
        let v: Vec<f64> = samples.iter().map(f).collect();
        (name.to_owned(), rms(&v))
    };
    let mut consistency = sim::consistency::Consistency::new(1.0);
    for s in samples {
        consistency.push(s);
    }
    let period = samples.get(1).map_or(0.0, |s| s.t) - samples.first().map_or(0.0, |s| s.t);
    let watched = samples.iter().any(|s| s.health.is_some());
    let diverged = samples
        .iter()
        .filter(|s| s.health == Some(sim::Health::Diverged))
        .count();
    RunMetrics {
        scenario: scenario.name.clone(),
        label: label.to_owned(),
        seed,
        duration: samples.last().map_or(0.0, |s| s.t),
        channels,
        position_rmse: any_position.then(|| rms(&err)),
        position_max_error: any_position.then(|| err.iter().fold(0.0_f64, |m, v| m.max(*v))),
        estimation_rmse: vec![
            est("phi", &|s| s.estimate.x[PHI] - s.truth.x[PHI]),
            est("theta", &|s| s.estimate.x[THETA] - s.truth.x[THETA]),
            est("psi", &|s| s.estimate.x[PSI] - s.truth.x[PSI]),
            est("p", &|s| s.estimate.x[P] - s.truth.x[P]),
            est("q", &|s| s.estimate.x[Q] - s.truth.x[Q]),
            est("r", &|s| s.estimate.x[R] - s.truth.x[R]),
            est("altitude", &|s| s.estimate.altitude() - s.truth.altitude()),
            est("w", &|s| s.estimate.x[W] - s.truth.x[W]),
        ],
        estimator_us_per_update: None,
        estimator_nees: consistency.report().nees,
        estimator_diverged_s: watched.then_some(diverged as f64 * period),
    }
}

/// Every number of the metrics, bit for bit (Debug prints the shortest round-trip form, and tells
/// −0 from 0 and NaN from everything).
fn bits(m: &RunMetrics) -> String {
    format!("{m:?}")
}

fn streamed(scenario: &Scenario, samples: &[Sample]) -> RunMetrics {
    let mut r = Running::new(scenario);
    for s in samples {
        r.push(s);
    }
    assert_eq!(r.samples(), samples.len() as u64);
    r.metrics("x", 7)
}

fn record(scenario: &Scenario, kind: ControllerKind, estimator: EstimatorKind) -> Vec<Sample> {
    let gains = ControllerGains::shipped(kind);
    let mut ep = Episode::flying(scenario, &gains, scenario.seed, estimator).unwrap();
    let mut samples = Vec::new();
    assert_eq!(ep.run(|s| samples.push(*s)), Outcome::Completed);
    samples
}

#[test]
fn streamed_metrics_equal_the_slice_functions_to_the_bit_on_real_flights() {
    let cases = [
        ("step", ControllerKind::Pida, EstimatorKind::None),
        ("step", ControllerKind::Cascade, EstimatorKind::Ekf),
        ("step-payload", ControllerKind::Pida, EstimatorKind::GfParams),
        ("step_dropout", ControllerKind::Se3, EstimatorKind::Gf),
        ("spiral", ControllerKind::Se3, EstimatorKind::Ekf),
        ("hold-disturbance", ControllerKind::Cascade, EstimatorKind::Gf),
        ("disturbance", ControllerKind::Pida, EstimatorKind::None),
    ];
    for (name, kind, estimator) in cases {
        let mut sc = Scenario::load(name).unwrap();
        sc.duration = sc.duration.min(12.0);
        let samples = record(&sc, kind, estimator);
        let want = from_slices(&sc, "x", 7, &samples);
        assert!(
            want.channels.iter().any(|c| c.rms_error > 0.0),
            "{name}: a flight with nothing to measure proves nothing"
        );
        assert_eq!(
            bits(&streamed(&sc, &samples)),
            bits(&want),
            "{name} {kind:?} {estimator:?}"
        );
        // A record cut at any point (a run aborted before its step settled, within the first
        // second, at two samples, at one, at none) too.
        for cut in [samples.len() / 3, 1500, 700, 3, 2, 1, 0] {
            let part = &samples[..cut.min(samples.len())];
            assert_eq!(
                bits(&streamed(&sc, part)),
                bits(&from_slices(&sc, "x", 7, part)),
                "{name}: the first {cut} samples"
            );
        }
    }
}

#[test]
fn a_step_that_has_not_settled_is_reported_unsettled_by_both() {
    let mut sc = Scenario::load("step").unwrap();
    sc.duration = 12.0;
    let samples = record(&sc, ControllerKind::Pida, EstimatorKind::None);
    let Reference::Step { delay, .. } = sc.reference else {
        panic!("step is a step")
    };
    // Cut 0.1 s after the step: the response is still on its way.
    let cut = samples.iter().position(|s| s.t > delay + 0.1).unwrap();
    let m = streamed(&sc, &samples[..cut]);
    assert!(m.channels.iter().any(|c| c.settling_time.is_none()), "{m:?}");
    assert_eq!(bits(&m), bits(&from_slices(&sc, "x", 7, &samples[..cut])));
}

#[test]
fn the_running_metrics_do_not_grow_with_the_samples() {
    let mut sc = Scenario::load("spiral").unwrap();
    sc.duration = 5.0;
    let samples = record(&sc, ControllerKind::Cascade, EstimatorKind::Ekf);
    let mut running = Running::new(&sc);
    // Warm up over more than the steady-state window, then count what 10⁶ more samples allocate.
    for s in &samples {
        running.push(s);
    }
    let period = sc.period;
    let base = *samples.last().unwrap();
    let info = allocation_counter::measure(|| {
        for k in 0..1_000_000u64 {
            let mut s = samples[(k % samples.len() as u64) as usize];
            s.k = base.k + 1 + k;
            s.t = base.t + (k + 1) as f64 * period;
            running.push(&s);
        }
    });
    // The window keeps one second of responses (40 bytes a sample): at most a ring's doubling
    // beyond what the warm-up allocated; a vector of samples would be 583 MB.
    assert!(
        info.bytes_max < 1 << 20,
        "the running metrics held up to {} bytes more over 10⁶ samples",
        info.bytes_max
    );
    assert_eq!(running.samples(), samples.len() as u64 + 1_000_000);
}

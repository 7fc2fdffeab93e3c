//! The tuning objective on analytic responses.

use tuner::metrics::{overshoot_pct, settling_time};
use tuner::objective::{
    ChannelResult, DIVERGED_PENALTY, ObjectiveKind, SATURATION_PENALTY, UNSETTLED_PENALTY, channel_cost,
    itae, run_cost,
};

fn second_order(t: f64, zeta: f64, omega: f64) -> f64 {
    let wd = omega * (1.0 - zeta * zeta).sqrt();
    1.0 - (-zeta * omega * t).exp() * ((wd * t).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * t).sin())
}

#[test]
fn the_paper_objective_on_an_analytic_response_equals_the_hand_computed_value() {
    let (zeta, omega) = (0.5, 4.0);
    let t: Vec<f64> = (0..=20_000).map(|k| k as f64 * 1e-3).collect();
    let y: Vec<f64> = t.iter().map(|t| second_order(*t, zeta, omega)).collect();
    // By hand: overshoot e^(−ζπ/√(1−ζ²)) = 16.303 %; 2 % settling from a 1e-6 grid.
    let os = 100.0 * (-zeta * std::f64::consts::PI / (1.0f64 - zeta * zeta).sqrt()).exp();
    let fine: Vec<f64> = (0..=4_000_000).map(|k| k as f64 * 1e-6).collect();
    let last_out = fine
        .iter()
        .rposition(|t| (second_order(*t, zeta, omega) - 1.0).abs() > 0.02)
        .unwrap();
    let ts = fine[last_out + 1];
    let by_hand = (os - 5.0).powi(2) + (ts - 2.0).powi(2);
    let c = ChannelResult {
        overshoot_pct: overshoot_pct(&t, &y, 0.0, 1.0, 0.0).unwrap(),
        settling_time: settling_time(&t, &y, 1.0, 0.02, 0.0),
        itae: itae(&t, &y, 1.0, 0.0),
        target: 2.0,
    };
    let f = channel_cost(ObjectiveKind::Paper, &c, 20.0);
    assert!(
        (f - by_hand).abs() < 1e-2 * by_hand.max(1.0),
        "objective {f}, by hand {by_hand}"
    );
    // One-sided: an overshoot under 5 % costs nothing.
    let under = ChannelResult {
        overshoot_pct: 3.0,
        settling_time: Some(2.5),
        itae: 0.0,
        target: 2.0,
    };
    assert_eq!(channel_cost(ObjectiveKind::OneSided, &under, 20.0), 0.25);
    assert_eq!(channel_cost(ObjectiveKind::Paper, &under, 20.0), 4.0 + 0.25);
    // Targets: only what exceeds 5 % and the target costs, plus t_s/T.
    let slow = ChannelResult {
        overshoot_pct: 7.0,
        settling_time: Some(30.0),
        itae: 0.0,
        target: 25.0,
    };
    // 2 % over 5 %, 5 s over 25 s, plus 30/25.
    let f = channel_cost(ObjectiveKind::Targets, &slow, 40.0);
    assert!((f - (4.0 + 25.0 + 1.2)).abs() < 1e-12, "{f}");
    let f = channel_cost(ObjectiveKind::Targets, &under, 20.0);
    assert!((f - (0.25 + 1.25)).abs() < 1e-12, "{f}");
    // ITAE of a unit error held for T is T²/2.
    let flat = vec![0.0; t.len()];
    assert!((itae(&t, &flat, 1.0, 0.0) - 200.0).abs() < 1e-6);
}

#[test]
fn unsettled_diverged_and_saturated_runs_are_penalised() {
    let settled = ChannelResult {
        overshoot_pct: 5.0,
        settling_time: Some(2.0),
        itae: 0.0,
        target: 2.0,
    };
    let never = ChannelResult {
        overshoot_pct: 5.0,
        settling_time: None,
        itae: 0.0,
        target: 2.0,
    };
    assert_eq!(run_cost(ObjectiveKind::Paper, &[settled], 20.0, false, 0.0), 0.0);
    assert_eq!(
        run_cost(ObjectiveKind::Paper, &[never], 20.0, false, 0.0),
        UNSETTLED_PENALTY + 18.0 * 18.0
    );
    assert_eq!(
        run_cost(ObjectiveKind::Paper, &[settled], 20.0, true, 0.0),
        DIVERGED_PENALTY
    );
    assert_eq!(
        run_cost(ObjectiveKind::Paper, &[settled], 20.0, false, 0.9),
        SATURATION_PENALTY * 0.4
    );
}

//! Metrics on analytic responses.

use tuner::metrics::{bang_bang_time, jitter, overshoot_pct, settling_bound, settling_time};

/// Unit step response of ω²/(s² + 2ζωs + ω²).
fn second_order(t: f64, zeta: f64, omega: f64) -> f64 {
    let wd = omega * (1.0 - zeta * zeta).sqrt();
    1.0 - (-zeta * omega * t).exp() * ((wd * t).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * t).sin())
}

fn sampled(zeta: f64, omega: f64, h: f64, t_end: f64) -> (Vec<f64>, Vec<f64>) {
    let n = (t_end / h).round() as usize;
    let t: Vec<f64> = (0..=n).map(|k| k as f64 * h).collect();
    let y = t.iter().map(|t| second_order(*t, zeta, omega)).collect();
    (t, y)
}

#[test]
fn overshoot_and_settling_of_second_order_responses() {
    for (zeta, omega) in [(0.2, 3.0), (0.5, 2.0), (0.7, 5.0)] {
        let (t, y) = sampled(zeta, omega, 1e-3, 20.0);
        let want = 100.0 * (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
        let got = overshoot_pct(&t, &y, 0.0, 1.0, 0.0).unwrap();
        assert!(
            (got - want).abs() < 1e-3,
            "zeta {zeta}: overshoot {got} vs {want}"
        );
        // Reference settling time: the last exit from the 2 % band on a 1e-6 grid.
        let (tf, yf) = sampled(zeta, omega, 1e-6, 20.0);
        let last_out = (0..tf.len()).rev().find(|&i| (yf[i] - 1.0).abs() > 0.02).unwrap();
        let want_ts = tf[last_out + 1];
        let got_ts = settling_time(&t, &y, 1.0, 0.02, 0.0).unwrap();
        assert!(
            (got_ts - want_ts).abs() < 1e-3,
            "zeta {zeta}: settling {got_ts} vs {want_ts}"
        );
    }
}

#[test]
fn a_response_that_never_settles_has_no_settling_time() {
    let t: Vec<f64> = (0..1000).map(|k| k as f64 * 0.01).collect();
    let y: Vec<f64> = t.iter().map(|t| 1.0 + 0.5 * (3.0 * t).sin()).collect();
    assert_eq!(settling_time(&t, &y, 1.0, 0.02, 0.0), None);
    assert_eq!(
        overshoot_pct(&t, &y, 1.0, 1.0, 0.0),
        None,
        "a zero-size step has no overshoot"
    );
}

#[test]
fn the_bang_bang_bound_is_the_minimum_time_of_a_double_integrator() {
    // Symmetric: T = 2 sqrt(d / a).
    assert!((bang_bang_time(2.0, 0.5, 0.5) - 4.0).abs() < 1e-12);
    // Asymmetric altitude descent of 30 m: accelerate at g, brake at 4 F_max / m - g.
    let (g, up) = (9.81, 16.0 / 0.8 - 9.81);
    let t = bang_bang_time(30.0, g, up);
    let v = g * (t * up / (g + up));
    let d = v * v / (2.0 * g) + v * v / (2.0 * up);
    assert!((d - 30.0).abs() < 1e-9, "distance covered {d}");
    // The settling bound lies below the rest-to-rest time and above the time to reach the near edge
    // at full acceleration.
    let b = settling_bound(30.0, 0.6, g, up);
    assert!(
        b < bang_bang_time(30.0, g, up) && b > (2.0 * 29.4 / g).sqrt(),
        "{b}"
    );
}

#[test]
fn jitter_is_zero_for_straight_lines_and_grows_with_roughness() {
    let line: Vec<f64> = (0..100).map(|k| 3.0 * k as f64 + 1.0).collect();
    assert!(jitter(&line) < 1e-12);
    let rough: Vec<f64> = (0..100).map(|k| if k % 2 == 0 { 0.0 } else { 1.0 }).collect();
    assert!((jitter(&rough) - 2.0).abs() < 1e-12);
}

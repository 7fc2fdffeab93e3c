//! The PIDA channel against the continuous law, anti-windup, the mixer, and gains files.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use controller::{AntiWindup, ChannelGains, DerivativeOn, Mixer, Pida, PidaGains};
use plant::Params;

const G: ChannelGains = ChannelGains {
    kp: 2.0,
    ki: 0.7,
    kd: 0.5,
    ka: 0.05,
    tf: 0.05,
};

/// Continuous response of u = kp e + ki ∫e + kd sL e + ka (sL)² e to e = 1 (step) or e = t (ramp).
fn continuous(t: f64, ramp: bool) -> f64 {
    let a = 1.0 / G.tf;
    let ex = (-a * t).exp();
    if ramp {
        G.kp * t + G.ki * t * t / 2.0 + G.kd * (1.0 - ex) + G.ka * a * a * t * ex
    } else {
        G.kp + G.ki * t + G.kd * a * ex + G.ka * a * a * (1.0 - a * t) * ex
    }
}

fn max_error(h: f64, ramp: bool) -> f64 {
    let mut c2 = Pida::new(G, DerivativeOn::Error, AntiWindup::None);
    // Start the filter at rest on e = 0, then apply the input from t = 0.
    c2.restore(controller::ChannelState {
        started: true,
        ..Default::default()
    });
    let n = (1.0 / h).round() as usize;
    let mut worst: f64 = 0.0;
    for k in 0..=n {
        let t = k as f64 * h;
        let e = if ramp { t } else { 1.0 };
        let u = c2.update(e, 0.0, h).u;
        // The step's t = 0 sample sees the jump itself; compare from the first sample after it.
        if k > 0 || ramp {
            worst = worst.max((u - continuous(t, ramp)).abs() / continuous(t, ramp).abs().max(1.0));
        }
    }
    worst
}

#[test]
fn the_discrete_channel_matches_the_continuous_law() {
    // Step: exact at the samples (ZOH is exact for piecewise-constant input).
    for h in [1e-3, 1e-4] {
        let e = max_error(h, false);
        assert!(e < 1e-9, "step response error {e} at h = {h}");
    }
    // Ramp: O(h) and shrinking with h.
    let (e1, e2, e3) = (
        max_error(1e-3, true),
        max_error(5e-4, true),
        max_error(2.5e-4, true),
    );
    assert!(e1 < 2e-2, "ramp error {e1} at 1 ms");
    assert!(
        e2 < 0.6 * e1 && e3 < 0.6 * e2,
        "ramp error does not shrink with h: {e1} {e2} {e3}"
    );
}

#[test]
fn derivative_on_measurement_has_no_kick_on_a_reference_step() {
    let mut on_error = Pida::new(G, DerivativeOn::Error, AntiWindup::None);
    let mut on_meas = Pida::new(G, DerivativeOn::Measurement, AntiWindup::None);
    on_error.update(0.0, 0.0, 1e-3);
    on_meas.update(0.0, 0.0, 1e-3);
    let a = on_error.update(1.0, 0.0, 1e-3);
    let b = on_meas.update(1.0, 0.0, 1e-3);
    assert!(a.d > 1.0 && a.a > 1.0, "the literal law kicks: {a:?}");
    assert_eq!((b.d, b.a), (0.0, 0.0));
    assert_eq!(a.p, b.p);
}

/// A first-order plant ẏ = u − 2y − d with the actuator saturated at ±1, asked for y = 0.3. For 10 s a
/// load d = 1.5 makes that unreachable (y cannot pass −0.25); then the load goes and a wound-up
/// integrator carries y past 0.3.
fn windup_run(aw: AntiWindup) -> (f64, f64) {
    let g = ChannelGains {
        kp: 1.0,
        ki: 4.0,
        kd: 0.0,
        ka: 0.0,
        tf: 0.1,
    };
    let mut c = Pida::new(g, DerivativeOn::Measurement, aw);
    c.set_limits(-1.0, 1.0);
    let h = 1e-3;
    let mut y = 0.0;
    let (mut max_integral, mut overshoot): (f64, f64) = (0.0, 0.0);
    for k in 0..20_000 {
        let d = if k < 10_000 { 1.5 } else { 0.0 };
        let u = c.update(0.3, y, h).u;
        y += h * (u - 2.0 * y - d);
        max_integral = max_integral.max(c.snapshot().integral.abs());
        if k >= 10_000 {
            overshoot = overshoot.max(y - 0.3);
        }
    }
    (max_integral, overshoot)
}

#[test]
fn anti_windup_bounds_the_integrator_and_shrinks_the_recovery_overshoot() {
    let (i_none, os_none) = windup_run(AntiWindup::None);
    let (i_cond, os_cond) = windup_run(AntiWindup::Conditional);
    let (i_back, os_back) = windup_run(AntiWindup::BackCalculation { tt: 0.2 });
    assert!(
        i_none > 5.0 * i_cond && i_none > 5.0 * i_back,
        "integrals {i_none} {i_cond} {i_back}"
    );
    assert!(i_cond < 1.0 && i_back < 1.0);
    assert!(
        os_cond < 0.5 * os_none && os_back < 0.5 * os_none,
        "overshoot {os_none} {os_cond} {os_back}"
    );
}

#[test]
fn snapshot_and_restore_replay_a_channel() {
    let mut c = Pida::new(G, DerivativeOn::Measurement, AntiWindup::Conditional);
    for k in 0..100 {
        c.update(1.0, (k as f64 * 0.01).sin(), 1e-3);
    }
    let snap = c.snapshot();
    let a: Vec<f64> = (0..50).map(|k| c.update(1.0, k as f64 * 0.001, 1e-3).u).collect();
    c.restore(snap);
    let b: Vec<f64> = (0..50).map(|k| c.update(1.0, k as f64 * 0.001, 1e-3).u).collect();
    assert_eq!(a, b);
}

#[test]
fn mixing_then_unmixing_is_the_identity_inside_the_limits() {
    let p = Params::default();
    let m = Mixer::new(&p);
    for (roll, pitch, yaw, thrust) in [
        (0.1, -0.05, 1e-5, 7.8),
        (0.0, 0.0, 0.0, 7.848),
        (-0.2, 0.3, -5e-5, 9.0),
    ] {
        let mixed = m.mix(roll, pitch, yaw, thrust);
        assert!(!mixed.saturated);
        let w = m.wrench(&mixed.thrust);
        for (got, want) in w.iter().zip([roll, pitch, yaw, thrust]) {
            assert!((got - want).abs() < 1e-12 * want.abs().max(1.0), "{w:?}");
        }
    }
}

#[test]
fn under_saturation_the_mixer_keeps_the_roll_pitch_ratio_then_the_collective_then_yaw() {
    let p = Params::default();
    let m = Mixer::new(&p);
    // Far more roll and pitch torque than the rotors have: scaled together.
    let mixed = m.mix(3.0, -1.5, 0.0, 7.848);
    assert!(mixed.saturated && mixed.attitude_scale < 1.0);
    for f in mixed.thrust {
        assert!((0.0..=p.max_thrust).contains(&f));
    }
    let w = m.wrench(&mixed.thrust);
    assert!(
        (w[0] / w[1] - 3.0 / -1.5).abs() < 1e-9,
        "roll/pitch ratio changed: {w:?}"
    );
    // Attitude fits, yaw does not: attitude and collective kept whole, yaw cut to what is left.
    let mixed = m.mix(0.4, 0.0, 1.0, 7.848);
    assert_eq!(mixed.attitude_scale, 1.0);
    assert!(mixed.yaw_scale < 1.0);
    let w = m.wrench(&mixed.thrust);
    assert!((w[0] - 0.4).abs() < 1e-9 && (w[3] - 7.848).abs() < 1e-9, "{w:?}");
    // Everything fits but the collective: torques kept, collective moved.
    let mixed = m.mix(0.1, 0.1, 0.0, 100.0);
    let w = m.wrench(&mixed.thrust);
    assert!(mixed.saturated && (w[0] - 0.1).abs() < 1e-9 && (w[1] - 0.1).abs() < 1e-9 && w[3] < 100.0);
}

/// A yaw demand, however large, never takes roll, pitch or collective authority: over a grid of
/// demands, the delivered roll, pitch and total thrust are those the mixer delivers with no yaw at
/// all, and the delivered yaw is the largest that fits (`yaw_room`).
#[test]
fn a_saturated_yaw_never_takes_roll_pitch_or_thrust_authority() {
    let p = Params::default();
    let m = Mixer::new(&p);
    let mut cut = 0;
    for roll in [-1.0, -0.3, 0.0, 0.25, 0.9] {
        for pitch in [-0.7, 0.0, 0.4] {
            for thrust in [0.5, 4.0, 7.848, 12.0, 15.9] {
                let without = m.wrench(&m.mix(roll, pitch, 0.0, thrust).thrust);
                for yaw in [-1.0, -1e-3, -1e-4, 1e-4, 2e-4, 1e-3, 1.0] {
                    let mixed = m.mix(roll, pitch, yaw, thrust);
                    let w = m.wrench(&mixed.thrust);
                    for i in [0, 1, 3] {
                        assert!(
                            (w[i] - without[i]).abs() < 1e-9,
                            "yaw {yaw} changed channel {i}: {w:?} vs {without:?} (roll {roll}, pitch {pitch}, thrust {thrust})"
                        );
                    }
                    let room = m.yaw_room(without[0], without[1], yaw.signum(), without[3]);
                    let want = yaw.abs().min(room);
                    assert!(
                        (w[2].abs() - want).abs() < 1e-12,
                        "yaw {yaw}: delivered {}, room {room}",
                        w[2]
                    );
                    cut += usize::from(mixed.yaw_scale < 1.0);
                }
            }
        }
    }
    assert!(cut > 50, "the grid must exercise the cut ({cut} cases)");
}

fn gains_err(text: &str) -> String {
    match PidaGains::from_toml_str(text, "g.toml") {
        Ok(g) => panic!("accepted bad gains: {g:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_gains_files_are_errors_naming_the_key() {
    let good = controller::gains::PAPER_GAINS;
    assert!(PidaGains::from_toml_str(good, "paper").is_ok());
    let e = gains_err(&good.replace("[roll]\nkp", "[roll]\nkpp = 1.0\nkp"));
    assert!(e.contains("g.toml") && e.contains("kpp"), "{e}");
    let start = good.find("[yaw]").unwrap();
    let end = good.find("[altitude]").unwrap();
    let e = gains_err(&format!("{}{}", &good[..start], &good[end..]));
    assert!(e.contains("yaw"), "{e}");
    let e = gains_err(&good.replace("tf = 0.0437", "tf = -0.0437"));
    assert!(e.contains("`roll.tf`") && e.contains(">= 0"), "{e}");
    let e = gains_err(&good.replace("tf = 0.0331", "tf = 0.0"));
    assert!(e.contains("`pitch.tf`") && e.contains("> 0"), "{e}");
    let e = gains_err(&good.replace("ka = 7.5114", "ka = nan"));
    assert!(e.contains("`altitude.ka`") && e.contains("finite"), "{e}");
}

#[test]
fn the_shipped_gains_hold_the_papers_table() {
    for g in [PidaGains::paper(), PidaGains::paper_literal()] {
        let table = [
            (g.roll, [0.1436, 6.5097, 0.5772, 0.0437]),
            (g.pitch, [3.6869, 21.2743, 0.3429, 0.0331]),
            (g.yaw, [0.0437, 29.9872, 23.5238, 0.0117]),
            (g.altitude, [1.00, 11.4676, 7.5114, 0.3752]),
        ];
        for (c, [ki, kd, ka, tf]) in table {
            assert_eq!((c.ki, c.kd, c.ka, c.tf), (ki, kd, ka, tf));
        }
    }
    assert_eq!(PidaGains::paper().derivative_on, DerivativeOn::Measurement);
    assert_eq!(PidaGains::paper_literal().derivative_on, DerivativeOn::Error);
    // A round trip through TOML text keeps every value.
    let g = PidaGains::paper();
    assert_eq!(PidaGains::from_toml_str(&g.to_toml_string(), "rt").unwrap(), g);
}

#[test]
fn both_yaw_rooms_in_one_pass_equal_each_one_alone() {
    let m = Mixer::new(&Params::default());
    for (roll, pitch, thrust) in [
        (0.0, 0.0, 7.848),
        (0.3, -0.2, 4.0),
        (-0.7, 0.5, 14.0),
        (0.0, 0.0, 0.2),
    ] {
        let (up, down) = m.yaw_rooms(roll, pitch, thrust);
        assert_eq!(up.to_bits(), m.yaw_room(roll, pitch, 1.0, thrust).to_bits());
        assert_eq!(down.to_bits(), m.yaw_room(roll, pitch, -1.0, thrust).to_bits());
    }
}

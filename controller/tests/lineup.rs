//! The controller line-up: gains files, snapshot/restore, the cascade's rate-loop bandwidth.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use controller::lineup::{CASCADE_GAINS, PIDA_TUNED_GAINS, SE3_GAINS};
use controller::{Cascade, CascadeGains, ControllerGains, ControllerKind, FlightController, Setpoint};
use plant::{Params, Plant, State};

fn shipped() -> Vec<ControllerGains> {
    let mut v: Vec<ControllerGains> = ControllerKind::ALL
        .into_iter()
        .map(ControllerGains::shipped)
        .collect();
    v.push(ControllerGains::from_toml_str(PIDA_TUNED_GAINS, "pida-tuned").unwrap());
    v.push(ControllerGains::from_toml_str(CASCADE_GAINS, "cascade").unwrap());
    v.push(ControllerGains::from_toml_str(SE3_GAINS, "se3").unwrap());
    v
}

#[test]
fn every_shipped_gains_file_parses_and_round_trips_through_its_text() {
    for g in shipped() {
        let text = g.to_toml_string();
        let back = ControllerGains::from_toml_str(&text, "round trip").unwrap();
        assert_eq!(back, g, "{text}");
    }
    // The `controller` key picks the law; a PIDA file without it reads as before.
    assert_eq!(
        ControllerGains::from_toml_str(CASCADE_GAINS, "c").unwrap().kind(),
        ControllerKind::Cascade
    );
    assert_eq!(
        ControllerGains::from_toml_str(SE3_GAINS, "s").unwrap().kind(),
        ControllerKind::Se3
    );
    assert_eq!(
        ControllerGains::from_toml_str(controller::gains::PAPER_GAINS, "p")
            .unwrap()
            .kind(),
        ControllerKind::Pida
    );
}

#[test]
fn bad_line_up_gains_are_errors_naming_the_key() {
    let err = |t: &str| {
        ControllerGains::from_toml_str(t, "g.toml")
            .unwrap_err()
            .to_string()
    };
    let e = err(&CASCADE_GAINS.replace("controller = \"cascade\"", "controller = \"lqr\""));
    assert!(
        e.contains("unknown controller `lqr`") && e.contains("g.toml"),
        "{e}"
    );
    let e = err(&CASCADE_GAINS.replace("position_kp = 1.0", "position_kp = -1.0"));
    assert!(e.contains("position_kp"), "{e}");
    let e = err(&SE3_GAINS.replace("kw_yaw = 0.96", "kw_yaw = nan"));
    assert!(e.contains("kw_yaw"), "{e}");
    let e = err(&SE3_GAINS.replace("shaping = 0.7", "shaping = 1.5"));
    assert!(e.contains("limits.shaping"), "{e}");
    let e = err(&SE3_GAINS.replace("kx = ", "kx_typo = "));
    assert!(e.contains("kx_typo"), "{e}");
    let e = err("controller = 3\n");
    assert!(e.contains("must be a string"), "{e}");
}

/// A circle of 1 m radius at 0.5 rad/s with its velocity and acceleration, climbing 0.2 m/s.
fn circle(t: f64) -> Setpoint {
    let w = 0.5;
    let (s, c) = (w * t).sin_cos();
    Setpoint {
        attitude: [0.0, 0.0, 0.0],
        altitude: 50.0 + 0.2 * t,
        position: Some([c - 1.0, s]),
        acceleration: Some([-w * w * c, -w * w * s]),
        velocity: Some([-w * s, w * c, 0.2]),
    }
}

/// Flies a circle on the noisy plant, snapshots after 2000 steps and flies on; a fresh controller
/// restored from the bytes and fed the same inputs gives the same bits, for every controller
/// (integrators, filters, observers, generators all in the snapshot).
#[test]
fn every_controller_restores_its_snapshot_bit_for_bit() {
    let params = Params::default();
    let h = 1e-3;
    for g in shipped() {
        for full in [false, true] {
            let mut law = FlightController::new(&g, &params, full);
            let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, 50.0, 0.0), 3).unwrap();
            let mut bytes = Vec::new();
            let mut inputs = Vec::new();
            for k in 0..3000 {
                let sp = circle(k as f64 * h);
                let m = plant.measure();
                let mut est = *plant.state();
                // A measured estimate: the noise must reach the filters and observers.
                if let (Some(a), Some(p)) = (m.attitude, m.position) {
                    for (i, v) in a.iter().enumerate() {
                        est.x[6 + i] = *v;
                    }
                    est.x[0] = p[0];
                    est.x[1] = p[1];
                }
                if k == 2000 {
                    bytes = law.snapshot_bytes();
                }
                let cmd = law.step(&sp, &est, h);
                if k >= 2000 {
                    inputs.push((sp, est, cmd.thrust));
                }
                plant.step(cmd.thrust, h).unwrap();
            }
            let mut fresh = FlightController::new(&g, &params, full);
            fresh.restore_bytes(&bytes).unwrap();
            for (i, (sp, est, thrust)) in inputs.iter().enumerate() {
                let got = fresh.step(sp, est, h).thrust;
                assert_eq!(
                    got.map(f64::to_bits),
                    thrust.map(f64::to_bits),
                    "{} (full state {full}): step {i} after the restore differs",
                    g.kind().name()
                );
            }
        }
    }
}

#[test]
fn a_snapshot_of_another_controller_or_garbage_is_refused() {
    let params = Params::default();
    let cascade = FlightController::new(&ControllerGains::shipped(ControllerKind::Cascade), &params, true);
    let mut se3 = FlightController::new(&ControllerGains::shipped(ControllerKind::Se3), &params, true);
    let e = se3
        .restore_bytes(&cascade.snapshot_bytes())
        .unwrap_err()
        .to_string();
    assert!(e.contains("`cascade`") && e.contains("`se3`"), "{e}");
    let e = se3.restore_bytes(b"{\"controller\":").unwrap_err().to_string();
    assert!(e.contains("not a controller snapshot"), "{e}");
}

/// The roll-rate loop's closed-loop bandwidth, measured with sinusoidal rate setpoints on the full
/// plant, matches its design within 20 %, for the default (tuned) gains and the hand-designed ones:
/// the −3 dB frequency of the continuous loop the gains describe. Per unit inertia the plant is
/// P = 1/s; the PI acts on the error, the filtered derivative D = kd·s/(1 + tf·s) on the measurement,
/// both on the gyro through its low-pass with the half-period hold delay F = e^(−sh/2)/(1 + τs):
/// T = P·C/(1 + P·(C + D)·F), C = kp + ki/s.
#[test]
fn the_cascade_rate_loop_bandwidth_is_its_design_value() {
    for (file, text) in [
        ("cascade-tuned (default)", controller::lineup::CASCADE_TUNED_GAINS),
        ("cascade hand-designed", CASCADE_GAINS),
    ] {
        let ControllerGains::Cascade(gains) = ControllerGains::from_toml_str(text, file).unwrap() else {
            panic!("{file}: cascade gains")
        };
        rate_loop_bandwidth_matches_design(file, &gains);
    }
    // The default is the tuned file, so the test above covers what a user flies.
    assert_eq!(
        ControllerGains::shipped(ControllerKind::Cascade),
        ControllerGains::from_toml_str(controller::lineup::CASCADE_TUNED_GAINS, "t").unwrap()
    );
}

fn rate_loop_bandwidth_matches_design(file: &str, gains: &CascadeGains) {
    let params = Params::noise_free();
    let h = 1e-3;
    let r = gains.rate;
    let (kp, ki, kd, tf, tau) = (r.kp, r.ki, r.kd, r.tf, r.lowpass);
    // Complex numbers as (re, im).
    let mul = |a: (f64, f64), b: (f64, f64)| (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0);
    let div = |a: (f64, f64), b: (f64, f64)| {
        let d = b.0 * b.0 + b.1 * b.1;
        ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
    };
    let design_gain = |w: f64| -> f64 {
        // P·C(jw) = kp/(jw) + ki/(jw)² = (−ki/w², −kp/w); P·D(jw) = kd/(1 + j·tf·w).
        let pc = (-ki / (w * w), -kp / w);
        let pd = div((kd, 0.0), (1.0, tf * w));
        let (sn, cs) = (w * h / 2.0).sin_cos();
        let f = div((cs, -sn), (1.0, tau * w));
        let loop_ = mul((pc.0 + pd.0, pc.1 + pd.1), f);
        let t = div(pc, (1.0 + loop_.0, loop_.1));
        t.0.hypot(t.1)
    };
    let (mut lo, mut hi) = (1.0_f64, 1e4_f64);
    for _ in 0..60 {
        let mid = (lo * hi).sqrt();
        if design_gain(mid) > std::f64::consts::FRAC_1_SQRT_2 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let design = (lo * hi).sqrt();
    let gains = gains.clone();
    let hover = params.mass * params.gravity;
    // |T(jω)| for the roll-rate loop at ω, by a least-squares fit of the steady-state response.
    let gain_at = |w: f64| -> f64 {
        let mut law = Cascade::new(&gains, &params, controller::VelocitySource::Estimate);
        let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, 50.0, 0.0), 1).unwrap();
        let periods = 8.0;
        let n = ((periods * std::f64::consts::TAU / w) / h).ceil() as usize + 2000;
        let (mut ss, mut sc, mut norm) = (0.0, 0.0, 0.0);
        let amp = 0.05;
        for k in 0..n {
            let t = k as f64 * h;
            let cmd = law.rate_step([amp * (w * t).sin(), 0.0, 0.0], plant.state(), hover, h);
            plant.step(cmd.thrust, h).unwrap();
            if k >= 2000 {
                let p = plant.state().x[plant::state::P];
                let tt = t + h;
                ss += p * (w * tt).sin();
                sc += p * (w * tt).cos();
                norm += (w * tt).sin().powi(2);
            }
        }
        (ss * ss + sc * sc).sqrt() / norm / amp
    };
    assert!(
        (gain_at(2.0) - 1.0).abs() < 0.05,
        "the loop tracks slow setpoints"
    );
    // Bisection for |T| = 1/√2 between design/4 and 4·design.
    let (mut lo, mut hi) = (design / 4.0, design * 4.0);
    for _ in 0..14 {
        let mid = (lo * hi).sqrt();
        if gain_at(mid) > std::f64::consts::FRAC_1_SQRT_2 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let measured = (lo * hi).sqrt();
    eprintln!("{file}: roll-rate loop design {design:.1} rad/s, measured -3 dB at {measured:.1} rad/s");
    assert!(
        (measured / design - 1.0).abs() <= 0.2,
        "{file}: measured bandwidth {measured:.1} rad/s against the design {design:.1} rad/s"
    );
}

#[test]
fn gains_travel_as_tagged_json_and_untagged_pida_gains_still_read() {
    for g in shipped() {
        let json = serde_json::to_string(&g).unwrap();
        assert!(
            json.contains(&format!("\"controller\":\"{}\"", g.kind().name())),
            "{json}"
        );
        assert_eq!(serde_json::from_str::<ControllerGains>(&json).unwrap(), g);
    }
    // A setup or recording written before the line-up: PIDA gains without the tag.
    let legacy = serde_json::to_string(&controller::PidaGains::paper()).unwrap();
    assert!(!legacy.contains("controller"));
    let g: ControllerGains = serde_json::from_str(&legacy).unwrap();
    assert_eq!(g, ControllerGains::Pida(controller::PidaGains::paper()));
    // Values are validated on the way in.
    let bad = legacy.replacen("\"tf\":0.0437", "\"tf\":-1.0", 1);
    assert_ne!(bad, legacy);
    assert!(serde_json::from_str::<ControllerGains>(&bad).is_err());
}

//! Physics invariants, analytic solutions and determinism of the plant.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use plant::state::{P, PHI, PSI, Q, R, THETA, U, V, W};
use plant::{Params, Plant, PlantError, State, StateVector, derivatives, hover_trim, rk4_step};

fn rel_close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a - b).abs() <= abs + rel * a.abs().max(b.abs())
}

#[test]
fn hover_trim_holds_every_state_for_60_s_at_any_yaw() {
    for yaw in [0.0, 0.7, -2.5] {
        let params = Params::noise_free();
        let thrust = hover_trim(&params);
        let x0 = State::hover(3.0, -4.0, 50.0, yaw);
        let mut plant = Plant::new(params, x0, 1).unwrap();
        for _ in 0..60_000 {
            plant.step(thrust, 1e-3).unwrap();
        }
        assert!((plant.time() - 60.0).abs() < 1e-9);
        for (i, (a, b)) in plant.state().x.iter().zip(x0.x.iter()).enumerate() {
            assert!(
                (a - b).abs() <= 1e-9,
                "yaw {yaw}: state {i} moved from {b} to {a}"
            );
        }
    }
}

#[test]
fn free_fall_matches_the_analytic_parabola() {
    let params = Params::noise_free();
    let h0 = 500.0;
    let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, h0, 0.3), 1).unwrap();
    for k in 1..=5000 {
        plant.step([0.0; 4], 1e-3).unwrap();
        let t = k as f64 * 1e-3;
        let expected = h0 - params.gravity * t * t / 2.0;
        let h = plant.state().altitude();
        assert!(
            rel_close(h, expected, 1e-9, 0.0),
            "t = {t}: h = {h}, expected {expected}"
        );
        let w = plant.state().x[W];
        assert!(rel_close(w, params.gravity * t, 1e-9, 0.0), "t = {t}: w = {w}");
    }
}

#[test]
fn torque_free_rotation_conserves_energy_and_angular_momentum() {
    let params = Params {
        gravity: 0.0,
        gyroscopic: false,
        ..Params::noise_free()
    };
    let mut x0 = State::hover(0.0, 0.0, 10.0, 0.4);
    x0.x[PHI] = 0.1;
    x0.x[THETA] = -0.15;
    x0.x[P] = 0.3;
    x0.x[Q] = -0.2;
    x0.x[R] = 2.0;
    let energy = |s: &State| {
        0.5 * (params.ixx * s.x[P].powi(2) + params.iyy * s.x[Q].powi(2) + params.izz * s.x[R].powi(2))
    };
    // Angular momentum in the earth frame: a constant vector, which checks the Euler kinematics too.
    let momentum = |s: &State| {
        let body = nalgebra::Vector3::new(params.ixx * s.x[P], params.iyy * s.x[Q], params.izz * s.x[R]);
        plant::dynamics::body_to_earth(s.x[PHI], s.x[THETA], s.x[PSI]) * body
    };
    let (e0, l0) = (energy(&x0), momentum(&x0));
    let mut plant = Plant::new(params.clone(), x0, 1).unwrap();
    let mut max_rate_change: f64 = 0.0;
    for _ in 0..10_000 {
        plant.step([0.0; 4], 1e-3).unwrap();
        let s = plant.state();
        assert!(
            rel_close(energy(s), e0, 1e-9, 0.0),
            "energy {} vs {e0}",
            energy(s)
        );
        let l = momentum(s);
        assert!(
            rel_close(l.norm(), l0.norm(), 1e-9, 0.0),
            "|L| {} vs {}",
            l.norm(),
            l0.norm()
        );
        assert!((l - l0).norm() <= 1e-9 * l0.norm(), "L drifted: {l} vs {l0}");
        max_rate_change = max_rate_change.max((s.x[P] - x0.x[P]).abs());
    }
    // Non-trivial: the body rates really precess (otherwise the test proves nothing).
    assert!(
        max_rate_change > 0.1,
        "body rates barely moved: {max_rate_change}"
    );
}

fn manoeuvre_start() -> State {
    let mut s = State::hover(1.0, -2.0, 30.0, 0.35);
    s.x[PHI] = 5f64.to_radians();
    s.x[THETA] = -3f64.to_radians();
    s.x[U] = 1.0;
    s.x[V] = -0.5;
    s.x[W] = 0.2;
    s.x[P] = 0.3;
    s.x[Q] = -0.2;
    s.x[R] = 0.1;
    s
}

const MANOEUVRE_THRUST: [f64; 4] = [1.8, 2.2, 2.1, 1.9];

#[test]
fn rk4_converges_at_fourth_order() {
    let run = |h: f64| {
        let params = Params {
            max_internal_step: h,
            ..Params::noise_free()
        };
        let mut plant = Plant::new(params, manoeuvre_start(), 1).unwrap();
        plant.step(MANOEUVRE_THRUST, 2.0).unwrap();
        plant.state().x
    };
    let reference = run(0.2 / 128.0);
    let start = manoeuvre_start().x;
    // Every state moves during the manoeuvre.
    for (i, (a, b)) in reference.iter().zip(start.iter()).enumerate() {
        assert!((a - b).abs() > 1e-3, "state {i} did not move");
    }
    let errors: Vec<f64> = [0.2, 0.1, 0.05]
        .iter()
        .map(|h| (run(*h) - reference).norm())
        .collect();
    for pair in errors.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!(
            (13.0..19.5).contains(&ratio),
            "error ratio {ratio} (errors {errors:?}), expected about 16"
        );
    }
}

#[test]
fn a_step_is_split_into_sub_steps_no_longer_than_max_internal_step() {
    let params = Params {
        max_internal_step: 1e-3,
        ..Params::noise_free()
    };
    let mut plant = Plant::new(params.clone(), manoeuvre_start(), 1).unwrap();
    plant.step(MANOEUVRE_THRUST, 0.01).unwrap();
    let mut x = manoeuvre_start().x;
    for _ in 0..10 {
        x = rk4_step(&params, &x, &MANOEUVRE_THRUST, 0.0, 0.01 / 10.0);
    }
    assert_eq!(plant.state().x, x);
    // 2.5 ms is integrated with 3 sub-steps of 2.5/3 ms.
    let mut plant = Plant::new(params.clone(), manoeuvre_start(), 1).unwrap();
    plant.step(MANOEUVRE_THRUST, 2.5e-3).unwrap();
    let mut x = manoeuvre_start().x;
    for _ in 0..3 {
        x = rk4_step(&params, &x, &MANOEUVRE_THRUST, 0.0, 2.5e-3 / 3.0);
    }
    assert_eq!(plant.state().x, x);
}

#[test]
fn torque_signs_follow_eqs_2_to_4() {
    let params = Params::noise_free();
    let x = State::hover(0.0, 0.0, 10.0, 0.0).x;
    let h = params.hover_thrust_per_rotor();
    let d = 0.1;
    let roll = derivatives(&params, &x, &[h, h + d, h, h - d], 0.0);
    assert!(roll[P] > 0.0 && roll[Q] == 0.0 && roll[R] == 0.0, "{roll}");
    let pitch = derivatives(&params, &x, &[h - d, h, h + d, h], 0.0);
    assert!(pitch[Q] > 0.0 && pitch[P] == 0.0 && pitch[R] == 0.0, "{pitch}");
    let yaw = derivatives(&params, &x, &[h - d, h + d, h - d, h + d], 0.0);
    assert!(yaw[R] > 0.0 && yaw[P] == 0.0 && yaw[Q] == 0.0, "{yaw}");
    // Roll torque magnitude is l*(F2 - F4) / Ixx exactly.
    assert!(rel_close(
        roll[P],
        params.arm_length * 2.0 * d / params.ixx,
        1e-12,
        0.0
    ));
    // More thrust than weight climbs (w < 0 is up in NED).
    let climb = derivatives(&params, &x, &[h + d; 4], 0.0);
    assert!(climb[W] < 0.0);
}

#[test]
fn saturation_clamps_commands_to_the_rotor_range() {
    let params = Params::noise_free();
    let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, 10.0, 0.0), 1).unwrap();
    plant.step([-3.0, 100.0, 1.0, 2.0], 1e-3).unwrap();
    assert_eq!(plant.applied_thrust(), [0.0, params.max_thrust, 1.0, 2.0]);
}

/// Rolls out `seconds` of the open-loop disturbance experiment and returns (φ, p) every step, and
/// every measurement.
fn disturbed_run(seed: u64, seconds: f64) -> (Vec<StateVector>, Vec<plant::Measurement>) {
    let params = Params::default();
    let thrust = hover_trim(&params);
    let mut plant = Plant::new(params, State::hover(0.0, 0.0, 50.0, 0.0), seed).unwrap();
    let n = (seconds / 1e-3).round() as usize;
    let mut states = Vec::with_capacity(n);
    let mut meas = Vec::with_capacity(n);
    for _ in 0..n {
        plant.step(thrust, 1e-3).unwrap();
        states.push(plant.state().x);
        meas.push(plant.measure());
    }
    (states, meas)
}

#[test]
fn roll_disturbance_makes_the_uncontrolled_attitude_diverge_at_the_analytic_rate() {
    // With q = r = 0 the roll channel is exactly p' = d, phi' = p: a zero-order-held white noise of
    // std sigma and hold T gives var p(t) = sigma^2 T (t - t0) and var phi(t) = sigma^2 T (t - t0)^3 / 3.
    let seeds = 40;
    let (mut p2, mut phi2_early, mut phi2_late) = (0.0, 0.0, 0.0);
    for seed in 0..seeds {
        let (states, _) = disturbed_run(seed, 10.0);
        for s in &states[..999] {
            assert_eq!(s[PHI], 0.0, "the disturbance started before t = 1 s");
        }
        phi2_early += states[2999][PHI].powi(2) / seeds as f64;
        phi2_late += states[9999][PHI].powi(2) / seeds as f64;
        p2 += states[9999][P].powi(2) / seeds as f64;
    }
    let params = Params::default();
    let k = params.disturbance_std.powi(2) * params.disturbance_hold;
    let (want_p2, want_phi2) = (k * 9.0, k * 9f64.powi(3) / 3.0);
    assert!(
        (0.5..2.0).contains(&(p2 / want_p2)),
        "var p = {p2}, analytic {want_p2}"
    );
    assert!(
        (0.5..2.0).contains(&(phi2_late / want_phi2)),
        "var phi = {phi2_late}, analytic {want_phi2}"
    );
    // Divergence: the spread grows like (t - 1)^3, i.e. by (9/2)^3 = 91 from t = 3 s to 10 s.
    assert!(
        phi2_late / phi2_early > 30.0,
        "phi^2 grew only {}x",
        phi2_late / phi2_early
    );
}

#[test]
fn the_same_seed_replays_bit_identically_and_another_seed_differs() {
    let a = disturbed_run(11, 3.0);
    let b = disturbed_run(11, 3.0);
    let c = disturbed_run(12, 3.0);
    assert_eq!(a, b);
    assert_ne!(a.0, c.0, "the disturbance does not depend on the seed");
    assert_ne!(a.1, c.1, "the sensor noise does not depend on the seed");
}

#[test]
fn a_saved_plant_replays_bit_identically_from_a_clone_and_from_json() {
    let mut params = Params {
        dropout_burst_length: 2.5,
        latency_periods: 3,
        ..Params::default()
    };
    params.set_dropout(0.2);
    let thrust = hover_trim(&params);
    let mut plant = Plant::new(params, State::hover(0.0, 0.0, 50.0, 0.0), 5).unwrap();
    for _ in 0..1500 {
        plant.step(thrust, 1e-3).unwrap();
        plant.measure();
    }
    let mut copy = plant.clone();
    let mut thawed: Plant = serde_json::from_str(&serde_json::to_string(&plant).unwrap()).unwrap();
    for _ in 0..1500 {
        plant.step(thrust, 1e-3).unwrap();
        copy.step(thrust, 1e-3).unwrap();
        thawed.step(thrust, 1e-3).unwrap();
        let m = plant.measure();
        assert_eq!(m, copy.measure());
        assert_eq!(m, thawed.measure());
    }
    assert_eq!(plant, copy);
    assert_eq!(plant, thawed);
}

#[test]
fn the_disturbance_sequence_does_not_depend_on_how_time_is_stepped() {
    let params = Params::default().without_sensor_noise();
    let thrust = hover_trim(&params);
    let x0 = State::hover(0.0, 0.0, 50.0, 0.0);
    let mut fine = Plant::new(params.clone(), x0, 9).unwrap();
    let mut coarse = Plant::new(params, x0, 9).unwrap();
    let mut seen_fine = Vec::new();
    let mut seen_coarse = Vec::new();
    for _ in 0..300 {
        for _ in 0..10 {
            fine.step(thrust, 1e-3).unwrap();
        }
        coarse.step(thrust, 1e-2).unwrap();
        seen_fine.push(fine.roll_disturbance());
        seen_coarse.push(coarse.roll_disturbance());
    }
    assert_eq!(seen_fine, seen_coarse);
    assert!(seen_fine.iter().filter(|d| **d != 0.0).count() > 150);
    let (a, b) = (fine.state().x, coarse.state().x);
    assert!((a - b).norm() < 1e-9 * a.norm().max(1.0), "{a} vs {b}");
}

#[test]
fn bad_inputs_are_refused_and_leave_the_plant_unchanged() {
    let params = Params::default();
    let mut plant = Plant::new(params, State::hover(0.0, 0.0, 50.0, 0.0), 3).unwrap();
    plant.step([2.0; 4], 1.5).unwrap();
    let before = plant.clone();
    match plant.step([2.0, f64::NAN, 2.0, 2.0], 1e-3) {
        Err(PlantError::NonFiniteInput { rotor: 2, value }) => assert!(value.is_nan()),
        other => panic!("expected NonFiniteInput for rotor 2, got {other:?}"),
    }
    assert!(matches!(
        plant.step([2.0; 4], f64::INFINITY),
        Err(PlantError::InvalidStepSize { .. })
    ));
    assert!(matches!(
        plant.step([2.0; 4], 0.0),
        Err(PlantError::InvalidStepSize { .. })
    ));
    // A finite but enormous step (found by the FMU's call-sequence fuzzing: it was a hang of 10^116
    // RK4 sub-steps) is refused at once.
    match plant.step([2.0; 4], 1e120) {
        Err(PlantError::StepTooLong { limit, .. }) => assert_eq!(limit, 1e4),
        other => panic!("expected StepTooLong, got {other:?}"),
    }
    assert!(matches!(
        plant.step([2.0; 4], -1e-3),
        Err(PlantError::InvalidStepSize { .. })
    ));
    assert_eq!(plant, before);
    let mut bad = State::hover(0.0, 0.0, 1.0, 0.0);
    bad.x[THETA] = std::f64::consts::FRAC_PI_2;
    assert!(matches!(
        plant.set_state(bad),
        Err(PlantError::InvalidState { .. })
    ));
    assert_eq!(plant, before);
}

#[test]
fn invalid_parameters_are_rejected_by_name() {
    let cases: Vec<(Params, &str)> = vec![
        (
            Params {
                mass: -0.8,
                ..Params::default()
            },
            "mass",
        ),
        (
            Params {
                ixx: f64::NAN,
                ..Params::default()
            },
            "ixx",
        ),
        (
            Params {
                max_thrust: 1.9,
                ..Params::default()
            },
            "max_thrust",
        ),
        (
            Params {
                noise_rates: -0.1,
                ..Params::default()
            },
            "noise_rates",
        ),
        (
            Params {
                dropout_rates: 1.0,
                ..Params::default()
            },
            "dropout_rates",
        ),
        (
            Params {
                dropout_position: -0.1,
                ..Params::default()
            },
            "dropout_position",
        ),
        (
            Params {
                dropout_burst_length: 0.5,
                ..Params::default()
            },
            "dropout_burst_length",
        ),
        (
            Params {
                latency_periods: plant::params::MAX_LATENCY_PERIODS + 1,
                ..Params::default()
            },
            "latency_periods",
        ),
        (
            // 0.6 needs bursts of at least 1.5 samples on average.
            Params {
                dropout_altitude: 0.6,
                ..Params::default()
            },
            "dropout_altitude",
        ),
        (
            Params {
                max_internal_step: 0.0,
                ..Params::default()
            },
            "max_internal_step",
        ),
        (
            Params {
                izz: 1.0,
                ..Params::default()
            },
            "izz",
        ),
        (
            Params {
                disturbance_hold: f64::INFINITY,
                ..Params::default()
            },
            "disturbance_hold",
        ),
    ];
    for (params, name) in cases {
        match Plant::new(params, State::default(), 1) {
            Err(PlantError::InvalidParameter { name: got, .. }) => assert_eq!(got, name),
            other => panic!("{name}: expected an InvalidParameter error, got {other:?}"),
        }
    }
    assert!(Params::default().validate().is_ok());
}

#[test]
fn sensor_noise_and_dropout_have_the_configured_statistics() {
    let mut params = Params::default().without_disturbance();
    params.set_dropout(0.25);
    let truth = State::hover(0.0, 0.0, 50.0, 0.0);
    let mut plant = Plant::new(params.clone(), truth, 4).unwrap();
    let n = 20_000;
    let (mut missing, mut sum2_alt, mut count_alt, mut sum2_p) = (0, 0.0, 0, 0.0);
    let mut count_p = 0;
    for _ in 0..n {
        let m = plant.measure();
        missing += m.attitude.is_none() as usize;
        if let Some(h) = m.altitude {
            sum2_alt += (h - 50.0).powi(2);
            count_alt += 1;
        }
        if let Some(r) = m.rates {
            sum2_p += r[0].powi(2);
            count_p += 1;
        }
    }
    let drop = missing as f64 / n as f64;
    assert!((drop - 0.25).abs() < 0.02, "dropout rate {drop}");
    let std_alt = (sum2_alt / count_alt as f64).sqrt();
    let std_p = (sum2_p / count_p as f64).sqrt();
    assert!(
        (std_alt / params.noise_altitude - 1.0).abs() < 0.03,
        "altitude noise std {std_alt}"
    );
    assert!(
        (std_p / params.noise_rates - 1.0).abs() < 0.03,
        "gyro noise std {std_p}"
    );
    // Noise off: the sensors read the truth exactly.
    let mut quiet = Plant::new(Params::noise_free(), truth, 4).unwrap();
    let m = quiet.measure();
    assert_eq!(m.altitude, Some(50.0));
    assert_eq!(m.attitude, Some([0.0; 3]));
}

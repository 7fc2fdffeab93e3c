//! The plant beyond the paper: motor lag, the battery, drag and wind, each against a closed form
//! written here from the model's equations (docs/plant.md), not from the code's own output.

use plant::rotors::{Battery, LIPO_OCV};
use plant::state::{P, Q, R, THETA, U, V, W};
use plant::wind::{Gust, WindSettings};
use plant::{Params, Plant, PlantError, State, hover_trim};

fn quiet() -> Params {
    Params::noise_free()
}

/// The cell curve interpolated again, independently of the crate's lookup.
fn ocv(soc: f64) -> f64 {
    for w in LIPO_OCV.windows(2) {
        let ((s0, v0), (s1, v1)) = (w[0], w[1]);
        if soc >= s0 && soc <= s1 {
            return v0 + (v1 - v0) * (soc - s0) / (s1 - s0);
        }
    }
    panic!("soc {soc} outside the table");
}

#[test]
fn hover_trim_with_motor_lag_and_a_battery_is_todays_trim_and_holds_the_vehicle() {
    let params = Params {
        motor_time_constant: 0.05,
        battery_cells: 3,
        ..quiet()
    };
    assert_eq!(hover_trim(&params), hover_trim(&quiet()));
    let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, 10.0, 0.0), 1).unwrap();
    for _ in 0..5000 {
        plant.step(hover_trim(&params), 1e-3).unwrap();
    }
    let x = plant.state().x;
    for (i, v) in x.iter().enumerate() {
        let rest = if i == 2 { -10.0 } else { 0.0 };
        assert!(
            (v - rest).abs() < 1e-9,
            "state {i} drifted to {v} holding trim with lag"
        );
    }
    let w = params.hover_rotor_speed();
    for o in plant.rotor_speeds() {
        assert!((o - w).abs() < 1e-9 * w, "rotor at {o}, hover speed {w}");
    }
    assert!(
        plant.state_of_charge() < 1.0,
        "hovering drew nothing from the battery"
    );
}

#[test]
fn a_rotor_step_is_first_order_with_the_airframes_time_constant() {
    let tau = 0.072;
    let params = Params {
        motor_time_constant: tau,
        gravity: 0.0,
        ..quiet()
    };
    let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, 10.0, 0.0), 1).unwrap();
    let w0 = plant.rotor_speeds()[0];
    let target = (3.0 / params.thrust_coefficient).sqrt();
    let h = 1e-3;
    let mut log_ratio = Vec::new();
    for k in 1..=300 {
        plant.step([3.0; 4], h).unwrap();
        let w = plant.rotor_speeds()[0];
        let frac = (target - w) / (target - w0);
        let expect = (-(k as f64) * h / tau).exp();
        assert!(
            (frac - expect).abs() < 1e-9,
            "t = {} s: remaining fraction {frac}, first order says {expect}",
            k as f64 * h
        );
        log_ratio.push((k as f64 * h, frac.ln()));
    }
    // The time constant read back from the response: the slope of ln(remaining) against t.
    let n = log_ratio.len() as f64;
    let (st, sl) = log_ratio.iter().fold((0.0, 0.0), |(a, b), (t, l)| (a + t, b + l));
    let (mt, ml) = (st / n, sl / n);
    let (num, den) = log_ratio.iter().fold((0.0, 0.0), |(a, b), (t, l)| {
        (a + (t - mt) * (l - ml), b + (t - mt).powi(2))
    });
    let fitted = -1.0 / (num / den);
    assert!(
        (fitted - tau).abs() < 1e-6 * tau,
        "fitted τ = {fitted}, airframe τ = {tau}"
    );
    // What the plant reports as applied is the step's mean thrust, between the start's and the end's.
    let f = plant.applied_thrust()[0];
    let end = params.thrust_coefficient * plant.rotor_speeds()[0].powi(2);
    assert!(f < end && f > 2.9, "applied {f} N, end of step {end} N");
}

#[test]
fn a_constant_current_discharge_follows_the_closed_form_voltage() {
    let params = Params {
        battery_cells: 4,
        battery_capacity: 1.5,
        battery_resistance: 0.05,
        ..quiet()
    };
    let b = Battery::of(&params).unwrap();
    let (current, dt) = (12.0, 0.01);
    let mut soc = 1.0;
    let mut worst: f64 = 0.0;
    for k in 1..=40_000 {
        soc = b.soc_after(soc, current, dt);
        let t = k as f64 * dt;
        let s = 1.0 - current * t / (3600.0 * 1.5);
        if s < 0.02 {
            break;
        }
        let closed = 4.0 * ocv(s) - current * 0.05;
        let v = b.terminal_voltage(soc, current);
        worst = worst.max(((v - closed) / closed).abs());
    }
    assert!(worst < 1e-9, "worst relative voltage error {worst:e}");
    // The current for a power solves V I = P at that voltage.
    let power = 300.0;
    let i = b.current_for_power(0.5, power);
    let v = b.terminal_voltage(0.5, i);
    assert!(
        (v * i - power).abs() < 1e-9 * power,
        "V I = {} W for {power} W",
        v * i
    );
}

#[test]
fn full_throttle_thrust_falls_as_the_battery_drains_as_the_model_says() {
    let params = Params {
        battery_cells: 3,
        battery_capacity: 0.02,
        battery_resistance: 0.03,
        gravity: 9.81,
        ..quiet()
    };
    let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, 10.0, 0.0), 1).unwrap();
    let full = 3.0 * 4.2;
    let kp = params.rotor_power_coefficient;
    let mut last = f64::INFINITY;
    let mut first = None;
    for _ in 0..40 {
        for _ in 0..100 {
            plant.step([params.max_thrust; 4], 1e-3).unwrap();
        }
        // The model, written out: E = n OCV(SoC), P = k_p Σ Ω³ at the speeds the step starts
        // from, I the smaller root of R I² − E I + P = 0, thrust F_max ((E − I R) / V_full)².
        let (soc, omega) = (plant.state_of_charge(), plant.rotor_speeds());
        let e = 3.0 * ocv(soc);
        let power: f64 = omega.iter().map(|w| kp * w.powi(3)).sum();
        let i = (e - (e * e - 4.0 * 0.03 * power).sqrt()) / (2.0 * 0.03);
        let expect = params.max_thrust * ((e - i * 0.03) / full).powi(2);
        plant.step([params.max_thrust; 4], 1e-3).unwrap();
        let f = plant.applied_thrust()[0];
        assert!(
            (f - expect).abs() < 1e-12 * f,
            "SoC {soc}: thrust {f} N, the model says {expect} N"
        );
        assert!(
            f < last,
            "thrust {f} N did not fall from {last} N as the charge fell to {soc}"
        );
        first.get_or_insert(f);
        last = f;
    }
    let first = first.unwrap_or(last);
    assert!(
        last < 0.97 * first,
        "draining a tiny pack cost only {:.2} % of thrust",
        100.0 * (1.0 - last / first)
    );
}

#[test]
fn frame_drag_brings_the_vehicle_to_the_winds_speed_as_the_quadratic_law_says() {
    let c = 0.1;
    let params = Params {
        drag_x: c,
        drag_y: c,
        drag_z: c,
        ..quiet()
    };
    let wind = WindSettings {
        steady: [5.0, 0.0, 0.0],
        ..Default::default()
    };
    let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, 10.0, 0.0), 1)
        .unwrap()
        .with_wind(wind, 1)
        .unwrap();
    // m de/dt = −c e|e| for the air-relative speed e = 5 − u: e(t) = e₀ / (1 + c e₀ t / m).
    let e0 = 5.0;
    for k in 1..=3000 {
        plant.step(hover_trim(&params), 1e-3).unwrap();
        let t = k as f64 * 1e-3;
        let e = e0 / (1.0 + c * e0 * t / params.mass);
        let u = plant.state().x[U];
        assert!(
            (5.0 - u - e).abs() < 1e-9,
            "t = {t}: u = {u}, the law says {}",
            5.0 - e
        );
        assert!(plant.state().x[THETA].abs() < 1e-12 && plant.state().x[V].abs() < 1e-12);
    }
}

#[test]
fn rotor_drag_slows_a_sliding_vehicle_exponentially() {
    let kd = 1.19e-4;
    let params = Params {
        rotor_drag: kd,
        ..quiet()
    };
    let mut x0 = State::hover(0.0, 0.0, 10.0, 0.0);
    x0.x[U] = 2.0;
    let mut plant = Plant::new(params.clone(), x0, 1).unwrap();
    let omega = params.hover_rotor_speed();
    let rate = 4.0 * omega * kd / params.mass;
    for k in 1..=2000 {
        plant.step(hover_trim(&params), 1e-3).unwrap();
        let t = k as f64 * 1e-3;
        let u = plant.state().x[U];
        let expect = 2.0 * (-rate * t).exp();
        assert!(
            (u - expect).abs() < 1e-9,
            "t = {t}: u = {u}, exponential decay says {expect}"
        );
        for i in [P, Q, R, W] {
            assert!(
                plant.state().x[i].abs() < 1e-12,
                "state {i} moved: the hubs' forces cancel"
            );
        }
    }
}

fn windy() -> Params {
    Params {
        drag_x: 0.02,
        drag_y: 0.02,
        drag_z: 0.04,
        rotor_drag: 1.5e-4,
        rotor_inflow: 2.5e-4,
        motor_time_constant: 0.03,
        battery_cells: 3,
        ..Params::default()
    }
}

#[test]
fn wind_from_the_input_equals_the_built_in_steady_wind_bit_for_bit() {
    let steady = [3.0, -1.5, 0.25];
    let start = State::hover(0.0, 0.0, 10.0, 0.1);
    let mut built_in = Plant::new(windy(), start, 7)
        .unwrap()
        .with_wind(
            WindSettings {
                steady,
                ..Default::default()
            },
            7,
        )
        .unwrap();
    let mut fed = Plant::new(windy(), start, 7).unwrap();
    fed.set_wind_input(steady).unwrap();
    for k in 0..3000 {
        let f = 1.9 + 0.3 * ((k as f64) * 0.01).sin();
        let cmd = [f, 2.0, 1.95, f];
        built_in.step(cmd, 1e-3).unwrap();
        fed.step(cmd, 1e-3).unwrap();
        assert_eq!(built_in.state(), fed.state(), "step {k}");
        assert_eq!(built_in.applied_thrust(), fed.applied_thrust());
        assert_eq!(built_in.measure(), fed.measure());
    }
    assert_eq!(built_in.wind(), fed.wind());
}

#[test]
fn a_calm_wind_is_no_wind_and_a_windy_plant_replays_from_a_snapshot() {
    let start = State::hover(0.0, 0.0, 10.0, 0.0);
    let mut a = Plant::new(Params::default(), start, 3).unwrap();
    let mut b = Plant::new(Params::default(), start, 3)
        .unwrap()
        .with_wind(WindSettings::default(), 3)
        .unwrap();
    for _ in 0..2000 {
        a.step([2.0, 1.9, 2.0, 1.9], 1e-3).unwrap();
        b.step([2.0, 1.9, 2.0, 1.9], 1e-3).unwrap();
    }
    assert_eq!(a, b);

    let settings = WindSettings {
        steady: [4.0, 1.0, 0.0],
        gusts: vec![Gust {
            start: 0.5,
            length: 0.4,
            velocity: [0.0, 3.0, 0.0],
            returns: true,
        }],
        dryden: Some(plant::wind::Dryden {
            wind_at_6m: 7.7,
            altitude: 10.0,
            airspeed: 4.0,
        }),
        ..Default::default()
    };
    let mut w = Plant::new(windy(), start, 11)
        .unwrap()
        .with_wind(settings, 11)
        .unwrap();
    let mut snapshot = None;
    let mut tail = Vec::new();
    for k in 0..2000 {
        if k == 700 {
            snapshot = Some(serde_json::to_string(&w).unwrap());
        }
        w.step(hover_trim(&windy()), 1e-3).unwrap();
        if k >= 700 {
            tail.push(*w.state());
        }
    }
    let mut restored: Plant = serde_json::from_str(&snapshot.unwrap()).unwrap();
    for s in tail {
        restored.step(hover_trim(&windy()), 1e-3).unwrap();
        assert_eq!(*restored.state(), s);
    }
    // The gusts and the turbulence moved the vehicle (what drag is for).
    assert!(restored.state().x[V].abs() > 1e-3, "the cross gust did nothing");
}

#[test]
fn what_cannot_be_flown_is_refused_naming_the_key() {
    let key = |r: Result<Plant, PlantError>| match r {
        Err(PlantError::InvalidParameter { name, .. }) => name,
        other => panic!("expected a refusal, got {other:?}"),
    };
    let start = State::hover(0.0, 0.0, 10.0, 0.0);
    let with = |p: Params| Plant::new(p, start, 1);
    assert_eq!(
        key(with(Params {
            drag_y: -0.1,
            ..quiet()
        })),
        "drag_y"
    );
    assert_eq!(
        key(with(Params {
            motor_time_constant: f64::NAN,
            ..quiet()
        })),
        "motor_time_constant"
    );
    assert_eq!(
        key(with(Params {
            battery_soc: 1.5,
            battery_cells: 3,
            ..quiet()
        })),
        "battery_soc"
    );
    assert_eq!(
        key(with(Params {
            battery_cells: 100,
            ..quiet()
        })),
        "battery_cells"
    );
    // A pack too weak to hold hover even when full.
    assert_eq!(
        key(with(Params {
            battery_cells: 1,
            battery_resistance: 0.5,
            ..quiet()
        })),
        "battery_resistance"
    );
    assert_eq!(
        key(with(Params {
            min_rotor_speed: 2000.0,
            ..quiet()
        })),
        "min_rotor_speed"
    );
    // Wind on an airframe without drag would change nothing: refused, not ignored.
    let still = Plant::new(quiet(), start, 1).unwrap();
    let wind = WindSettings {
        steady: [1.0, 0.0, 0.0],
        ..Default::default()
    };
    assert_eq!(key(still.clone().with_wind(wind, 1)), "drag_x");
    let mut fed = still;
    assert!(fed.set_wind_input([0.0, 2.0, 0.0]).is_err());
    assert!(fed.set_wind_input([0.0; 3]).is_ok());
}

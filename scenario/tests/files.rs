//! Scenario files: the shipped ones say what the paper says, and bad files fail with a specific error.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use scenario::{BUILTIN, Control, PAPER_SPIRAL_OMEGA, Reference, Scenario, ScenarioError};

const MINIMAL: &str = r#"
name = "t"
duration = 1.0
control = "none"
"#;

#[test]
fn the_shipped_scenarios_encode_the_papers_experiments() {
    let hover = Scenario::load("hover").unwrap();
    assert_eq!(hover.control, Control::None);
    assert_eq!(hover.initial.altitude, 50.0);
    let p = hover.plant_params();
    assert_eq!(
        (p.disturbance_std, p.noise_attitude, p.noise_altitude),
        (0.0, 0.0, 0.0)
    );

    let dist = Scenario::load("disturbance").unwrap();
    assert_eq!(dist.control, Control::None);
    let p = dist.plant_params();
    assert_eq!((p.disturbance_std, p.disturbance_start), (1.0, 1.0));

    let step = Scenario::load("step").unwrap();
    assert_eq!(step.control, Control::Pida);
    assert!(
        step.plant_params().noise_attitude > 0.0,
        "the step experiment has noisy measurements"
    );
    assert_eq!(
        step.reference,
        Reference::Step {
            delay: 2.0,
            roll_deg: -5.0,
            pitch_deg: 10.0,
            yaw_deg: 30.0,
            altitude: 20.0
        }
    );

    let spiral = Scenario::load("spiral").unwrap();
    assert_eq!(spiral.duration, 60.0);
    match spiral.reference {
        Reference::Spiral {
            omega,
            amplitude,
            climb_rate,
        } => {
            assert!((omega - PAPER_SPIRAL_OMEGA).abs() < 1e-15);
            assert_eq!((amplitude, climb_rate), (2.0, 0.3));
        }
        other => panic!("spiral reference is {other:?}"),
    }
    assert_eq!(BUILTIN.len(), 4);
}

#[test]
fn the_shipped_files_on_disk_are_the_built_in_ones() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    for (name, text) in BUILTIN {
        let from_disk = Scenario::from_path(&dir.join(format!("{name}.toml"))).unwrap();
        assert_eq!(from_disk, Scenario::from_toml_str(text, name).unwrap());
    }
}

#[test]
fn step_reference_switches_at_the_delay() {
    let step = Scenario::load("step").unwrap();
    let before = step.reference.setpoint(1.999, &step.initial);
    assert_eq!((before.attitude, before.altitude), ([0.0; 3], 50.0));
    let after = step.reference.setpoint(2.0, &step.initial);
    assert!((after.attitude[0] - (-5f64).to_radians()).abs() < 1e-15);
    assert!((after.attitude[2] - 30f64.to_radians()).abs() < 1e-15);
    assert_eq!(after.altitude, 20.0);
}

#[test]
fn spiral_reference_starts_at_the_start_point_and_follows_the_papers_curve() {
    let mut spiral = Scenario::load("spiral").unwrap();
    spiral.initial.position = [3.0, -1.0];
    let s0 = spiral.reference.setpoint(0.0, &spiral.initial);
    assert_eq!(s0.position, Some([3.0, -1.0]));
    assert_eq!(s0.altitude, 50.0);
    let t = 7.3;
    let w = PAPER_SPIRAL_OMEGA;
    let s = spiral.reference.setpoint(t, &spiral.initial);
    let [x, y] = s.position.unwrap();
    let want_x = 3.0 + 2.0 * (3.0 * w * t).sin() + 2.0 * (w * t).cos() - 2.0;
    let want_y = -1.0 + 2.0 * (w * t).sin() + 2.0 * (3.0 * w * t).cos() - 2.0;
    assert!((x - want_x).abs() < 1e-12 && (y - want_y).abs() < 1e-12);
    assert!((s.altitude - (50.0 + 0.3 * t)).abs() < 1e-12);
}

fn parse_err(text: &str) -> String {
    match Scenario::from_toml_str(text, "bad.toml") {
        Ok(s) => panic!("accepted a bad scenario: {s:?}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn an_unknown_key_is_an_error_naming_file_and_key() {
    let e = parse_err(&format!("{MINIMAL}\ndurration = 2.0\n"));
    assert!(e.contains("bad.toml") && e.contains("durration"), "{e}");
    let e = parse_err(&format!("{MINIMAL}\n[plant]\nmas = 1.0\n"));
    assert!(e.contains("bad.toml") && e.contains("mas"), "{e}");
    let e = parse_err(&format!(
        "{MINIMAL}\n[reference]\nkind = \"step\"\ndelay = 1.0\nroll_deg = 0.0\npitch_deg = 0.0\nyaw_deg = 0.0\naltitude = 1.0\ngain = 2\n"
    ));
    assert!(e.contains("bad.toml") && e.contains("gain"), "{e}");
}

#[test]
fn a_missing_field_is_an_error_naming_it() {
    let e = parse_err("name = \"t\"\ncontrol = \"none\"\n");
    assert!(e.contains("bad.toml") && e.contains("duration"), "{e}");
}

#[test]
fn a_bad_value_is_an_error_naming_file_key_and_reason() {
    let cases = [
        (format!("{MINIMAL}period = -0.001\n"), "`period`", "must be > 0"),
        (
            MINIMAL.replace("duration = 1.0", "duration = 0.0"),
            "`duration`",
            "must be > 0",
        ),
        (
            format!("{MINIMAL}[plant]\nmass = -1.0\n"),
            "`plant.mass`",
            "must be > 0",
        ),
        (
            format!("{MINIMAL}[plant]\nmax_thrust = 1.0\n"),
            "`plant.max_thrust`",
            "hover thrust",
        ),
        (
            format!("{MINIMAL}[initial]\nattitude_deg = [0.0, 95.0, 0.0]\n"),
            "`initial.attitude_deg`",
            "pitch",
        ),
        (
            format!("{MINIMAL}[reference]\nkind = \"spiral\"\nomega = -1.0\n"),
            "`reference.omega`",
            "must be > 0",
        ),
        (
            format!("{MINIMAL}[plant]\ndropout_attitude = 1.0\n"),
            "`plant.dropout_attitude`",
            "must be < 1",
        ),
        (
            format!("{MINIMAL}[plant]\ndropout_burst_length = 0.5\n"),
            "`plant.dropout_burst_length`",
            "must be >= 1",
        ),
        (
            // 1 s at 1 ms is 1000 periods.
            format!("{MINIMAL}[plant]\nlatency_periods = 1000\n"),
            "`plant.latency_periods`",
            "shorter than the run",
        ),
        (format!("{MINIMAL}[model]\nmass = -0.5\n"), "`model.mass`", "> 0"),
        (format!("{MINIMAL}[model]\nizz = 0.0\n"), "`model.izz`", "> 0"),
        (
            format!("{MINIMAL}[model]\ncolour = 1.0\n"),
            "colour",
            "unknown field",
        ),
        (
            // A model so heavy the plant's rotors could not hold it.
            format!("{MINIMAL}[model]\nmass = 2.0\n"),
            "`model.max_thrust`",
            "hover thrust",
        ),
        (
            format!("{MINIMAL}duration = nan\n").replace("duration = 1.0\n", ""),
            "`duration`",
            "finite",
        ),
    ];
    for (text, key, reason) in cases {
        let e = parse_err(&text);
        assert!(
            e.contains("bad.toml") && e.contains(key) && e.contains(reason),
            "{key}: {e}"
        );
    }
    // A value of the wrong type is the parser's error, which names the key.
    let e = parse_err(&MINIMAL.replace("duration = 1.0", "duration = \"ten\""));
    assert!(e.contains("bad.toml") && e.contains("duration"), "{e}");
    // A negative latency is refused by the parser, naming the key.
    let e = parse_err(&format!("{MINIMAL}[plant]\nlatency_periods = -2\n"));
    assert!(e.contains("bad.toml") && e.contains("latency_periods"), "{e}");
    let e = parse_err(&MINIMAL.replace("\"none\"", "\"lqr\""));
    assert!(e.contains("lqr") && e.contains("control"), "{e}");
}

#[test]
fn a_model_states_what_the_controller_is_told_and_not_what_flies() {
    let sc = Scenario::from_toml_str(
        &format!(
            "{MINIMAL}[plant]\nixx = 0.03\narm_length = 0.25\n[model]\nixx = 0.02\nyaw_coefficient = 4e-5\n"
        ),
        "m.toml",
    )
    .unwrap();
    let (plant, model) = (sc.plant_params(), sc.model_params());
    assert_eq!((plant.ixx, model.ixx), (0.03, 0.02));
    assert_eq!((plant.yaw_coefficient, model.yaw_coefficient), (3.0e-5, 4e-5));
    // What the model does not state is the plant's.
    assert_eq!((plant.arm_length, model.arm_length), (0.25, 0.25));
    assert_eq!(plant.mass, model.mass);
    assert!(!sc.model.is_exact());
}

#[test]
fn an_unknown_name_lists_the_built_in_scenarios() {
    match Scenario::load("hoverr") {
        Err(ScenarioError::Unknown { name, known }) => {
            assert_eq!(name, "hoverr");
            assert!(known.contains("hover") && known.contains("spiral"));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_spiral_acceleration_is_the_second_derivative_of_its_position() {
    let spiral = Scenario::load("spiral").unwrap();
    let h = 1e-3;
    for t in [0.5, 7.3, 31.0, 55.5] {
        let p = |t: f64| spiral.reference.setpoint(t, &spiral.initial).position.unwrap();
        let (a, b, c) = (p(t - h), p(t), p(t + h));
        let acc = spiral
            .reference
            .setpoint(t, &spiral.initial)
            .acceleration
            .unwrap();
        for k in 0..2 {
            let numeric = (a[k] - 2.0 * b[k] + c[k]) / (h * h);
            assert!(
                (numeric - acc[k]).abs() < 1e-5,
                "t = {t}: {numeric} vs {}",
                acc[k]
            );
        }
    }
    assert_eq!(
        Scenario::load("step")
            .unwrap()
            .reference
            .setpoint(5.0, &spiral.initial)
            .acceleration,
        None
    );
}

#[test]
fn the_hold_reference_gives_the_start_position_and_zero_feed_forward() {
    let s = Scenario::load("hold-noise").unwrap();
    let sp = s.reference.setpoint(3.0, &s.initial);
    assert_eq!(sp.position, Some(s.initial.position));
    assert_eq!(sp.velocity, Some([0.0; 3]));
    assert_eq!(sp.acceleration, Some([0.0; 2]));
}

#[test]
fn the_spiral_velocity_is_the_derivative_of_its_position() {
    let s = Scenario::load("spiral").unwrap();
    let h = 1e-6;
    for t in [0.0, 3.7, 21.0, 55.5] {
        let (a, b, c) = (
            s.reference.setpoint(t - h, &s.initial),
            s.reference.setpoint(t, &s.initial),
            s.reference.setpoint(t + h, &s.initial),
        );
        let (pa, pc) = (a.position.unwrap(), c.position.unwrap());
        let v = b.velocity.unwrap();
        for i in 0..2 {
            assert!(((pc[i] - pa[i]) / (2.0 * h) - v[i]).abs() < 1e-6, "t {t}: {v:?}");
        }
        assert!(((c.altitude - a.altitude) / (2.0 * h) - v[2]).abs() < 1e-6);
    }
}

#[test]
fn a_scenario_longer_than_the_step_limit_is_refused_naming_duration() {
    let text = BUILTIN[2].1.replace("duration = 40.0", "duration = 1e12");
    let e = Scenario::from_toml_str(&text, "long.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("long.toml") && e.contains("duration") && e.contains("10000000"),
        "{e}"
    );
    // Validation is the same function whatever the source: a scenario built in code too.
    let mut s = Scenario::load("step").unwrap();
    s.period = 0.0;
    assert!(s.validate("setup").unwrap_err().to_string().contains("period"));
}

#[test]
fn a_planned_swap_is_read_and_a_bad_one_is_refused_naming_its_key() {
    let base = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/spiral.toml"),
    )
    .unwrap();
    let with = |swap: &str| base.replacen("duration = 60.0", &format!("duration = 60.0\nswap = [{swap}]"), 1);
    let s = Scenario::from_toml_str(
        &with(r#"{ at = 30.0, role = "controller", controller = "se3" }"#),
        "s.toml",
    )
    .unwrap();
    assert_eq!(s.swap.len(), 1);
    assert_eq!(
        (s.swap[0].at, s.swap[0].controller),
        (30.0, controller::ControllerKind::Se3)
    );
    for (swap, key) in [
        (
            r#"{ at = 30.0, role = "estimator", controller = "se3" }"#,
            "swap[0].role",
        ),
        (
            r#"{ at = 90.0, role = "controller", controller = "se3" }"#,
            "swap[0].at",
        ),
        (
            r#"{ at = 30.0, role = "controller", controller = "se3" }, { at = 20.0, role = "controller", controller = "pida" }"#,
            "swap[1].at",
        ),
    ] {
        let e = Scenario::from_toml_str(&with(swap), "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains(key), "{swap}: {e}");
    }
    assert!(
        Scenario::from_toml_str(
            &with(r#"{ at = 1.0, role = "controller", controller = "lqr" }"#),
            "s.toml"
        )
        .is_err()
    );
}

/// The error's key, for refusals that name one.
fn refused_key(e: ScenarioError) -> String {
    match e {
        ScenarioError::Invalid { key, .. } => key,
        ScenarioError::Parse { message, .. } => message,
        other => panic!("expected a refusal naming a key, got {other}"),
    }
}

#[test]
fn the_shipped_airframes_load_and_the_papers_is_the_default_plant() {
    use scenario::airframe::{Airframe, BUILTIN as AIRFRAMES};
    for (name, text) in AIRFRAMES {
        let on_disk = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../airframes/{name}.toml")),
        )
        .unwrap();
        assert_eq!(
            on_disk, text,
            "airframes/{name}.toml differs from the compiled-in copy"
        );
        let a = Airframe::load(name).unwrap();
        assert_eq!(a.name, name);
    }
    let paper = Airframe::load("paper")
        .unwrap()
        .apply(&plant::Params::default(), "t")
        .unwrap();
    assert_eq!(
        paper,
        plant::Params::default(),
        "airframes/paper.toml is today's plant, value for value"
    );
    let cf = Airframe::load("crazyflie")
        .unwrap()
        .apply(&plant::Params::default(), "t")
        .unwrap();
    assert_eq!(
        (cf.mass, cf.battery_cells, cf.motor_time_constant),
        (0.027, 1, 0.072)
    );
    // Each flies its own hover: the thrust ceiling is above the hover thrust with the battery's sag.
    for name in ["crazyflie", "hummingbird"] {
        let p = Airframe::load(name)
            .unwrap()
            .apply(&plant::Params::default(), "t")
            .unwrap();
        assert!(
            p.full_thrust_fraction_at_hover() * p.max_thrust > p.hover_thrust_per_rotor(),
            "{name}"
        );
    }
}

#[test]
fn a_scenario_takes_an_airframe_by_name_and_its_plant_table_overrides_it() {
    let text = format!("{MINIMAL}airframe = \"hummingbird\"\n[plant]\nmass = 0.55\nnoise_position = 0.0\n");
    let sc = Scenario::from_toml_str(&text, "t.toml").unwrap();
    assert_eq!(sc.plant.mass, 0.55, "[plant] overrides the airframe");
    assert_eq!(sc.plant.ixx, 3.65e-3, "the rest is the airframe's");
    assert_eq!(sc.plant.noise_position, 0.0);
    assert_eq!(sc.plant.noise_attitude, plant::Params::default().noise_attitude);
    // The resolved scenario goes over the wire as JSON and comes back the same.
    let back: Scenario = serde_json::from_str(&serde_json::to_string(&sc).unwrap()).unwrap();
    assert_eq!(back, sc);
    // --airframe: the airframe's values replace the scenario's, its sensors stay.
    let step = Scenario::load("step").unwrap();
    let cf = scenario::Airframe::load("crazyflie").unwrap();
    let on_cf = step.clone().with_airframe(&cf, "--airframe").unwrap();
    assert_eq!(
        (on_cf.plant.mass, on_cf.plant.noise_attitude),
        (0.027, step.plant.noise_attitude)
    );
    // A scenario whose controller model differs from its plant was written for its own airframe.
    let payload = Scenario::load("step-payload").unwrap();
    assert_eq!(
        refused_key(payload.with_airframe(&cf, "--airframe").unwrap_err()),
        "model"
    );
}

#[test]
fn bad_airframe_files_are_refused_naming_the_key() {
    use scenario::Airframe;
    let with = |body: &str| Airframe::from_toml_str(&format!("name = \"x\"\n[params]\n{body}\n"), "x.toml");
    assert_eq!(refused_key(with("mass = -0.5").unwrap_err()), "params.mass");
    // A motor that cannot lift the vehicle: four times 1 N against 0.8 kg · 9.81 m/s².
    assert_eq!(
        refused_key(with("max_thrust = 1.0").unwrap_err()),
        "params.max_thrust"
    );
    assert_eq!(
        refused_key(with("noise_position = 0.1").unwrap_err()),
        "params.noise_position"
    );
    let unknown = refused_key(with("masss = 0.8").unwrap_err());
    assert!(unknown.contains("masss"), "{unknown}");
    let e = Airframe::from_toml_str("name = \"x\"\nweight = 1\n[params]\n", "x.toml").unwrap_err();
    assert!(e.to_string().contains("weight"), "{e}");
    // A battery that sags below hover when full.
    assert_eq!(
        refused_key(with("battery_cells = 1\nbattery_resistance = 0.5").unwrap_err()),
        "params.battery_resistance"
    );
    match Airframe::load("no-such-airframe") {
        Err(ScenarioError::Unknown { known, .. }) => assert!(known.contains("crazyflie"), "{known}"),
        other => panic!("{other:?}"),
    }
    // A scenario naming an airframe that refuses its [plant] override names the scenario's key.
    let text = format!("{MINIMAL}airframe = \"crazyflie\"\n[plant]\nmax_thrust = 0.05\n");
    assert_eq!(
        refused_key(Scenario::from_toml_str(&text, "t.toml").unwrap_err()),
        "plant.max_thrust"
    );
}

#[test]
fn wind_is_read_checked_and_refused_on_a_plant_without_drag() {
    let windy = Scenario::load("spiral-wind").unwrap();
    assert_eq!(windy.wind.steady, [0.0, 3.0, 0.0]);
    assert!(windy.wind.dryden.is_some() && windy.plant.has_drag());
    let gust = Scenario::load("step-gust").unwrap();
    assert_eq!(gust.wind.gusts.len(), 1);
    let calm_plant = format!("{MINIMAL}[wind]\nsteady = [2.0, 0.0, 0.0]\n");
    assert_eq!(
        refused_key(Scenario::from_toml_str(&calm_plant, "t.toml").unwrap_err()),
        "wind"
    );
    let bad_gust = format!(
        "{MINIMAL}[plant]\ndrag_x = 0.01\n[[wind.gusts]]\nstart = 1.0\nlength = -1.0\nvelocity = [1.0, 0.0, 0.0]\n"
    );
    assert_eq!(
        refused_key(Scenario::from_toml_str(&bad_gust, "t.toml").unwrap_err()),
        "wind.gust.length"
    );
    let typo = format!("{MINIMAL}[wind]\nstedy = [2.0, 0.0, 0.0]\n");
    assert!(refused_key(Scenario::from_toml_str(&typo, "t.toml").unwrap_err()).contains("stedy"));
}

#[test]
fn a_file_too_large_to_be_a_scenario_is_refused_before_it_is_read() {
    let dir = std::env::temp_dir().join(format!("pida-scenario-large-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let big = dir.join("big.toml");
    let f = std::fs::File::create(&big).unwrap();
    f.set_len(scenario::MAX_FILE_BYTES + 1).unwrap();
    for e in [
        Scenario::from_path(&big).unwrap_err(),
        scenario::Airframe::from_path(&big).unwrap_err(),
    ] {
        assert!(e.to_string().contains("larger than"), "{e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

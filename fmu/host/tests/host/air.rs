//! The seed's two integers, the air parameters and wind inputs, an airframe FMU: each against the
//! native plant.

use super::*;

/// Every u64 seed reaches the plant: the two Integers `param.seed` (low 32 bits) and
/// `param.seed_high` (high 32 bits), each read as unsigned, give the native plant's draws for that
/// seed, and seeds that differ only in their high half draw differently.
#[test]
fn a_64_bit_seed_through_its_two_integers_draws_as_the_native_plant() {
    let out = vrs(&OUTPUTS);
    let run = |seed: u64| -> Vec<f64> {
        let mut inst = fmu().instantiate("seed64").unwrap();
        let (low, high) = ((seed & 0xFFFF_FFFF) as u32 as i32, (seed >> 32) as u32 as i32);
        inst.initialize(0.0, None, |i| {
            i.set_integer(&vrs(&["param.seed", "param.seed_high"]), &[low, high])
        })
        .unwrap();
        let mut t = 0.0;
        for _ in 0..200 {
            assert_eq!(inst.do_step(t, 1e-3).unwrap(), fmi2OK);
            t += 1e-3;
        }
        let mut got = vec![0.0; OUTPUTS.len()];
        inst.get_real(&out, &mut got).unwrap();
        got
    };
    for seed in [3, (1u64 << 40) + 3, u64::MAX, 1u64 << 32] {
        let mut plant = Plant::new(Params::default(), State::hover(0.0, 0.0, 50.0, 0.0), seed).unwrap();
        let mut meas = [0.0; 10];
        store(&mut meas, &plant.measure());
        let u = plant::hover_trim(&Params::default());
        for _ in 0..200 {
            plant.step(u, 1e-3).unwrap();
            store(&mut meas, &plant.measure());
        }
        let want = native_outputs(&plant, &meas);
        let got = run(seed);
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(
                g.to_bits(),
                w.to_bits(),
                "seed {seed}: {} is {g}, native {w}",
                OUTPUTS[i]
            );
        }
    }
    assert_ne!(
        run(3),
        run((1u64 << 40) + 3),
        "the high half must change the draws"
    );
}

/// Through our own host: the air's parameters and the wind inputs reach the plant bit for bit
/// (gusts and Dryden turbulence from the parameter slots, an outside wind added); a non-finite wind
/// input is refused where it is set and the previous wind kept.
#[test]
fn the_air_parameters_and_wind_inputs_fly_as_the_native_plant_and_bad_wind_is_refused() {
    use plant::wind::{Dryden, Gust, WindSettings};
    let params = Params {
        drag_x: 0.01,
        drag_y: 0.01,
        drag_z: 0.02,
        rotor_drag: 1.2e-4,
        rotor_inflow: 2.3e-4,
        motor_time_constant: 0.02,
        battery_cells: 3,
        ..Params::default()
    };
    let settings = WindSettings {
        steady: [2.0, 0.5, 0.0],
        gusts: vec![Gust {
            start: 0.3,
            length: 0.2,
            velocity: [0.0, 2.0, 0.0],
            returns: true,
        }],
        dryden: Some(Dryden {
            wind_at_6m: 7.7,
            altitude: 50.0,
            airspeed: 5.0,
        }),
        ..Default::default()
    };
    let outside = [0.4, -0.3, 0.1];
    let mut native = Plant::new(params.clone(), State::hover(0.0, 0.0, 50.0, 0.0), 1)
        .unwrap()
        .with_wind(settings.clone(), 1)
        .unwrap();
    native.set_wind_input(outside).unwrap();
    let mut inst = fmu().instantiate("air").unwrap();
    let reals: Vec<(&str, f64)> = vec![
        ("param.drag_x", 0.01),
        ("param.drag_y", 0.01),
        ("param.drag_z", 0.02),
        ("param.rotor_drag", 1.2e-4),
        ("param.rotor_inflow", 2.3e-4),
        ("param.motor_time_constant", 0.02),
        ("param.wind_north", 2.0),
        ("param.wind_east", 0.5),
        ("param.gust1_start", 0.3),
        ("param.gust1_length", 0.2),
        ("param.gust1_east", 2.0),
        ("param.dryden_wind_at_6m", 7.7),
        ("param.dryden_altitude", 50.0),
        ("param.dryden_airspeed", 5.0),
    ];
    inst.initialize(0.0, None, |i| {
        for (n, v) in &reals {
            i.set_real(&vrs(&[n]), &[*v])?;
        }
        i.set_integer(&vrs(&["param.battery_cells"]), &[3])?;
        i.set_boolean(&vrs(&["param.gust1_returns"]), &[true])
    })
    .unwrap();
    let wind_in = vrs(&["wind.north", "wind.east", "wind.down"]);
    inst.set_real(&wind_in, &outside).unwrap();
    let state_vrs = vrs(&OUTPUTS[..12]);
    let extra = vrs(&["rotor.omega1", "battery.soc", "battery.voltage"]);
    let mut got = vec![0.0; 12];
    let mut more = vec![0.0; 3];
    let mut t = 0.0;
    for k in 0..1500 {
        let u = thrust_at(k);
        inst.set_real(&vrs(&["F1", "F2", "F3", "F4"]), &u).unwrap();
        assert_eq!(inst.do_step(t, 1e-3).unwrap(), fmi2OK, "step {k}");
        native.step(u, 1e-3).unwrap();
        t += 1e-3;
        inst.get_real(&state_vrs, &mut got).unwrap();
        assert_eq!(got.as_slice(), native.state().x.as_slice(), "step {k}");
        inst.get_real(&extra, &mut more).unwrap();
        assert_eq!(
            more,
            [
                native.rotor_speeds()[0],
                native.state_of_charge(),
                native.battery_voltage()
            ],
            "step {k}"
        );
    }
    assert!(
        native.state().x[1].abs() > 1e-3,
        "the gust and the wind did not move the vehicle"
    );
    // A NaN wind from outside: refused where it is set (Discard), the previous wind kept.
    assert_eq!(
        inst.set_real(&wind_in, &[f64::NAN, 0.0, 0.0]).unwrap(),
        fmi2Discard
    );
    let mut w = [0.0; 3];
    inst.get_real(&wind_in, &mut w).unwrap();
    assert_eq!(w, outside);
    // A battery that cannot exist: refused when set, naming the parameter.
    let mut fresh = fmu().instantiate("bad-battery").unwrap();
    let r = fresh.initialize(0.0, None, |i| {
        i.set_real(&vrs(&["param.battery_soc"]), &[1.5]).map(|_| ())
    });
    assert!(r.is_err(), "a state of charge of 1.5 was taken");
}

/// `pida fmu --airframe`: the packaged FMU's parameters start from the airframe's values (the XML,
/// its GUID and `resources/airframe.json` agree), it flies as the native plant on that airframe bit
/// for bit in FMI 2 and FMI 3, and a resources file that does not match the description or is
/// malformed is refused at instantiation.
#[test]
fn an_airframe_fmu_starts_from_the_airframe_and_flies_as_the_native_plant() {
    use fmu_host::package::{FmiVersion, write_fmu_airframe};
    let lib = fmu_host::package::built_library().unwrap();
    let dir = std::env::temp_dir().join(format!("pida-fmu-airframe-{}", std::process::id()));
    let params = Params {
        mass: 0.5,
        ixx: 3.65e-3,
        iyy: 3.68e-3,
        izz: 7.03e-3,
        arm_length: 0.17,
        thrust_coefficient: 5.57e-6,
        max_thrust: 12.5,
        drag_x: 0.005,
        rotor_drag: 1.19e-4,
        motor_time_constant: 0.005,
        battery_cells: 3,
        ..Params::default()
    };
    for (version, file) in [(FmiVersion::Two, "af2.fmu"), (FmiVersion::Three, "af3.fmu")] {
        let archive = dir.join(file);
        write_fmu_airframe(&lib, &archive, version, Some(&params)).unwrap();
        let fmu = Fmu::open(&archive).unwrap();
        let vr = |n: &str| fmu.vr(n).unwrap();
        let start = |n: &str| -> f64 { fmu.var(n).unwrap().start.as_deref().unwrap().parse().unwrap() };
        assert_eq!(
            [start("param.mass"), start("F1")],
            [0.5, 0.5 * 9.81 / 4.0],
            "{file}: the description's start values are the airframe's"
        );
        let mut inst = fmu.instantiate("airframe").unwrap();
        inst.initialize(0.0, None, |_| Ok(())).unwrap();
        // What the instance holds before anything is set: the description's start values.
        let mut got = [0.0; 2];
        inst.get_real(&[vr("param.mass"), vr("F1")], &mut got).unwrap();
        assert_eq!(
            got,
            [0.5, 0.5 * 9.81 / 4.0],
            "{file}: the instance starts from the airframe"
        );
        let mut native = Plant::new(params.clone(), State::hover(0.0, 0.0, 50.0, 0.0), 1).unwrap();
        let states: Vec<u32> = OUTPUTS[..12].iter().map(|n| vr(n)).collect();
        let mut x = vec![0.0; 12];
        let mut t = 0.0;
        for k in 0..500 {
            assert_eq!(inst.do_step(t, 1e-3).unwrap(), fmi2OK);
            native.step(plant::hover_trim(&params), 1e-3).unwrap();
            t += 1e-3;
            inst.get_real(&states, &mut x).unwrap();
            assert_eq!(x.as_slice(), native.state().x.as_slice(), "{file} step {k}");
        }
        assert!(native.state_of_charge() < 1.0);
    }
    // The default FMU's description with an airframe's resources: the GUIDs disagree, refused;
    // a malformed resources file too.
    let plain = dir.join("plain");
    fmu_host::package::write_dir(&lib, &plain).unwrap();
    std::fs::create_dir_all(plain.join("resources")).unwrap();
    for text in [
        fmu::airframe::resource_json(&params),
        "{\"mass\": \"heavy\"}".to_owned(),
    ] {
        std::fs::write(plain.join("resources").join(fmu::airframe::FILE), text).unwrap();
        let fmu = Fmu::open(&plain).unwrap();
        assert!(fmu.instantiate("mismatch").is_err());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

//! The FMU through the C ABI, driven by our host: bit-identity with the native plant, the standard's
//! state machine, Instantiate's checks, FMU state, instances and threads, non-finite inputs.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::path::PathBuf;
use std::sync::OnceLock;

use fmu::sys::*;
use fmu_host::{Fmu, Instance};
use plant::{Params, Plant, State};

/// The FMU unpacked once per test process.
fn fmu() -> &'static Fmu {
    static FMU: OnceLock<Fmu> = OnceLock::new();
    FMU.get_or_init(|| {
        let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
        let dir: PathBuf = std::env::temp_dir().join(format!("pida-fmu-test-{}", std::process::id()));
        fmu_host::package::write_dir(&lib, &dir).unwrap();
        Fmu::open(&dir).unwrap()
    })
}

const OUTPUTS: [&str; 27] = [
    "x",
    "y",
    "z",
    "u",
    "v",
    "w",
    "phi",
    "theta",
    "psi",
    "p",
    "q",
    "r",
    "altitude",
    "meas.phi",
    "meas.theta",
    "meas.psi",
    "meas.p",
    "meas.q",
    "meas.r",
    "meas.altitude",
    "meas.x",
    "meas.y",
    "meas.z",
    "applied.F1",
    "applied.F2",
    "applied.F3",
    "applied.F4",
];

fn vrs(names: &[&str]) -> Vec<u32> {
    names.iter().map(|n| fmu().vr(n).unwrap()).collect()
}

/// A time-varying thrust profile that moves every state.
fn thrust_at(k: usize) -> [f64; 4] {
    let t = k as f64 * 1e-3;
    let h = 1.962;
    [
        h + 0.02 * (t * 1.3).sin(),
        h + 0.03 * (t * 0.7).cos(),
        h - 0.01 * t.sin(),
        h + 0.015 * (t * 2.1).sin(),
    ]
}

fn native_outputs(plant: &Plant, meas: &[f64; 10]) -> Vec<f64> {
    let s = plant.state();
    let mut v: Vec<f64> = s.x.iter().copied().collect();
    v.push(s.altitude());
    v.extend_from_slice(meas);
    v.extend_from_slice(&plant.applied_thrust());
    v
}

/// Which sensor groups delivered this sample (attitude, rates, altitude, position): the FMU's
/// `meas.*_valid` outputs.
fn validity(m: &plant::Measurement) -> [bool; 4] {
    [
        m.attitude.is_some(),
        m.rates.is_some(),
        m.altitude.is_some(),
        m.position.is_some(),
    ]
}

fn store(meas: &mut [f64; 10], m: &plant::Measurement) {
    if let Some(a) = m.attitude {
        meas[0..3].copy_from_slice(&a);
    }
    if let Some(r) = m.rates {
        meas[3..6].copy_from_slice(&r);
    }
    if let Some(h) = m.altitude {
        meas[6] = h;
    }
    if let Some(p) = m.position {
        meas[7..10].copy_from_slice(&p);
    }
}

fn started(name: &str) -> Instance<'static> {
    let mut inst = fmu().instantiate(name).unwrap();
    inst.initialize(0.0, None, |i| {
        // Dropout in bursts and a latency, so the held-value logic and the samples in flight are
        // exercised too.
        i.set_real(
            &vrs(&[
                "param.dropout_attitude",
                "param.dropout_rates",
                "param.dropout_altitude",
                "param.dropout_position",
                "param.dropout_burst_length",
            ]),
            &[0.05, 0.05, 0.05, 0.05, 3.0],
        )?;
        i.set_integer(&vrs(&["param.latency_periods"]), &[2]).map(|_| ())
    })
    .unwrap();
    inst
}

#[test]
fn sixty_seconds_through_the_c_abi_match_the_native_plant_bit_for_bit() {
    let mut params = Params {
        dropout_burst_length: 3.0,
        latency_periods: 2,
        ..Params::default()
    };
    params.set_dropout(0.05);
    let mut plant = Plant::new(params, State::hover(0.0, 0.0, 50.0, 0.0), 1).unwrap();
    // Before a sample arrives (the latency) the FMU's sensor outputs hold their initial reading.
    let mut meas = [0.0; 10];
    plant::Measurement::noiseless(plant.state()).store_into(&mut meas);
    store(&mut meas, &plant.measure());
    let mut inst = started("bit-identity");
    let (out_vrs, in_vrs) = (vrs(&OUTPUTS), vrs(&["F1", "F2", "F3", "F4"]));
    let valid_vrs = vrs(&[
        "meas.attitude_valid",
        "meas.rates_valid",
        "meas.altitude_valid",
        "meas.position_valid",
    ]);
    let mut got = vec![0.0; OUTPUTS.len()];
    let mut t = 0.0;
    let mut dropped = 0usize;
    // Every step, every real output and every validity flag.
    for k in 0..60_000 {
        let u = thrust_at(k);
        inst.set_real(&in_vrs, &u).unwrap();
        assert_eq!(inst.do_step(t, 1e-3).unwrap(), fmi2OK, "step {k}");
        plant.step(u, 1e-3).unwrap();
        let m = plant.measure();
        store(&mut meas, &m);
        t += 1e-3;
        inst.get_real(&out_vrs, &mut got).unwrap();
        let want = native_outputs(&plant, &meas);
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(
                g.to_bits(),
                w.to_bits(),
                "step {k}: {} is {g}, native {w}",
                OUTPUTS[i]
            );
        }
        let flags = inst.get_boolean(&valid_vrs).unwrap();
        assert_eq!(flags, validity(&m), "step {k}: validity flags");
        dropped += flags.iter().filter(|v| !**v).count();
    }
    // 5 % dropout per group over 60,000 samples: the flags really were exercised both ways.
    assert!((8_000..16_000).contains(&dropped), "{dropped} groups dropped");
}

/// Calls through the raw C table; each row: what to do, the status it must return.
#[test]
fn illegal_call_orders_return_errors_and_never_crash() {
    let f = fmu().fns().unwrap();
    let vr_f1 = fmu().vr("F1").unwrap();
    let vr_mass = fmu().vr("param.mass").unwrap();
    let one = [1.0f64];
    let mut out = [0.0f64];
    unsafe {
        // NULL component: every function refuses.
        let null = std::ptr::null_mut();
        assert_eq!((f.fmi2DoStep)(null, 0.0, 1e-3, 1), fmi2Error);
        assert_eq!((f.fmi2Terminate)(null), fmi2Error);
        assert_eq!((f.fmi2GetReal)(null, &vr_f1, 1, out.as_mut_ptr()), fmi2Error);
        assert_eq!((f.fmi2SetReal)(null, &vr_f1, 1, one.as_ptr()), fmi2Error);
        assert_eq!((f.fmi2EnterInitializationMode)(null), fmi2Error);
        (f.fmi2FreeInstance)(null);

        let inst = fmu().instantiate("illegal").unwrap();
        let c = inst.component();
        // Instantiated: no DoStep, no GetReal, no ExitInitializationMode, no Terminate.
        assert_eq!((f.fmi2DoStep)(c, 0.0, 1e-3, 1), fmi2Error);
        assert_eq!((f.fmi2GetReal)(c, &vr_f1, 1, out.as_mut_ptr()), fmi2Error);
        assert_eq!((f.fmi2ExitInitializationMode)(c), fmi2Error);
        assert_eq!((f.fmi2Terminate)(c), fmi2Error);
        assert_eq!((f.fmi2SetupExperiment)(c, 0, 0.0, 0.0, 0, 0.0), fmi2OK);
        assert_eq!((f.fmi2EnterInitializationMode)(c), fmi2OK);
        // Initialization mode: no DoStep, no second Enter.
        assert_eq!((f.fmi2DoStep)(c, 0.0, 1e-3, 1), fmi2Error);
        assert_eq!((f.fmi2EnterInitializationMode)(c), fmi2Error);
        assert_eq!((f.fmi2ExitInitializationMode)(c), fmi2OK);
        // Step complete: unknown VR, NULL arrays, wrong time, zero step, fixed parameter.
        let unknown = 100_000u32;
        assert_eq!((f.fmi2GetReal)(c, &unknown, 1, out.as_mut_ptr()), fmi2Error);
        assert_eq!(
            (f.fmi2GetReal)(c, std::ptr::null(), 1, out.as_mut_ptr()),
            fmi2Error
        );
        assert_eq!((f.fmi2SetReal)(c, &vr_f1, 1, std::ptr::null()), fmi2Error);
        assert_eq!((f.fmi2SetReal)(c, &vr_mass, 1, one.as_ptr()), fmi2Error);
        let vr_seed = fmu().vr("param.seed").unwrap();
        let int_one = [1i32];
        assert_eq!(
            (f.fmi2SetReal)(c, &vr_seed, 1, one.as_ptr()),
            fmi2Error,
            "seed is an Integer"
        );
        assert_eq!(
            (f.fmi2GetInteger)(c, &vr_f1, 1, int_one.as_ptr().cast_mut()),
            fmi2Error,
            "F1 is a Real"
        );
        assert_eq!(
            (f.fmi2DoStep)(c, 0.5, 1e-3, 1),
            fmi2Error,
            "wrong communication point"
        );
        assert_eq!((f.fmi2DoStep)(c, 0.0, 0.0, 1), fmi2Error, "zero step");
        assert_eq!((f.fmi2DoStep)(c, 0.0, -1e-3, 1), fmi2Error, "negative step");
        assert_eq!((f.fmi2CancelStep)(c), fmi2Error);
        assert_eq!(
            (f.fmi2GetDirectionalDerivative)(c, &vr_f1, 1, &vr_f1, 1, one.as_ptr(), out.as_mut_ptr()),
            fmi2Error
        );
        assert_eq!(
            (f.fmi2DoStep)(c, 0.0, 1e-3, 1),
            fmi2OK,
            "the refused calls changed nothing"
        );
        let mut s = 0.0;
        assert_eq!((f.fmi2GetRealStatus)(c, fmi2LastSuccessfulTime, &mut s), fmi2OK);
        assert_eq!(s, 1e-3);
        assert_eq!((f.fmi2Terminate)(c), fmi2OK);
        // Terminated: no input, no step, no second Terminate; outputs still readable.
        assert_eq!((f.fmi2SetReal)(c, &vr_f1, 1, one.as_ptr()), fmi2Error);
        assert_eq!((f.fmi2DoStep)(c, 1e-3, 1e-3, 1), fmi2Error);
        assert_eq!((f.fmi2Terminate)(c), fmi2Error);
        assert_eq!((f.fmi2GetReal)(c, &vr_f1, 1, out.as_mut_ptr()), fmi2OK);
        // Reset brings it back to Instantiated.
        assert_eq!((f.fmi2Reset)(c), fmi2OK);
        assert_eq!((f.fmi2DoStep)(c, 0.0, 1e-3, 1), fmi2Error);
        let lines = inst.log_lines();
        assert!(
            lines.iter().any(|l| l.contains("illegal call sequence")),
            "{lines:?}"
        );
        assert!(
            lines.iter().any(|l| l.contains("unknown value reference")),
            "{lines:?}"
        );
    }
}

#[test]
fn instantiate_refuses_wrong_guid_null_logger_empty_name_and_unknown_interface_types() {
    let fmu = fmu();
    let e = fmu
        .instantiate_with("x", "{00000000-0000-0000-0000-000000000000}", fmi2CoSimulation)
        .err()
        .unwrap();
    assert!(e.to_string().contains("wrong GUID"), "{e}");
    let e = fmu
        .instantiate_with("", &fmu.guid, fmi2CoSimulation)
        .err()
        .unwrap();
    assert!(e.to_string().contains("name"), "{e}");
    let e = fmu.instantiate_with("me", &fmu.guid, 7).err().unwrap();
    assert!(e.to_string().contains("unknown interface type 7"), "{e}");
    assert!(fmu.instantiate_with("me", &fmu.guid, fmi2ModelExchange).is_ok());
    // NULL logger and NULL callbacks: NULL, and no crash (there is nobody to log to).
    let f = fmu.fns().unwrap();
    let cb = fmi2CallbackFunctions {
        logger: None,
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: std::ptr::null_mut(),
    };
    let guid = std::ffi::CString::new(fmu.guid.clone()).unwrap();
    unsafe {
        assert!(
            (f.fmi2Instantiate)(
                c"n".as_ptr(),
                fmi2CoSimulation,
                guid.as_ptr(),
                std::ptr::null(),
                &cb,
                0,
                0
            )
            .is_null()
        );
        assert!(
            (f.fmi2Instantiate)(
                c"n".as_ptr(),
                fmi2CoSimulation,
                guid.as_ptr(),
                std::ptr::null(),
                std::ptr::null(),
                0,
                0
            )
            .is_null()
        );
        assert!(
            (f.fmi2Instantiate)(
                std::ptr::null(),
                fmi2CoSimulation,
                guid.as_ptr(),
                std::ptr::null(),
                std::ptr::null(),
                0,
                0
            )
            .is_null()
        );
    }
}

#[test]
fn resource_uris_are_percent_decoded_in_both_file_forms() {
    assert_eq!(
        fmu::export::resource_path("file:///tmp/a%20b/resources").as_deref(),
        Some("/tmp/a b/resources")
    );
    assert_eq!(
        fmu::export::resource_path("file:/tmp/x").as_deref(),
        Some("/tmp/x")
    );
    assert_eq!(fmu::export::resource_path("http://x/y"), None);
}

fn run(inst: &mut Instance<'_>, from: usize, to: usize) -> Vec<f64> {
    let (out_vrs, in_vrs) = (vrs(&OUTPUTS), vrs(&["F1", "F2", "F3", "F4"]));
    let mut trace = Vec::new();
    let mut got = vec![0.0; OUTPUTS.len()];
    for k in from..to {
        inst.set_real(&in_vrs, &thrust_at(k)).unwrap();
        assert_eq!(inst.do_step(k as f64 * 1e-3, 1e-3).unwrap(), fmi2OK);
        inst.get_real(&out_vrs, &mut got).unwrap();
        trace.extend_from_slice(&got);
    }
    trace
}

#[test]
fn fmu_state_rolls_back_and_serialises_bit_identically() {
    let mut a = started("state");
    run(&mut a, 0, 5000);
    let saved = a.get_state().unwrap();
    let first = run(&mut a, 5000, 7000);
    a.set_state(&saved).unwrap();
    let again = run(&mut a, 5000, 7000);
    assert_eq!(first, again, "set back to t = 5 s and rerun: not bit-identical");
    // Serialise, free, deserialise into a fresh instance.
    let bytes = a.serialize_state(&saved).unwrap();
    a.free_state(saved).unwrap();
    drop(a);
    let mut b = fmu().instantiate("fresh").unwrap();
    let restored = b.deserialize_state(&bytes).unwrap();
    b.set_state(&restored).unwrap();
    assert_eq!(
        run(&mut b, 5000, 7000),
        first,
        "a deserialised state does not replay"
    );
    // Garbage is refused.
    assert!(b.deserialize_state(b"not a state").is_err());
    let mut tampered = bytes.clone();
    tampered[40] ^= 1;
    assert!(
        b.deserialize_state(&tampered).is_err(),
        "a state with another GUID must be refused"
    );
}

#[test]
fn instances_are_independent_interleaved_and_across_threads() {
    let mut alone = started("alone");
    let reference = run(&mut alone, 0, 2000);
    let (mut a, mut b) = (started("a"), started("b"));
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    for k in (0..2000).step_by(100) {
        ta.extend(run(&mut a, k, k + 100));
        tb.extend(run(&mut b, k, k + 100));
    }
    assert_eq!(ta, reference);
    assert_eq!(tb, reference);
    let traces: Vec<Vec<f64>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..2)
            .map(|i| s.spawn(move || run(&mut started(&format!("thread{i}")), 0, 2000)))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert!(traces.iter().all(|t| *t == reference));
}

#[test]
fn non_finite_inputs_are_discarded_and_the_previous_value_kept() {
    let mut inst = started("nan");
    let f1 = vrs(&["F1"]);
    inst.set_real(&f1, &[2.5]).unwrap();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let e = inst.set_real(&f1, &[bad]);
        assert_eq!(
            e.ok(),
            Some(fmi2Discard),
            "SetReal({bad}) must return fmi2Discard"
        );
    }
    let mut v = [0.0];
    inst.get_real(&f1, &mut v).unwrap();
    assert_eq!(v[0], 2.5);
    assert_eq!(inst.do_step(0.0, 1e-3).unwrap(), fmi2OK);
    assert!(inst.log_lines().iter().any(|l| l.contains("must be finite")));
}

#[test]
fn a_step_into_the_euler_singularity_is_discarded_and_reported() {
    let mut inst = fmu().instantiate("tumble").unwrap();
    inst.initialize(0.0, None, |i| {
        // Pitching at 20 rad/s from 80°: θ reaches 90° within the first step.
        i.set_real(&vrs(&["initial.theta", "initial.q"]), &[80f64.to_radians(), 20.0])
            .map(|_| ())
    })
    .unwrap();
    assert_eq!(inst.do_step(0.0, 0.1).unwrap(), fmi2Discard);
    let f = fmu().fns().unwrap();
    let (mut term, mut last) = (0, -1.0);
    unsafe {
        assert_eq!(
            (f.fmi2GetBooleanStatus)(inst.component(), fmi2Terminated, &mut term),
            fmi2OK
        );
        assert_eq!(
            (f.fmi2GetRealStatus)(inst.component(), fmi2LastSuccessfulTime, &mut last),
            fmi2OK
        );
    }
    assert_eq!((term, last), (fmi2True, 0.0));
    let mut theta = [0.0];
    inst.get_real(&vrs(&["theta"]), &mut theta).unwrap();
    assert_eq!(
        theta[0],
        80f64.to_radians(),
        "the state of the step's start is kept"
    );
}

#[test]
fn the_model_description_is_generated_from_the_table() {
    let md = fmu::xml::model_description();
    let vars = fmu::vars::variables();
    assert_eq!(md.matches("<ScalarVariable ").count(), vars.len());
    assert!(md.contains(fmu::xml::guid()));
    let outputs = vars
        .iter()
        .filter(|v| v.causality == fmu::vars::Causality::Output)
        .count();
    let structure = &md[md.find("<ModelStructure>").unwrap()..];
    // Outputs and InitialUnknowns list every output, Derivatives and InitialUnknowns the 12 der(…).
    assert_eq!(
        structure.matches("<Unknown ").count(),
        2 * outputs + 2 * 12,
        "Outputs, Derivatives, InitialUnknowns"
    );
    // Every plant parameter is a parameter of the FMU.
    for p in [
        "param.mass",
        "param.max_thrust",
        "param.noise_attitude",
        "param.max_internal_step",
        "param.seed",
        "param.gyroscopic",
    ] {
        assert!(fmu().vr(p).is_ok(), "{p}");
    }
}

#[test]
fn only_fmi_functions_are_exported() {
    let lib = fmu_host::package::built_library().unwrap();
    let out = std::process::Command::new("nm")
        .args(["-D", "--defined-only"])
        .arg(&lib)
        .output()
        .unwrap();
    assert!(out.status.success(), "nm failed");
    let text = String::from_utf8_lossy(&out.stdout);
    let symbols: Vec<&str> = text.lines().filter_map(|l| l.split_whitespace().nth(2)).collect();
    assert!(symbols.len() >= 33, "too few exports: {symbols:?}");
    let foreign: Vec<&&str> = symbols
        .iter()
        .filter(|s| !s.starts_with("fmi2") && !s.starts_with("fmi3"))
        .collect();
    assert!(
        foreign.is_empty(),
        "exported besides fmi2* and fmi3*: {foreign:?}"
    );
    // FMI 2: the 25 common, 9 CS and 10 ME functions; FMI 3: all 75 of the standard (each checked
    // against the header's signature in fmu/tests/abi.rs).
    let count = |p: &str| symbols.iter().filter(|s| s.starts_with(p)).count();
    assert_eq!((count("fmi2"), count("fmi3")), (44, 75), "{symbols:?}");
}

#[test]
fn log_messages_reach_the_host_verbatim_through_printf() {
    let mut inst = fmu().instantiate("percent").unwrap();
    let f = fmu().fns().unwrap();
    // An unknown category name with printf directives in it: the FMU must escape them.
    let cat = c"100%s%d%n";
    let cats = [cat.as_ptr()];
    let s = unsafe { (f.fmi2SetDebugLogging)(inst.component(), fmi2True, 1, cats.as_ptr()) };
    assert_eq!(s, fmi2Error);
    let lines = inst.log_lines();
    assert!(lines.iter().any(|l| l.contains("`100%s%d%n`")), "{lines:?}");
    // Declared categories are accepted, and logFmiCall then reports calls.
    let cats = [c"logFmiCall".as_ptr()];
    assert_eq!(
        unsafe { (f.fmi2SetDebugLogging)(inst.component(), fmi2True, 1, cats.as_ptr()) },
        fmi2OK
    );
    inst.initialize(0.0, None, |_| Ok(())).unwrap();
    assert!(
        inst.log_lines()
            .iter()
            .any(|l| l.contains("fmi2ExitInitializationMode"))
    );
}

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

//! The FMI 3.0 Co-Simulation twin through our host: the same model as the FMI 2 FMU, bit for bit,
//! over 60 s of a varying input signal; FMU state save, restore and serialisation; the
//! instantiation checks; the calls the standard's state machine forbids.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::sync::OnceLock;

use fmu_host::package::FmiVersion;
use fmu_host::{Fmu, Instance};

mod common;

fn open(version: FmiVersion) -> Fmu {
    let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
    let dir = std::env::temp_dir().join(format!("pida-fmu-fmi3-test-{}-{version:?}", std::process::id()));
    fmu_host::package::write_dir_version(&lib, &dir, version).unwrap();
    Fmu::open(&dir).unwrap()
}

fn fmu2() -> &'static Fmu {
    static F: OnceLock<Fmu> = OnceLock::new();
    F.get_or_init(|| open(FmiVersion::Two))
}

fn fmu3() -> &'static Fmu {
    static F: OnceLock<Fmu> = OnceLock::new();
    F.get_or_init(|| open(FmiVersion::Three))
}

const OUTPUTS: [&str; 20] = [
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
    "meas.q",
    "meas.altitude",
    "meas.x",
    "applied.F1",
    "applied.F4",
    "roll_disturbance",
];

/// Runs `steps` steps of 1 ms with the cross-check signal (disturbance on, noise on), recording
/// every output at every communication point.
fn run(inst: &mut Instance<'_>, fmu: &Fmu, from: usize, steps: usize) -> Vec<f64> {
    let inputs: Vec<u32> = ["F1", "F2", "F3", "F4"]
        .iter()
        .map(|n| fmu.vr(n).unwrap())
        .collect();
    let outputs: Vec<u32> = OUTPUTS.iter().map(|n| fmu.vr(n).unwrap()).collect();
    let trim = plant::hover_trim(&plant::Params::default());
    let mut rec = Vec::new();
    let mut y = [0.0; OUTPUTS.len()];
    for n in from..from + steps {
        let t = n as f64 * 1e-3;
        // The cross-check signal, sped up sixfold so 60 s see it ten times.
        inst.set_real(&inputs, &fmu_host::cross_check::thrust_at((t * 6.0) % 10.0, trim))
            .unwrap();
        assert_eq!(inst.do_step(t, 1e-3).unwrap(), fmu::sys::fmi2OK, "step {n}");
        inst.get_real(&outputs, &mut y).unwrap();
        rec.extend_from_slice(&y);
    }
    rec
}

fn started(fmu: &'static Fmu, name: &str) -> Instance<'static> {
    let mut inst = fmu.instantiate(name).unwrap();
    let seed = fmu.vr("param.seed").unwrap();
    inst.initialize(0.0, None, |i| i.set_integer(&[seed], &[7]))
        .unwrap();
    inst
}

#[test]
fn sixty_seconds_of_the_fmi3_fmu_equal_the_fmi2_fmu_bit_for_bit() {
    assert_eq!((fmu2().fmi_version(), fmu3().fmi_version()), (2, 3));
    assert_eq!(fmu2().guid, fmu3().guid, "one table, one token");
    let a = run(&mut started(fmu2(), "two"), fmu2(), 0, 60_000);
    let b = run(&mut started(fmu3(), "three"), fmu3(), 0, 60_000);
    assert_eq!(a.len(), b.len());
    let first = a.iter().zip(&b).position(|(x, y)| x.to_bits() != y.to_bits());
    assert_eq!(first, None, "first difference at value {first:?}");
    assert!(a.iter().all(|v| v.is_finite()));
    // FMI 3's independent variable reads the time.
    let mut t = [0.0];
    let inst = started(fmu3(), "time");
    inst.get_real(&[fmu::fmi3::time_vr()], &mut t).unwrap();
    assert_eq!(t[0], 0.0);
}

#[test]
fn fmi3_state_rolls_back_and_serialises_bit_identically() {
    let mut inst = started(fmu3(), "state");
    run(&mut inst, fmu3(), 0, 1000);
    let saved = inst.get_state().unwrap();
    let ahead = run(&mut inst, fmu3(), 1000, 1500);
    inst.set_state(&saved).unwrap();
    assert_eq!(
        run(&mut inst, fmu3(), 1000, 1500),
        ahead,
        "restored state replays"
    );
    let bytes = inst.serialize_state(&saved).unwrap();
    inst.free_state(saved).unwrap();
    let mut other = started(fmu3(), "elsewhere");
    let restored = other.deserialize_state(&bytes).unwrap();
    other.set_state(&restored).unwrap();
    assert_eq!(
        run(&mut other, fmu3(), 1000, 1500),
        ahead,
        "deserialised state replays"
    );
    other.free_state(restored).unwrap();
    // A state of the FMI 2 FMU is the same model's: it restores into the FMI 3 one.
    let mut two = started(fmu2(), "two");
    run(&mut two, fmu2(), 0, 1000);
    let s2 = two.get_state().unwrap();
    let bytes2 = two.serialize_state(&s2).unwrap();
    let into3 = other.deserialize_state(&bytes2).unwrap();
    other.set_state(&into3).unwrap();
    assert_eq!(run(&mut other, fmu3(), 1000, 1500), ahead);
    // Garbage is refused with a reason.
    let e = other.deserialize_state(b"not a state").err().unwrap();
    // The FMU's own log line names the FMI 3 function (the FMU-state bodies are shared with FMI 2).
    assert!(
        e.to_string()
            .contains("fmi3DeserializeFMUState: serialized FMU state"),
        "{e}"
    );
}

#[test]
fn fmi3_calls_out_of_order_and_bad_arguments_are_errors_with_a_reason() {
    let e = fmu3()
        .instantiate_with(
            "x",
            "{00000000-0000-0000-0000-000000000000}",
            fmu::sys::fmi2CoSimulation,
        )
        .err()
        .unwrap();
    assert!(e.to_string().contains("wrong instantiation token"), "{e}");
    let e = fmu3()
        .instantiate_with("", &fmu3().guid, fmu::sys::fmi2CoSimulation)
        .err()
        .unwrap();
    assert!(e.to_string().contains("name"), "{e}");
    // Before initialisation: no step, no outputs.
    let mut inst = fmu3().instantiate("order").unwrap();
    let e = inst.do_step(0.0, 1e-3).unwrap_err();
    assert!(e.to_string().contains("illegal call sequence: fmi3DoStep"), "{e}");
    let x = fmu3().vr("x").unwrap();
    let mut y = [0.0];
    assert!(
        inst.get_real(&[x], &mut y)
            .unwrap_err()
            .to_string()
            .contains("illegal call sequence")
    );
    inst.initialize(0.0, Some(1.0), |_| Ok(())).unwrap();
    // No event mode in this FMU; parameters are fixed after initialisation; outputs cannot be set;
    // time is not settable; non-finite inputs are discarded; steps past the stop time are errors.
    let e = inst.enter_event_mode3().unwrap_err();
    assert!(e.to_string().contains("no event mode"), "{e}");
    let mass = fmu3().vr("param.mass").unwrap();
    assert!(
        inst.set_real(&[mass], &[1.0])
            .unwrap_err()
            .to_string()
            .contains("fixed after initialisation")
    );
    assert!(
        inst.set_real(&[x], &[1.0])
            .unwrap_err()
            .to_string()
            .contains("output")
    );
    let t = fmu::fmi3::time_vr();
    assert!(
        inst.set_real(&[t], &[1.0])
            .unwrap_err()
            .to_string()
            .contains("independent variable")
    );
    let f1 = fmu3().vr("F1").unwrap();
    assert_eq!(inst.set_real(&[f1], &[f64::NAN]).unwrap(), fmu::sys::fmi2Discard);
    let e = inst.do_step(0.0, 2.0).unwrap_err();
    assert!(e.to_string().contains("stop time"), "{e}");
    inst.terminate().unwrap();
    assert!(inst.do_step(0.0, 1e-3).is_err());
    // Reset: back to Instantiated, the start values back.
    inst.reset().unwrap();
    inst.initialize(0.0, None, |_| Ok(())).unwrap();
    assert_eq!(inst.do_step(0.0, 1e-3).unwrap(), fmu::sys::fmi2OK);
}

/// FMPy (a host we did not write): validation of the FMI 3 description, and FMPy's simulation of
/// the FMI 3 FMU equal to its simulation of the FMI 2 one, bit for bit, for a 60 s input signal
/// (`tests/fmi3_fmpy.py`). Fails, never skips, when the venv is missing.
#[test]
fn fmpy_validates_the_fmi3_fmu_and_simulates_it_as_the_fmi2_one() {
    let lib = fmu_host::package::built_library().unwrap();
    let dir = std::env::temp_dir().join(format!("pida-fmu-fmi3-fmpy-{}", std::process::id()));
    let (a, b) = (dir.join("quadcopter.fmu"), dir.join("quadcopter-fmi3.fmu"));
    fmu_host::package::write_fmu_version(&lib, &a, FmiVersion::Two).unwrap();
    fmu_host::package::write_fmu_version(&lib, &b, FmiVersion::Three).unwrap();
    let text = common::run_script("fmi3_fmpy.py", &[&a, &b]);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        text.contains("validate fmi3: ok") && text.contains("simulate fmi3 = fmi2: ok"),
        "{text}"
    );
    println!("{text}");
}

/// FMI 3 intermediate update and early return through FMPy's FMI 3 API
/// (`tests/fmi3_intermediate.py`): the sub-steps reported equal 1 ms steps bit for bit and change
/// nothing; inside the callback only the intermediate variables can be read; an early return ends
/// the step at the first sub-step from the time asked for.
#[test]
fn fmi3_intermediate_update_reports_every_sub_step_and_an_early_return_stops_there() {
    let lib = fmu_host::package::built_library().unwrap();
    let dir = std::env::temp_dir().join(format!("pida-fmu-fmi3-iu-{}", std::process::id()));
    let archive = dir.join("quadcopter-fmi3.fmu");
    fmu_host::package::write_fmu_version(&lib, &archive, FmiVersion::Three).unwrap();
    let text = common::run_script("fmi3_intermediate.py", &[&archive]);
    let _ = std::fs::remove_dir_all(&dir);
    for line in [
        "intermediate update: ok, 1536 sub-steps",
        "intermediate update refusals: ok",
        "early return: ok",
    ] {
        assert!(text.contains(line), "{line} missing:\n{text}");
    }
    println!("{text}");
}

//! The standard's state machine and its refusals: call orders, Instantiate's checks, resource URIs,
//! FMU state, instances and threads, non-finite inputs, the Euler singularity.

use super::*;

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

//! Property test of the FMI boundary: random sequences of FMI 2.0 calls (set/get of any value
//! reference, including ones that do not exist, values including NaN and ±∞, doStep at any time and
//! step size, reset, terminate, initialisation in any order, FMU state get/set/free/serialise and
//! deserialisation of mangled bytes) never crash the host process, every call returns a defined
//! status, and afterwards the instance is usable again: fmi2Reset succeeds and a normal initialisation
//! and step follow. Cases: `PROPTEST_CASES` (default 4,096 sequences of up to 60 calls).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::path::PathBuf;
use std::sync::OnceLock;

use fmu::sys::*;
use fmu_host::Fmu;
use proptest::prelude::*;

mod common;
use common::fuzz::{Call, call};

fn fmu() -> &'static Fmu {
    static FMU: OnceLock<Fmu> = OnceLock::new();
    FMU.get_or_init(|| {
        let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
        let dir: PathBuf = std::env::temp_dir().join(format!("pida-fmu-fuzz-{}", std::process::id()));
        fmu_host::package::write_dir(&lib, &dir).unwrap();
        Fmu::open(&dir).unwrap()
    })
}

fn defined(s: fmi2Status) -> bool {
    [
        fmi2OK,
        fmi2Warning,
        fmi2Discard,
        fmi2Error,
        fmi2Fatal,
        fmi2Pending,
    ]
    .contains(&s)
}

/// Runs `calls` on a fresh instance; panics (fails the case) on an undefined status or an instance
/// that cannot be brought back by fmi2Reset.
fn run(calls: &[Call]) {
    let f = fmu().fns().unwrap();
    let inst = fmu().instantiate("fuzz").unwrap();
    let c = inst.component();
    let mut states: Vec<fmi2FMUstate> = Vec::new();
    let (mut r, mut i, mut b) = ([0.0f64], [0i32], [0i32]);
    for call in calls {
        // SAFETY: a live instance; every pointer is to a local of the right length; states are
        // ones this instance returned and are not used after being freed (removed from `states`).
        let status = unsafe {
            match *call {
                Call::Setup { stop, start } => (f.fmi2SetupExperiment)(
                    c,
                    fmi2False,
                    0.0,
                    start,
                    i32::from(stop.is_some()),
                    stop.unwrap_or(0.0),
                ),
                Call::Enter => (f.fmi2EnterInitializationMode)(c),
                Call::Exit => (f.fmi2ExitInitializationMode)(c),
                Call::SetReal(vr, x) => (f.fmi2SetReal)(c, &vr, 1, &x),
                Call::SetInteger(vr, x) => (f.fmi2SetInteger)(c, &vr, 1, &x),
                Call::SetBoolean(vr, x) => (f.fmi2SetBoolean)(c, &vr, 1, &i32::from(x)),
                Call::GetReal(vr) => (f.fmi2GetReal)(c, &vr, 1, r.as_mut_ptr()),
                Call::GetInteger(vr) => (f.fmi2GetInteger)(c, &vr, 1, i.as_mut_ptr()),
                Call::GetBoolean(vr) => (f.fmi2GetBoolean)(c, &vr, 1, b.as_mut_ptr()),
                Call::DoStep { t, h } => (f.fmi2DoStep)(c, t, h, fmi2True),
                Call::Reset => (f.fmi2Reset)(c),
                Call::Terminate => (f.fmi2Terminate)(c),
                Call::Unsupported => (f.fmi2CancelStep)(c),
                Call::GetState => {
                    let mut s: fmi2FMUstate = std::ptr::null_mut();
                    let st = (f.fmi2GetFMUstate)(c, &mut s);
                    if st == fmi2OK && !s.is_null() {
                        states.push(s);
                    }
                    st
                }
                Call::SetState(k) => match states.get(k) {
                    Some(s) => (f.fmi2SetFMUstate)(c, *s),
                    None => fmi2OK,
                },
                Call::FreeState(k) => {
                    if k < states.len() {
                        let mut s = states.remove(k);
                        (f.fmi2FreeFMUstate)(c, &mut s)
                    } else {
                        fmi2OK
                    }
                }
                Call::RoundTrip { i: k, at, to, keep } => match states.get(k) {
                    None => fmi2OK,
                    Some(s) => {
                        let mut size = 0usize;
                        let st = (f.fmi2SerializedFMUstateSize)(c, *s, &mut size);
                        assert!(defined(st));
                        if st != fmi2OK || size > 1 << 20 {
                            st
                        } else {
                            let mut bytes = vec![0u8; size];
                            let st = (f.fmi2SerializeFMUstate)(c, *s, bytes.as_mut_ptr().cast(), size);
                            assert!(defined(st));
                            if let Some(at) = at
                                && at < bytes.len()
                            {
                                bytes[at] = to;
                            }
                            bytes.truncate(keep.min(bytes.len()));
                            let mut back: fmi2FMUstate = std::ptr::null_mut();
                            let st =
                                (f.fmi2DeSerializeFMUstate)(c, bytes.as_ptr().cast(), bytes.len(), &mut back);
                            if st == fmi2OK && !back.is_null() {
                                states.push(back);
                            }
                            st
                        }
                    }
                },
            }
        };
        assert!(defined(status), "{call:?} returned status {status}");
        assert_ne!(status, fmi2Fatal, "{call:?} was fatal");
    }
    // Usable again: reset, initialise, step, and the outputs are finite.
    // SAFETY: as above; the states are freed before the instance (dropped at the end).
    unsafe {
        for mut s in states.drain(..) {
            assert!(defined((f.fmi2FreeFMUstate)(c, &mut s)));
        }
        assert_eq!((f.fmi2Reset)(c), fmi2OK, "fmi2Reset after {calls:?}");
        assert_eq!(
            (f.fmi2SetupExperiment)(c, fmi2False, 0.0, 0.0, fmi2False, 0.0),
            fmi2OK
        );
        assert_eq!((f.fmi2EnterInitializationMode)(c), fmi2OK);
        assert_eq!((f.fmi2ExitInitializationMode)(c), fmi2OK);
        assert_eq!(
            (f.fmi2DoStep)(c, 0.0, 1e-3, fmi2True),
            fmi2OK,
            "a step after the reset"
        );
        let vr = fmu().vr("z").unwrap();
        assert_eq!((f.fmi2GetReal)(c, &vr, 1, r.as_mut_ptr()), fmi2OK);
    }
    assert!(r[0].is_finite());
    drop(inst);
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(4096),
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_fmi_call_sequences_never_crash_and_leave_the_instance_resettable(
        calls in proptest::collection::vec(call(fmu::vars::variables().len() as u32), 1..60)
    ) {
        run(&calls);
    }
}

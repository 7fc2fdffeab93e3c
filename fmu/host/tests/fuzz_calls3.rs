//! The FMI 3 twin of `fuzz_calls.rs`: random sequences of FMI 3.0 calls (set/get of any value
//! reference, including ones that do not exist, values including NaN and ±∞, doStep at any time and
//! step size, reset, terminate, initialisation in any order, FMU state get/set/free/serialise and
//! deserialisation of mangled bytes) never crash the host process, every call returns a defined
//! status, and afterwards the instance is usable again: fmi3Reset succeeds and a normal initialisation
//! and step follow. Cases: `PROPTEST_CASES` (default 4,096 sequences of up to 60 calls).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::path::PathBuf;
use std::sync::OnceLock;

use fmu::fmi3::sys::*;
use fmu_host::Fmu;
use proptest::prelude::*;

mod common;
use common::fuzz::{Call, call};

fn fmu() -> &'static Fmu {
    static FMU: OnceLock<Fmu> = OnceLock::new();
    FMU.get_or_init(|| {
        let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
        let dir: PathBuf = std::env::temp_dir().join(format!("pida-fmu-fuzz3-{}", std::process::id()));
        fmu_host::package::write_dir_version(&lib, &dir, fmu_host::package::FmiVersion::Three).unwrap();
        Fmu::open(&dir).unwrap()
    })
}

fn defined(s: fmi3Status) -> bool {
    [fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal].contains(&s)
}

/// Runs `calls` on a fresh instance; panics (fails the case) on an undefined status or an instance
/// that cannot be brought back by fmi3Reset.
fn run(calls: &[Call]) {
    let f = fmu().fns3().unwrap();
    let inst = fmu().instantiate("fuzz").unwrap();
    let c = inst.component();
    let mut states: Vec<fmi3FMUState> = Vec::new();
    let (mut r, mut i, mut b) = ([0.0f64], [0i32], [false]);
    let (mut event, mut terminate, mut early, mut last) = (false, false, false, 0.0);
    for call in calls {
        // SAFETY: a live instance; every pointer is to a local of the right length; states are
        // ones this instance returned and are not used after being freed (removed from `states`).
        let status = unsafe {
            match *call {
                // FMI 3 passes the experiment to fmi3EnterInitializationMode.
                Call::Setup { stop, start } => {
                    (f.fmi3EnterInitializationMode)(c, false, 0.0, start, stop.is_some(), stop.unwrap_or(0.0))
                }
                Call::Enter => (f.fmi3EnterInitializationMode)(c, false, 0.0, 0.0, false, 0.0),
                Call::Exit => (f.fmi3ExitInitializationMode)(c),
                Call::SetReal(vr, x) => (f.fmi3SetFloat64)(c, &vr, 1, &x, 1),
                Call::SetInteger(vr, x) => (f.fmi3SetInt32)(c, &vr, 1, &x, 1),
                Call::SetBoolean(vr, x) => (f.fmi3SetBoolean)(c, &vr, 1, &x, 1),
                Call::GetReal(vr) => (f.fmi3GetFloat64)(c, &vr, 1, r.as_mut_ptr(), 1),
                Call::GetInteger(vr) => (f.fmi3GetInt32)(c, &vr, 1, i.as_mut_ptr(), 1),
                Call::GetBoolean(vr) => (f.fmi3GetBoolean)(c, &vr, 1, b.as_mut_ptr(), 1),
                Call::DoStep { t, h } => {
                    (f.fmi3DoStep)(c, t, h, true, &mut event, &mut terminate, &mut early, &mut last)
                }
                Call::Reset => (f.fmi3Reset)(c),
                Call::Terminate => (f.fmi3Terminate)(c),
                Call::Unsupported => (f.fmi3EnterEventMode)(c),
                Call::GetState => {
                    let mut s: fmi3FMUState = std::ptr::null_mut();
                    let st = (f.fmi3GetFMUState)(c, &mut s);
                    if st == fmi3OK && !s.is_null() {
                        states.push(s);
                    }
                    st
                }
                Call::SetState(k) => match states.get(k) {
                    Some(s) => (f.fmi3SetFMUState)(c, *s),
                    None => fmi3OK,
                },
                Call::FreeState(k) => {
                    if k < states.len() {
                        let mut s = states.remove(k);
                        (f.fmi3FreeFMUState)(c, &mut s)
                    } else {
                        fmi3OK
                    }
                }
                Call::RoundTrip { i: k, at, to, keep } => match states.get(k) {
                    None => fmi3OK,
                    Some(s) => {
                        let mut size = 0usize;
                        let st = (f.fmi3SerializedFMUStateSize)(c, *s, &mut size);
                        assert!(defined(st));
                        if st != fmi3OK || size > 1 << 20 {
                            st
                        } else {
                            let mut bytes = vec![0u8; size];
                            let st = (f.fmi3SerializeFMUState)(c, *s, bytes.as_mut_ptr(), size);
                            assert!(defined(st));
                            if let Some(at) = at
                                && at < bytes.len()
                            {
                                bytes[at] = to;
                            }
                            bytes.truncate(keep.min(bytes.len()));
                            let mut back: fmi3FMUState = std::ptr::null_mut();
                            let st = (f.fmi3DeserializeFMUState)(c, bytes.as_ptr(), bytes.len(), &mut back);
                            if st == fmi3OK && !back.is_null() {
                                states.push(back);
                            }
                            st
                        }
                    }
                },
            }
        };
        assert!(defined(status), "{call:?} returned status {status}");
        assert_ne!(status, fmi3Fatal, "{call:?} was fatal");
    }
    // Usable again: reset, initialise, step, and the outputs are finite.
    // SAFETY: as above; the states are freed before the instance (dropped at the end).
    unsafe {
        for mut s in states.drain(..) {
            assert!(defined((f.fmi3FreeFMUState)(c, &mut s)));
        }
        assert_eq!((f.fmi3Reset)(c), fmi3OK, "fmi3Reset after {calls:?}");
        assert_eq!(
            (f.fmi3EnterInitializationMode)(c, false, 0.0, 0.0, false, 0.0),
            fmi3OK
        );
        assert_eq!((f.fmi3ExitInitializationMode)(c), fmi3OK);
        assert_eq!(
            (f.fmi3DoStep)(
                c,
                0.0,
                1e-3,
                true,
                &mut event,
                &mut terminate,
                &mut early,
                &mut last
            ),
            fmi3OK,
            "a step after the reset"
        );
        assert!(!terminate && !early && !event && last == 1e-3);
        let vr = fmu().vr("z").unwrap();
        assert_eq!((f.fmi3GetFloat64)(c, &vr, 1, r.as_mut_ptr(), 1), fmi3OK);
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
    fn random_fmi3_call_sequences_never_crash_and_leave_the_instance_resettable(
        calls in proptest::collection::vec(call(fmu::vars::variables().len() as u32 + 1), 1..60)
    ) {
        run(&calls);
    }
}

//! The random FMI call sequences both versions' fuzz tests draw (`fuzz_calls.rs`, `fuzz_calls3.rs`):
//! the calls are the same, their C signatures are not.
#![allow(dead_code)]

use proptest::prelude::*;

/// One FMI call with its arguments.
#[derive(Debug, Clone)]
pub enum Call {
    Setup {
        stop: Option<f64>,
        start: f64,
    },
    Enter,
    Exit,
    SetReal(u32, f64),
    SetInteger(u32, i32),
    SetBoolean(u32, bool),
    GetReal(u32),
    GetInteger(u32),
    GetBoolean(u32),
    DoStep {
        t: f64,
        h: f64,
    },
    Reset,
    Terminate,
    /// A function of a feature the FMU does not declare (fmi2CancelStep, fmi3EnterEventMode).
    Unsupported,
    GetState,
    SetState(usize),
    FreeState(usize),
    /// Serialise state `i`, flip byte `at` (if any) to `to`, keep the first `keep` bytes, deserialise.
    RoundTrip {
        i: usize,
        at: Option<usize>,
        to: u8,
        keep: usize,
    },
}

pub fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        Just(f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(1e-3),
        any::<f64>(),
        -10.0..10.0f64,
    ]
}

pub fn call(n_vars: u32) -> impl Strategy<Value = Call> {
    // Value references from the table and a few beyond it.
    let vr = 0..n_vars + 4;
    prop_oneof![
        (proptest::option::of(value()), value()).prop_map(|(stop, start)| Call::Setup { stop, start }),
        Just(Call::Enter),
        Just(Call::Exit),
        (vr.clone(), value()).prop_map(|(v, x)| Call::SetReal(v, x)),
        (vr.clone(), any::<i32>()).prop_map(|(v, x)| Call::SetInteger(v, x)),
        (vr.clone(), any::<bool>()).prop_map(|(v, x)| Call::SetBoolean(v, x)),
        vr.clone().prop_map(Call::GetReal),
        vr.clone().prop_map(Call::GetInteger),
        vr.prop_map(Call::GetBoolean),
        (value(), value()).prop_map(|(t, h)| Call::DoStep { t, h }),
        // Mostly well-formed steps, so sequences get far into a run.
        (0u32..50).prop_map(|k| Call::DoStep {
            t: f64::from(k) * 1e-3,
            h: 1e-3
        }),
        Just(Call::Reset),
        Just(Call::Terminate),
        Just(Call::Unsupported),
        Just(Call::GetState),
        (0usize..4).prop_map(Call::SetState),
        (0usize..4).prop_map(Call::FreeState),
        (
            0usize..4,
            proptest::option::of(0usize..4096),
            any::<u8>(),
            0usize..8192
        )
            .prop_map(|(i, at, to, keep)| Call::RoundTrip { i, at, to, keep }),
    ]
}

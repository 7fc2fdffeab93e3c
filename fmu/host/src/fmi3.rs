//! The FMI 3.0 Co-Simulation side of the host: the functions it calls, and the bodies of
//! [`Instance`]'s methods for an FMI 3 FMU (the method signatures are the same for both versions,
//! so the bridge hosts either without knowing which).

use std::ffi::{CStr, CString, c_char, c_void};

use fmu::fmi3::sys::*;
use fmu::sys::{fmi2Discard, fmi2Status};

use crate::host::{C, FmuState, HostError, Instance, LogEnv, fns};

type Vr = *const fmi3ValueReference;

fns! {
    /// The FMI 3 functions this host calls, resolved at load time.
    Fns3;
    fmi3InstantiateCoSimulation: unsafe extern "C" fn(fmi3String, fmi3String, fmi3String, fmi3Boolean, fmi3Boolean, fmi3Boolean, fmi3Boolean, Vr, usize, fmi3InstanceEnvironment, fmi3LogMessageCallback, fmi3IntermediateUpdateCallback) -> C,
    fmi3FreeInstance: unsafe extern "C" fn(C),
    fmi3EnterInitializationMode: unsafe extern "C" fn(C, fmi3Boolean, fmi3Float64, fmi3Float64, fmi3Boolean, fmi3Float64) -> fmi3Status,
    fmi3ExitInitializationMode: unsafe extern "C" fn(C) -> fmi3Status,
    fmi3Terminate: unsafe extern "C" fn(C) -> fmi3Status,
    fmi3Reset: unsafe extern "C" fn(C) -> fmi3Status,
    fmi3EnterEventMode: unsafe extern "C" fn(C) -> fmi3Status,
    fmi3GetFloat64: unsafe extern "C" fn(C, Vr, usize, *mut fmi3Float64, usize) -> fmi3Status,
    fmi3SetFloat64: unsafe extern "C" fn(C, Vr, usize, *const fmi3Float64, usize) -> fmi3Status,
    fmi3SetInt32: unsafe extern "C" fn(C, Vr, usize, *const fmi3Int32, usize) -> fmi3Status,
    fmi3GetInt32: unsafe extern "C" fn(C, Vr, usize, *mut fmi3Int32, usize) -> fmi3Status,
    fmi3GetBoolean: unsafe extern "C" fn(C, Vr, usize, *mut fmi3Boolean, usize) -> fmi3Status,
    fmi3SetBoolean: unsafe extern "C" fn(C, Vr, usize, *const fmi3Boolean, usize) -> fmi3Status,
    fmi3DoStep: unsafe extern "C" fn(C, fmi3Float64, fmi3Float64, fmi3Boolean, *mut fmi3Boolean, *mut fmi3Boolean, *mut fmi3Boolean, *mut fmi3Float64) -> fmi3Status,
    fmi3GetFMUState: unsafe extern "C" fn(C, *mut fmi3FMUState) -> fmi3Status,
    fmi3SetFMUState: unsafe extern "C" fn(C, fmi3FMUState) -> fmi3Status,
    fmi3FreeFMUState: unsafe extern "C" fn(C, *mut fmi3FMUState) -> fmi3Status,
    fmi3SerializedFMUStateSize: unsafe extern "C" fn(C, fmi3FMUState, *mut usize) -> fmi3Status,
    fmi3SerializeFMUState: unsafe extern "C" fn(C, fmi3FMUState, *mut fmi3Byte, usize) -> fmi3Status,
    fmi3DeserializeFMUState: unsafe extern "C" fn(C, *const fmi3Byte, usize, *mut fmi3FMUState) -> fmi3Status,
}

/// FMI 3's logger: plain text, no variadic formatting, so no C shim is needed.
unsafe extern "C" fn log3(
    env: fmi3InstanceEnvironment,
    status: fmi3Status,
    category: fmi3String,
    message: fmi3String,
) {
    let text = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: the FMU passes NUL-terminated strings (or NULL, handled).
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    if env.is_null() {
        return;
    }
    // SAFETY: env is the LogEnv this host created for the instance; it outlives the instance.
    let env = unsafe { &*env.cast::<LogEnv>() };
    if let Ok(mut r) = env.records.lock() {
        r.push(format!("[{status}] {}: {}", text(category), text(message)));
    }
}

/// fmi3InstantiateCoSimulation without event mode, early return or intermediate variables.
pub(crate) unsafe fn instantiate(
    f: &Fns3,
    name: &CString,
    token: &CString,
    resources: &CString,
    env: *mut c_void,
) -> C {
    // SAFETY: valid strings and an environment the caller keeps alive.
    unsafe {
        (f.fmi3InstantiateCoSimulation)(
            name.as_ptr(),
            token.as_ptr(),
            resources.as_ptr(),
            false,
            false,
            false,
            false,
            std::ptr::null(),
            0,
            env,
            Some(log3),
            None,
        )
    }
}

pub(crate) fn check(inst: &Instance<'_>, function: &'static str, s: fmi3Status) -> Result<(), HostError> {
    inst.check(function, s).map(|_| ())
}

/// A status that may be Discard (a refused value or step, reported, not a host error).
fn discardable(inst: &Instance<'_>, function: &'static str, s: fmi3Status) -> Result<fmi2Status, HostError> {
    if s == fmi3Discard {
        Ok(fmi2Discard)
    } else {
        inst.check(function, s)
    }
}

pub(crate) fn initialize<'a>(
    inst: &mut Instance<'a>,
    f: &Fns3,
    start: f64,
    stop: Option<f64>,
    init: impl FnOnce(&mut Instance<'a>) -> Result<(), HostError>,
) -> Result<(), HostError> {
    // SAFETY: a live instance; plain values.
    let s = unsafe {
        (f.fmi3EnterInitializationMode)(inst.c, false, 0.0, start, stop.is_some(), stop.unwrap_or(0.0))
    };
    check(inst, "fmi3EnterInitializationMode", s)?;
    init(inst)?;
    // SAFETY: as above.
    let s = unsafe { (f.fmi3ExitInitializationMode)(inst.c) };
    check(inst, "fmi3ExitInitializationMode", s)
}

pub(crate) fn set_real(
    inst: &mut Instance<'_>,
    f: &Fns3,
    vrs: &[u32],
    values: &[f64],
) -> Result<fmi2Status, HostError> {
    assert_eq!(vrs.len(), values.len(), "one value per reference");
    // SAFETY: arrays of the given length.
    let s = unsafe { (f.fmi3SetFloat64)(inst.c, vrs.as_ptr(), vrs.len(), values.as_ptr(), values.len()) };
    discardable(inst, "fmi3SetFloat64", s)
}

pub(crate) fn get_real(inst: &Instance<'_>, f: &Fns3, vrs: &[u32], out: &mut [f64]) -> Result<(), HostError> {
    assert_eq!(vrs.len(), out.len(), "one value per reference");
    // SAFETY: arrays of the given length.
    let s = unsafe { (f.fmi3GetFloat64)(inst.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr(), out.len()) };
    check(inst, "fmi3GetFloat64", s)
}

pub(crate) fn set_integer(
    inst: &mut Instance<'_>,
    f: &Fns3,
    vrs: &[u32],
    values: &[i32],
) -> Result<(), HostError> {
    assert_eq!(vrs.len(), values.len(), "one value per reference");
    // SAFETY: arrays of the given length.
    let s = unsafe { (f.fmi3SetInt32)(inst.c, vrs.as_ptr(), vrs.len(), values.as_ptr(), values.len()) };
    check(inst, "fmi3SetInt32", s)
}

pub(crate) fn set_boolean(
    inst: &mut Instance<'_>,
    f: &Fns3,
    vrs: &[u32],
    values: &[bool],
) -> Result<(), HostError> {
    let n = vrs.len().min(values.len());
    // SAFETY: arrays of n elements.
    let s = unsafe { (f.fmi3SetBoolean)(inst.c, vrs.as_ptr(), n, values.as_ptr(), n) };
    check(inst, "fmi3SetBoolean", s)
}

pub(crate) fn get_boolean(inst: &Instance<'_>, f: &Fns3, vrs: &[u32]) -> Result<Vec<bool>, HostError> {
    // Bytes, not bools, so that any byte the FMU writes is read without undefined behaviour.
    let mut v = vec![0u8; vrs.len()];
    // SAFETY: arrays of the given length; a u8 has the layout of a C bool.
    let s = unsafe { (f.fmi3GetBoolean)(inst.c, vrs.as_ptr(), vrs.len(), v.as_mut_ptr().cast(), v.len()) };
    check(inst, "fmi3GetBoolean", s)?;
    Ok(v.into_iter().map(|b| b != 0).collect())
}

pub(crate) fn get_booleans<const N: usize>(
    inst: &Instance<'_>,
    f: &Fns3,
    vrs: &[u32; N],
) -> Result<[bool; N], HostError> {
    let mut v = [0u8; N];
    // SAFETY: arrays of length N; a u8 has the layout of a C bool.
    let s = unsafe { (f.fmi3GetBoolean)(inst.c, vrs.as_ptr(), N, v.as_mut_ptr().cast(), N) };
    check(inst, "fmi3GetBoolean", s)?;
    Ok(v.map(|b| b != 0))
}

pub(crate) fn do_step(inst: &mut Instance<'_>, f: &Fns3, t: f64, h: f64) -> Result<fmi2Status, HostError> {
    let (mut event, mut terminate, mut early, mut last) = (0u8, 0u8, 0u8, t);
    // SAFETY: a live instance and valid out pointers (bytes have a C bool's layout).
    let s = unsafe {
        (f.fmi3DoStep)(
            inst.c,
            t,
            h,
            true,
            (&raw mut event).cast(),
            (&raw mut terminate).cast(),
            (&raw mut early).cast(),
            &mut last,
        )
    };
    discardable(inst, "fmi3DoStep", s)
}

pub(crate) fn get_state(inst: &mut Instance<'_>, f: &Fns3) -> Result<FmuState, HostError> {
    let mut st: fmi3FMUState = std::ptr::null_mut();
    // SAFETY: a live instance and a pointer to a NULL state (allocate a new one).
    let s = unsafe { (f.fmi3GetFMUState)(inst.c, &mut st) };
    check(inst, "fmi3GetFMUState", s)?;
    Ok(FmuState(st))
}

pub(crate) fn free_state(inst: &mut Instance<'_>, f: &Fns3, mut state: FmuState) -> Result<(), HostError> {
    // SAFETY: a state from this FMU, freed once.
    let s = unsafe { (f.fmi3FreeFMUState)(inst.c, &mut state.0) };
    check(inst, "fmi3FreeFMUState", s)
}

pub(crate) fn serialize_state(
    inst: &mut Instance<'_>,
    f: &Fns3,
    state: &FmuState,
) -> Result<Vec<u8>, HostError> {
    let mut size = 0usize;
    // SAFETY: a state from this FMU and a valid out pointer.
    let s = unsafe { (f.fmi3SerializedFMUStateSize)(inst.c, state.0, &mut size) };
    check(inst, "fmi3SerializedFMUStateSize", s)?;
    let mut buf = vec![0u8; size];
    // SAFETY: a buffer of `size` bytes.
    let s = unsafe { (f.fmi3SerializeFMUState)(inst.c, state.0, buf.as_mut_ptr(), size) };
    check(inst, "fmi3SerializeFMUState", s)?;
    Ok(buf)
}

pub(crate) fn deserialize_state(
    inst: &mut Instance<'_>,
    f: &Fns3,
    bytes: &[u8],
) -> Result<FmuState, HostError> {
    let mut st: fmi3FMUState = std::ptr::null_mut();
    // SAFETY: `bytes.len()` bytes and a pointer to a NULL state.
    let s = unsafe { (f.fmi3DeserializeFMUState)(inst.c, bytes.as_ptr(), bytes.len(), &mut st) };
    check(inst, "fmi3DeserializeFMUState", s)?;
    Ok(FmuState(st))
}

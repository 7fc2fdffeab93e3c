//! FMU states (get, set, free, serialise, deserialise) in C: the FMI 2 functions and the bodies
//! the FMI 3 ones share, with the C name passed in for the log lines. Each runs under the guard of
//! [`super::with`]; none is allowed inside FMI 3's intermediate update.
#![allow(clippy::missing_safety_doc, missing_docs)]

use super::{slice, with};
use crate::model::{Instance, Snapshot, Status};
use crate::sys::*;

fn state_allowed(inst: &Instance, func: &str) -> Result<(), Status> {
    // Every state of an instance allows the FMU-state functions (StartAndEnd has no instance),
    // except the middle of a step (FMI 3's intermediate update).
    if inst.phase() == crate::model::Phase::IntermediateUpdate {
        return Err(inst.error(&format!(
            "illegal call sequence: {func} inside the intermediate update of a step"
        )));
    }
    inst.log(Status::Ok, "logFmiCall", func);
    Ok(())
}

/// [`with`] for the FMU-state functions: refused inside FMI 3's intermediate update.
unsafe fn with_state(c: fmi2Component, func: &str, f: impl FnOnce(&mut Instance) -> Status) -> fmi2Status {
    unsafe {
        with(c, func, |inst| match state_allowed(inst, func) {
            Ok(()) => f(inst),
            Err(s) => s,
        })
    }
}

/// Puts `snap` in the host's state slot: a new state when it is NULL, overwritten in place
/// otherwise (the standard: an existing state is reused).
unsafe fn store(state: *mut fmi2FMUstate, snap: Snapshot) {
    // SAFETY: the caller checked `state`; a non-NULL `*state` is a Snapshot this FMU allocated.
    unsafe {
        if (*state).is_null() {
            *state = Box::into_raw(Box::new(snap)).cast();
        } else {
            *(*state).cast::<Snapshot>() = snap;
        }
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    unsafe { get_fmu_state(c, state, "fmi2GetFMUstate") }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    unsafe { set_fmu_state(c, state, "fmi2SetFMUstate") }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    unsafe { free_fmu_state(c, state, "fmi2FreeFMUstate") }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    unsafe { serialized_fmu_state_size(c, state, size, "fmi2SerializedFMUstateSize") }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    state: fmi2FMUstate,
    bytes: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    unsafe { serialize_fmu_state(c, state, bytes, size, "fmi2SerializeFMUstate") }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    bytes: *const fmi2Byte,
    size: usize,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    unsafe { deserialize_fmu_state(c, bytes, size, state, "fmi2DeSerializeFMUstate") }
}

/// The body of fmi2GetFMUstate and its FMI 3 twin; `func` names the C function in log lines.
pub(crate) unsafe fn get_fmu_state(c: fmi2Component, state: *mut fmi2FMUstate, func: &str) -> fmi2Status {
    unsafe {
        with_state(c, func, |inst| {
            if state.is_null() {
                return inst.error(&format!("{func}: NULL state pointer"));
            }
            store(state, inst.snapshot());
            Status::Ok
        })
    }
}

/// The body of fmi2SetFMUstate and its FMI 3 twin; `func` names the C function in log lines.
pub(crate) unsafe fn set_fmu_state(c: fmi2Component, state: fmi2FMUstate, func: &str) -> fmi2Status {
    unsafe {
        with_state(c, func, |inst| {
            if state.is_null() {
                return inst.error(&format!("{func}: NULL state"));
            }
            inst.restore(&*state.cast::<Snapshot>());
            Status::Ok
        })
    }
}

/// The body of fmi2FreeFMUstate and its FMI 3 twin; `func` names the C function in log lines.
pub(crate) unsafe fn free_fmu_state(c: fmi2Component, state: *mut fmi2FMUstate, func: &str) -> fmi2Status {
    unsafe {
        with_state(c, func, |inst| {
            if state.is_null() {
                return inst.error(&format!("{func}: NULL state pointer"));
            }
            if !(*state).is_null() {
                drop(Box::from_raw((*state).cast::<Snapshot>()));
                *state = std::ptr::null_mut();
            }
            Status::Ok
        })
    }
}

/// The body of fmi2SerializedFMUstateSize and its FMI 3 twin; `func` names the C function in log lines.
pub(crate) unsafe fn serialized_fmu_state_size(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut usize,
    func: &str,
) -> fmi2Status {
    unsafe {
        with_state(c, func, |inst| {
            if state.is_null() || size.is_null() {
                return inst.error(&format!("{func}: NULL argument"));
            }
            *size = (*state.cast::<Snapshot>()).to_bytes().len();
            Status::Ok
        })
    }
}

/// The body of fmi2SerializeFMUstate and its FMI 3 twin; `func` names the C function in log lines.
pub(crate) unsafe fn serialize_fmu_state(
    c: fmi2Component,
    state: fmi2FMUstate,
    bytes: *mut fmi2Byte,
    size: usize,
    func: &str,
) -> fmi2Status {
    unsafe {
        with_state(c, func, |inst| {
            if state.is_null() || bytes.is_null() {
                return inst.error(&format!("{func}: NULL argument"));
            }
            let data = (*state.cast::<Snapshot>()).to_bytes();
            if size < data.len() {
                return inst.error(&format!("{func}: buffer of {size} bytes, {} needed", data.len()));
            }
            std::ptr::copy_nonoverlapping(data.as_ptr(), bytes.cast::<u8>(), data.len());
            Status::Ok
        })
    }
}

/// The body of fmi2DeSerializeFMUstate and its FMI 3 twin; `func` names the C function in log lines.
pub(crate) unsafe fn deserialize_fmu_state(
    c: fmi2Component,
    bytes: *const fmi2Byte,
    size: usize,
    state: *mut fmi2FMUstate,
    func: &str,
) -> fmi2Status {
    unsafe {
        with_state(c, func, |inst| {
            if state.is_null() {
                return inst.error(&format!("{func}: NULL state pointer"));
            }
            let Some(data) = slice(bytes.cast::<u8>(), size) else {
                return inst.error(&format!("{func}: NULL bytes"));
            };
            match Snapshot::from_bytes(data) {
                Ok(snap) => {
                    store(state, snap);
                    Status::Ok
                }
                Err(e) => inst.error(&format!("{func}: {e}")),
            }
        })
    }
}

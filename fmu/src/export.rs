//! The FMI 2.0 C API: the common and Co-Simulation functions here, the Model Exchange ones and the
//! directional derivatives in [`me`]. Every function of the three exists (hosts refuse an FMU that
//! lacks any); unsupported ones log why and return fmi2Error.
//!
//! Every body runs under `catch_unwind`: a panic becomes fmi2Error (the instance is then only good
//! for reset or free) and a log message, never an unwind across the C boundary. Pointers are checked
//! for NULL before use. The safety contract of each function is the FMI 2.0 standard's: the host
//! passes a component from fmi2Instantiate and arrays of the stated lengths.
// The names are the standard's; their documentation is the FMI 2.0 specification.
#![allow(clippy::missing_safety_doc, non_upper_case_globals, missing_docs)]

use std::ffi::{CStr, CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

use crate::model::{Instance, Status};
use crate::sys::*;
use crate::vars::Value;
use crate::xml::guid;

mod me;
mod state;
pub use me::*;
pub(crate) use state::{
    deserialize_fmu_state, free_fmu_state, get_fmu_state, serialize_fmu_state, serialized_fmu_state_size,
    set_fmu_state,
};
pub use state::{
    fmi2DeSerializeFMUstate, fmi2FreeFMUstate, fmi2GetFMUstate, fmi2SerializeFMUstate,
    fmi2SerializedFMUstateSize, fmi2SetFMUstate,
};

pub(crate) fn to_c(s: Status) -> fmi2Status {
    match s {
        Status::Ok => fmi2OK,
        Status::Warning => fmi2Warning,
        Status::Discard => fmi2Discard,
        Status::Error => fmi2Error,
        Status::Fatal => fmi2Fatal,
    }
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// Runs `f` on the instance behind `c`, with NULL check and panic guard.
pub(crate) unsafe fn with(
    c: fmi2Component,
    func: &str,
    f: impl FnOnce(&mut Instance) -> Status,
) -> fmi2Status {
    if c.is_null() {
        return fmi2Error;
    }
    // SAFETY: a non-NULL component is one fmi2Instantiate returned (the standard's contract).
    let inst = unsafe { &mut *c.cast::<Instance>() };
    match catch_unwind(AssertUnwindSafe(|| f(inst))) {
        Ok(s) => to_c(s),
        Err(p) => {
            inst.poison();
            inst.error(&format!(
                "{func}: internal error (panic: {}); the instance must be reset or freed",
                panic_text(&*p)
            ));
            fmi2Error
        }
    }
}

/// A slice from a C array, or None if the pointer is NULL while n > 0.
pub(crate) unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: the host passes an array of n elements (the standard's contract).
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

pub(crate) unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: as for `slice`.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// Reads a C string, None for NULL or invalid UTF-8.
unsafe fn str_arg<'a>(s: fmi2String) -> Option<&'a str> {
    if s.is_null() {
        None
    } else {
        // SAFETY: a non-NULL fmi2String is NUL-terminated (the standard's contract).
        unsafe { CStr::from_ptr(s) }.to_str().ok()
    }
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// Percent-decodes a `file:` URI (`file:///abs` or `file:/abs`) to a path; None if it is not one.
pub fn resource_path(uri: &str) -> Option<String> {
    let rest = uri
        .strip_prefix("file://")
        .or_else(|| uri.strip_prefix("file:"))?;
    let bytes = rest.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = bytes.get(i + 1..i + 3).and_then(|h| std::str::from_utf8(h).ok());
        match (bytes[i], hex.and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(b)) => {
                out.push(b);
                i += 3;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    let path = String::from_utf8(out).ok()?;
    path.starts_with('/').then_some(path)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: fmi2String,
    fmu_type: fmi2Type,
    fmu_guid: fmi2String,
    fmu_resource_location: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    logging_on: fmi2Boolean,
) -> fmi2Component {
    let result = catch_unwind(|| {
        if functions.is_null() {
            return std::ptr::null_mut();
        }
        // SAFETY: non-NULL, points at the host's callback struct; copied out, not kept.
        let cb = unsafe { *functions };
        let Some(logger) = cb.logger else {
            return std::ptr::null_mut();
        };
        let env = cb.componentEnvironment;
        // SAFETY: strings from the host, NULL-checked by str_arg.
        let name = unsafe { str_arg(instance_name) }.unwrap_or("");
        let log_raw = move |status: Status, category: &str, msg: &str, name: &str| {
            // The host runs the message through printf: escape every %, and never pass varargs.
            let clean = |s: &str| CString::new(s.replace('\0', " ")).unwrap_or_default();
            let (n, c, m) = (clean(name), clean(category), clean(&msg.replace('%', "%%")));
            // SAFETY: the host's logger, with valid NUL-terminated strings that outlive the call.
            unsafe { logger(env, n.as_ptr(), to_c(status), c.as_ptr(), m.as_ptr()) };
        };
        if name.is_empty() {
            log_raw(
                Status::Error,
                "logStatusError",
                "fmi2Instantiate: the instance name is NULL or empty",
                "",
            );
            return std::ptr::null_mut();
        }
        if fmu_type != fmi2CoSimulation && fmu_type != fmi2ModelExchange {
            log_raw(
                Status::Error,
                "logStatusError",
                &format!(
                    "fmi2Instantiate: unknown interface type {fmu_type} (0 is Model Exchange, 1 Co-Simulation)"
                ),
                name,
            );
            return std::ptr::null_mut();
        }
        // SAFETY: as above.
        let given = unsafe { str_arg(fmu_guid) };
        if given != Some(guid()) {
            log_raw(
                Status::Error,
                "logStatusError",
                &format!("fmi2Instantiate: wrong GUID {given:?}, this FMU is {}", guid()),
                name,
            );
            return std::ptr::null_mut();
        }
        // The model needs no resources; a malformed location is only worth a note.
        // SAFETY: as above.
        let res = unsafe { str_arg(fmu_resource_location) };
        let owned = name.to_owned();
        let logger: crate::model::Logger = Box::new(move |s, c, m| log_raw(s, c, m, &owned));
        let inst = Instance::new(
            name,
            logger,
            logging_on != fmi2False,
            fmu_type == fmi2ModelExchange,
        );
        if let Some(r) = res
            && resource_path(r).is_none()
        {
            inst.log(
                Status::Warning,
                "logStatusWarning",
                &format!("resource location {r:?} is not a file: URI (not needed)"),
            );
        }
        Box::into_raw(Box::new(inst)).cast()
    });
    result.unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(|| {
        // SAFETY: a component from fmi2Instantiate, freed once (the standard's contract).
        drop(unsafe { Box::from_raw(c.cast::<Instance>()) });
    });
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    logging_on: fmi2Boolean,
    n: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2SetDebugLogging", |inst| {
            let Some(cats) = slice(categories, n) else {
                return inst.error("fmi2SetDebugLogging: categories is NULL");
            };
            let names: Option<Vec<&str>> = cats.iter().map(|s| str_arg(*s)).collect();
            match names {
                Some(names) => inst.set_debug_logging(logging_on != fmi2False, &names),
                None => inst.error("fmi2SetDebugLogging: a category name is NULL or not UTF-8"),
            }
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    _tolerance_defined: fmi2Boolean,
    _tolerance: fmi2Real,
    start_time: fmi2Real,
    stop_time_defined: fmi2Boolean,
    stop_time: fmi2Real,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2SetupExperiment", |inst| {
            inst.setup_experiment(start_time, (stop_time_defined != fmi2False).then_some(stop_time))
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    unsafe {
        with(
            c,
            "fmi2EnterInitializationMode",
            Instance::enter_initialization_mode,
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    unsafe {
        with(
            c,
            "fmi2ExitInitializationMode",
            Instance::exit_initialization_mode,
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    unsafe { with(c, "fmi2Terminate", Instance::terminate) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    unsafe { with(c, "fmi2Reset", Instance::reset) }
}

macro_rules! getter {
    ($fn:ident, $ty:ty, $variant:ident, $conv:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fn(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            value: *mut $ty,
        ) -> fmi2Status {
            unsafe {
                with(c, stringify!($fn), |inst| {
                    let (Some(vrs), Some(out)) = (slice(vr, n), slice_mut(value, n)) else {
                        return inst.error(concat!(stringify!($fn), ": NULL array"));
                    };
                    inst.get(stringify!($fn), vrs, &mut |i, v| match v {
                        Value::$variant(x) => {
                            out[i] = $conv(x);
                            true
                        }
                        _ => false,
                    })
                })
            }
        }
    };
}

macro_rules! setter {
    ($fn:ident, $ty:ty, $variant:ident, $conv:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fn(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            value: *const $ty,
        ) -> fmi2Status {
            unsafe {
                with(c, stringify!($fn), |inst| {
                    let (Some(vrs), Some(vals)) = (slice(vr, n), slice(value, n)) else {
                        return inst.error(concat!(stringify!($fn), ": NULL array"));
                    };
                    inst.set(stringify!($fn), vrs, &|i| Value::$variant($conv(vals[i])))
                })
            }
        }
    };
}

getter!(fmi2GetReal, fmi2Real, Real, |x: f64| x);
getter!(fmi2GetInteger, fmi2Integer, Integer, |x: i32| x);
getter!(fmi2GetBoolean, fmi2Boolean, Boolean, |x: bool| if x {
    fmi2True
} else {
    fmi2False
});
setter!(fmi2SetReal, fmi2Real, Real, |x: f64| x);
setter!(fmi2SetInteger, fmi2Integer, Integer, |x: i32| x);
setter!(fmi2SetBoolean, fmi2Boolean, Boolean, |x: fmi2Boolean| x
    != fmi2False);

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    _value: *mut fmi2String,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2GetString", |inst| match slice(vr, n) {
            Some([]) => inst.get("fmi2GetString", &[], &mut |_, _| true),
            Some(v) => inst.error(&format!(
                "fmi2GetString: unknown value reference {} (this FMU has no String variables)",
                v[0]
            )),
            None => inst.error("fmi2GetString: NULL array"),
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    _value: *const fmi2String,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2SetString", |inst| match slice(vr, n) {
            Some([]) => inst.set("fmi2SetString", &[], &|_| Value::Boolean(false)),
            Some(v) => inst.error(&format!(
                "fmi2SetString: unknown value reference {} (this FMU has no String variables)",
                v[0]
            )),
            None => inst.error("fmi2SetString: NULL array"),
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _n: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2SetRealInputDerivatives", |inst| {
            inst.error("fmi2SetRealInputDerivatives is not supported (canInterpolateInputs=\"false\")")
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _n: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2GetRealOutputDerivatives", |inst| {
            inst.error("fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder=\"0\")")
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    current_communication_point: fmi2Real,
    communication_step_size: fmi2Real,
    _no_set_fmu_state_prior: fmi2Boolean,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2DoStep", |inst| {
            inst.do_step(current_communication_point, communication_step_size)
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    unsafe {
        with(c, "fmi2CancelStep", |inst| {
            inst.error("fmi2CancelStep: steps are never asynchronous (canRunAsynchronuously=\"false\")")
        })
    }
}

fn status_phase_ok(inst: &Instance, func: &str) -> Result<(), Status> {
    use crate::model::Phase::*;
    if inst.model_exchange() {
        return Err(inst.error(&format!(
            "{func} is a Co-Simulation function; this instance was instantiated for Model Exchange"
        )));
    }
    if matches!(inst.phase(), StepComplete | StepFailed | Terminated) {
        Ok(())
    } else {
        Err(inst.error(&format!(
            "illegal call sequence: {func} is not allowed in state {:?}",
            inst.phase()
        )))
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2GetStatus", |inst| {
            if let Err(s) = status_phase_ok(inst, "fmi2GetStatus") {
                return s;
            }
            if !value.is_null() {
                *value = fmi2OK;
            }
            // No asynchronous steps: there is no pending status to report.
            Status::Discard
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2GetRealStatus", |inst| {
            if let Err(s) = status_phase_ok(inst, "fmi2GetRealStatus") {
                return s;
            }
            if value.is_null() {
                return inst.error("fmi2GetRealStatus: NULL value");
            }
            if kind == fmi2LastSuccessfulTime {
                *value = inst.last_successful_time();
                Status::Ok
            } else {
                Status::Discard
            }
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    _value: *mut fmi2Integer,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2GetIntegerStatus", |inst| {
            status_phase_ok(inst, "fmi2GetIntegerStatus").map_or_else(|s| s, |()| Status::Discard)
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2GetBooleanStatus", |inst| {
            if let Err(s) = status_phase_ok(inst, "fmi2GetBooleanStatus") {
                return s;
            }
            if value.is_null() {
                return inst.error("fmi2GetBooleanStatus: NULL value");
            }
            if kind == fmi2Terminated {
                *value = if inst.terminated() { fmi2True } else { fmi2False };
                Status::Ok
            } else {
                Status::Discard
            }
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    _value: *mut fmi2String,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2GetStringStatus", |inst| {
            status_phase_ok(inst, "fmi2GetStringStatus").map_or_else(|s| s, |()| Status::Discard)
        })
    }
}

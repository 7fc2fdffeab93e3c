//! # component-fmu: the component FMUs' shared library
//!
//! The FMI 2.0 and (in [`fmi3`]) 3.0 C APIs of the component FMUs: the common and Co-Simulation functions (every one
//! exists, as hosts resolve them all; those of capabilities the description does not declare log
//! why and return fmi2Error).
//!
//! Every body runs under `catch_unwind`: a panic becomes fmi2Error (the instance is then only good
//! for reset or free) and a log message, never an unwind across the C boundary. Pointers are checked
//! for NULL before use. The safety contract of each function is the FMI 2.0 standard's: the host
//! passes a component from fmi2Instantiate and arrays of the stated lengths.
// The names are the standard's; their documentation is the FMI 2.0 specification.
#![allow(
    clippy::missing_safety_doc,
    non_upper_case_globals,
    non_camel_case_types,
    non_snake_case,
    missing_docs
)]

mod fmi3;

use std::ffi::{CString, c_char, c_int, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};

use fmu_component::config::ComponentConfig;
use fmu_component::model::{Instance, Saved, Status, Value};
use fmu_component::vars::Ty;

use fmi_abi::ffi::{panic_text, resource_path, slice, slice_mut, str_arg};
use fmi_abi::sys::{
    fmi2Boolean, fmi2Byte, fmi2CallbackFunctions, fmi2CoSimulation, fmi2Component, fmi2Error, fmi2FMUstate,
    fmi2False, fmi2Integer, fmi2LastSuccessfulTime, fmi2Real, fmi2Status, fmi2StatusKind, fmi2String,
    fmi2Type, fmi2ValueReference,
};

fn to_c(s: Status) -> fmi2Status {
    match s {
        Status::Ok => 0,
        Status::Warning => 1,
        Status::Discard => 2,
        Status::Error => 3,
        Status::Fatal => 4,
    }
}

/// The instance behind a component, with the instance's last time for fmi2GetRealStatus.
struct Boxed {
    inst: Instance,
    last_time: f64,
}

/// Runs `f` on the instance behind `c`, with NULL check and panic guard.
unsafe fn with(c: fmi2Component, func: &str, f: impl FnOnce(&mut Boxed) -> Status) -> fmi2Status {
    if c.is_null() {
        return fmi2Error;
    }
    // SAFETY: a non-NULL component is one fmi2Instantiate returned (the standard's contract).
    let b = unsafe { &mut *c.cast::<Boxed>() };
    match catch_unwind(AssertUnwindSafe(|| f(b))) {
        Ok(s) => to_c(s),
        Err(p) => {
            b.inst.poison();
            b.inst.error(&format!(
                "{func}: internal error (panic: {}); the instance must be reset or freed",
                panic_text(&*p)
            ));
            fmi2Error
        }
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
        let env = cb.componentEnvironment as usize;
        // SAFETY: strings from the host, NULL-checked by str_arg.
        let name = unsafe { str_arg(instance_name) }.unwrap_or("").to_owned();
        let log_raw = move |status: Status, category: &str, msg: &str, name: &str| {
            // The host runs the message through printf: escape every %, and never pass varargs.
            let clean = |s: &str| CString::new(s.replace('\0', " ")).unwrap_or_default();
            let (n, c, m) = (clean(name), clean(category), clean(&msg.replace('%', "%%")));
            // SAFETY: the host's logger, with valid NUL-terminated strings that outlive the call.
            unsafe {
                logger(
                    env as *mut c_void,
                    n.as_ptr(),
                    to_c(status),
                    c.as_ptr(),
                    m.as_ptr(),
                )
            };
        };
        let owned = name.clone();
        let log = move |s: Status, c: &str, m: &str| log_raw(s, c, m, &owned);
        let fail = |msg: &str| {
            log(
                Status::Error,
                "logStatusError",
                &format!("fmi2Instantiate: {msg}"),
            );
            std::ptr::null_mut()
        };
        if fmu_type != fmi2CoSimulation {
            return fail(&format!(
                "interface type {fmu_type}: this FMU is Co-Simulation only (1)"
            ));
        }
        // SAFETY: as above.
        let dir = unsafe { str_arg(fmu_resource_location) }.and_then(resource_path);
        // SAFETY: as above.
        let guid = unsafe { str_arg(fmu_guid) };
        new_instance(&name, guid, dir, logging_on != fmi2False, false, log)
    });
    result.unwrap_or(std::ptr::null_mut())
}

/// The instance both APIs' instantiate functions create, or NULL after a log line saying why:
/// `dir` is the resources folder (None: the host gave no usable location), `guid` what the host
/// passed as the GUID (FMI 2) or instantiation token (FMI 3).
fn new_instance(
    name: &str,
    guid: Option<&str>,
    dir: Option<String>,
    logging_on: bool,
    fmi3: bool,
    log: impl Fn(Status, &str, &str) + Send + Sync + 'static,
) -> *mut c_void {
    // Shared by the refusals here and the instance's logger.
    let log = std::sync::Arc::new(log);
    let func = if fmi3 {
        "fmi3InstantiateCoSimulation"
    } else {
        "fmi2Instantiate"
    };
    let fail = |msg: &str| {
        log(Status::Error, "logStatusError", &format!("{func}: {msg}"));
        std::ptr::null_mut()
    };
    if name.is_empty() {
        return fail("the instance name is NULL or empty");
    }
    let Some(dir) = dir else {
        return fail(
            "the resource location is not a folder (FMI 3: an absolute path; FMI 2: a file: URI); a component FMU reads resources/component.json",
        );
    };
    let config = match ComponentConfig::read(std::path::Path::new(&dir)) {
        Ok((c, _)) => c,
        Err(e) => return fail(&format!("the component in the resources is refused: {e}")),
    };
    let expected = fmu_component::xml::guid_of(&config);
    if guid != Some(&*expected) {
        let what = if fmi3 { "instantiation token" } else { "GUID" };
        return fail(&format!("wrong {what} {guid:?}, this FMU is {expected}"));
    }
    let shared = std::sync::Arc::clone(&log);
    let logger: fmu_component::model::Logger = Box::new(move |s, c, m| shared(s, c, m));
    match Instance::new(name, logger, logging_on, config, expected) {
        Ok(mut inst) => {
            inst.fmi3 = fmi3;
            Box::into_raw(Box::new(Boxed { inst, last_time: 0.0 })).cast()
        }
        Err(e) => fail(&e),
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(|| {
        // SAFETY: a component from fmi2Instantiate, freed once (the standard's contract).
        drop(unsafe { Box::from_raw(c.cast::<Boxed>()) });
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
        with(c, "fmi2SetDebugLogging", |b| match slice(categories, n) {
            Some(_) => b.inst.set_debug_logging(logging_on != fmi2False),
            None => b.inst.error("fmi2SetDebugLogging: categories is NULL"),
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    _tolerance_defined: fmi2Boolean,
    _tolerance: fmi2Real,
    start_time: fmi2Real,
    _stop_time_defined: fmi2Boolean,
    _stop_time: fmi2Real,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2SetupExperiment", |b| {
            b.last_time = start_time;
            b.inst.setup_experiment(start_time)
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    unsafe {
        with(c, "fmi2EnterInitializationMode", |b| {
            b.inst.enter_initialization()
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    unsafe { with(c, "fmi2ExitInitializationMode", |b| b.inst.exit_initialization()) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    unsafe { with(c, "fmi2Terminate", |b| b.inst.terminate()) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    unsafe {
        with(c, "fmi2Reset", |b| {
            b.inst.reset();
            b.last_time = 0.0;
            Status::Ok
        })
    }
}

unsafe fn get<T>(
    c: fmi2Component,
    func: &'static str,
    ty: Ty,
    (vr, n): (*const fmi2ValueReference, usize),
    out: *mut T,
    from: fn(Value) -> Option<T>,
) -> fmi2Status {
    unsafe {
        with(c, func, |b| {
            let (Some(vrs), Some(out)) = (slice(vr, n), slice_mut(out, n)) else {
                return b.inst.error(&format!("{func}: NULL array"));
            };
            b.inst.get(func, ty, vrs, &mut |i, v| {
                if let Some(x) = from(v) {
                    out[i] = x;
                }
            })
        })
    }
}

unsafe fn set<T: Copy>(
    c: fmi2Component,
    func: &'static str,
    ty: Ty,
    (vr, n): (*const fmi2ValueReference, usize),
    values: *const T,
    into: fn(T) -> Value,
) -> fmi2Status {
    unsafe {
        with(c, func, |b| {
            let (Some(vrs), Some(vals)) = (slice(vr, n), slice(values, n)) else {
                return b.inst.error(&format!("{func}: NULL array"));
            };
            b.inst.set(func, ty, vrs, &|i| into(vals[i]))
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *mut fmi2Real,
) -> fmi2Status {
    unsafe {
        get(c, "fmi2GetReal", Ty::Real, (vr, n), value, |v| match v {
            Value::Real(x) => Some(x),
            _ => None,
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *mut fmi2Integer,
) -> fmi2Status {
    unsafe {
        get(c, "fmi2GetInteger", Ty::Integer, (vr, n), value, |v| match v {
            Value::Integer(x) => Some(x),
            _ => None,
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    unsafe {
        get(c, "fmi2GetBoolean", Ty::Boolean, (vr, n), value, |v| match v {
            Value::Boolean(x) => Some(c_int::from(x)),
            _ => None,
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    _value: *mut fmi2String,
) -> fmi2Status {
    unsafe { no_strings(c, "fmi2GetString", vr, n) }
}

unsafe fn no_strings(c: fmi2Component, func: &str, vr: *const fmi2ValueReference, n: usize) -> fmi2Status {
    unsafe {
        with(c, func, |b| match slice(vr, n) {
            Some([]) => Status::Ok,
            Some(v) => b.inst.error(&format!(
                "{func}: value reference {}: this FMU has no String variables",
                v[0]
            )),
            None => b.inst.error(&format!("{func}: NULL array")),
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *const fmi2Real,
) -> fmi2Status {
    unsafe { set(c, "fmi2SetReal", Ty::Real, (vr, n), value, Value::Real) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *const fmi2Integer,
) -> fmi2Status {
    unsafe { set(c, "fmi2SetInteger", Ty::Integer, (vr, n), value, Value::Integer) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *const fmi2Boolean,
) -> fmi2Status {
    unsafe {
        set(c, "fmi2SetBoolean", Ty::Boolean, (vr, n), value, |b| {
            Value::Boolean(b != fmi2False)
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
    unsafe { no_strings(c, "fmi2SetString", vr, n) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    unsafe {
        with(c, "fmi2GetFMUstate", |b| {
            if state.is_null() {
                return b.inst.error("fmi2GetFMUstate: NULL state pointer");
            }
            match b.inst.save() {
                Ok(s) => {
                    // SAFETY: non-NULL; a state this library made earlier is reused in place.
                    let slot = &mut *state;
                    if slot.is_null() {
                        *slot = Box::into_raw(Box::new(s)).cast();
                    } else {
                        *(*slot).cast::<Saved>() = s;
                    }
                    Status::Ok
                }
                Err(st) => st,
            }
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    unsafe {
        with(c, "fmi2SetFMUstate", |b| {
            if state.is_null() {
                return b.inst.error("fmi2SetFMUstate: NULL state");
            }
            // SAFETY: a state from fmi2GetFMUstate or fmi2DeSerializeFMUstate of this library.
            let s = &*state.cast::<Saved>();
            b.inst.load(s)
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    unsafe {
        with(c, "fmi2FreeFMUstate", |_| {
            if !state.is_null() && !(*state).is_null() {
                // SAFETY: a state this library allocated, freed once (the standard's contract).
                drop(Box::from_raw((*state).cast::<Saved>()));
                *state = std::ptr::null_mut();
            }
            Status::Ok
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2SerializedFMUstateSize", |b| {
            if state.is_null() || size.is_null() {
                return b.inst.error("fmi2SerializedFMUstateSize: NULL argument");
            }
            // SAFETY: a state of this library; size is writable.
            *size = b.inst.serialize(&*state.cast::<Saved>()).len();
            Status::Ok
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    state: fmi2FMUstate,
    bytes: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2SerializeFMUstate", |b| {
            if state.is_null() || bytes.is_null() {
                return b.inst.error("fmi2SerializeFMUstate: NULL argument");
            }
            let data = b.inst.serialize(&*state.cast::<Saved>());
            if data.len() != size {
                return b.inst.error(&format!(
                    "fmi2SerializeFMUstate: {size} bytes given, the state has {} (fmi2SerializedFMUstateSize)",
                    data.len()
                ));
            }
            // SAFETY: the host's buffer of `size` bytes.
            std::ptr::copy_nonoverlapping(data.as_ptr().cast::<fmi2Byte>(), bytes, size);
            Status::Ok
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    bytes: *const fmi2Byte,
    size: usize,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2DeSerializeFMUstate", |b| {
            let (Some(data), false) = (slice(bytes.cast::<u8>(), size), state.is_null()) else {
                return b.inst.error("fmi2DeSerializeFMUstate: NULL argument");
            };
            match b.inst.deserialize(data) {
                Ok(s) => {
                    let slot = &mut *state;
                    if slot.is_null() {
                        *slot = Box::into_raw(Box::new(s)).cast();
                    } else {
                        *(*slot).cast::<Saved>() = s;
                    }
                    Status::Ok
                }
                Err(st) => st,
            }
        })
    }
}

unsafe fn unsupported(c: fmi2Component, func: &str, why: &str) -> fmi2Status {
    unsafe { with(c, func, |b| b.inst.error(&format!("{func}: {why}"))) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    _unknown: *const fmi2ValueReference,
    _n_unknown: usize,
    _known: *const fmi2ValueReference,
    _n_known: usize,
    _dv_known: *const fmi2Real,
    _dv_unknown: *mut fmi2Real,
) -> fmi2Status {
    unsafe {
        unsupported(
            c,
            "fmi2GetDirectionalDerivative",
            "not provided (providesDirectionalDerivative=\"false\"; no output depends on an input of its own communication point)",
        )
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
        unsupported(
            c,
            "fmi2SetRealInputDerivatives",
            "not supported (canInterpolateInputs=\"false\")",
        )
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
        unsupported(
            c,
            "fmi2GetRealOutputDerivatives",
            "not supported (maxOutputDerivativeOrder=\"0\")",
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    current: fmi2Real,
    h: fmi2Real,
    _no_set_prior: fmi2Boolean,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2DoStep", |b| {
            let s = b.inst.do_step(current, h);
            if s == Status::Ok {
                b.last_time = current + h;
            }
            s
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    unsafe {
        unsupported(
            c,
            "fmi2CancelStep",
            "not supported: fmi2DoStep never returns fmi2Pending",
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    _value: *mut fmi2Status,
) -> fmi2Status {
    unsafe {
        unsupported(
            c,
            "fmi2GetStatus",
            "not supported: fmi2DoStep is never asynchronous",
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2GetRealStatus", |b| {
            if kind != fmi2LastSuccessfulTime || value.is_null() {
                return b
                    .inst
                    .error("fmi2GetRealStatus: only fmi2LastSuccessfulTime, into a non-NULL value");
            }
            *value = b.last_time;
            Status::Ok
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    _value: *mut fmi2Integer,
) -> fmi2Status {
    unsafe { unsupported(c, "fmi2GetIntegerStatus", "not supported: no Integer status") }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    _value: *mut fmi2Boolean,
) -> fmi2Status {
    unsafe {
        unsupported(
            c,
            "fmi2GetBooleanStatus",
            "not supported: fmi2DoStep never terminates the simulation",
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    _value: *mut fmi2String,
) -> fmi2Status {
    unsafe {
        unsupported(
            c,
            "fmi2GetStringStatus",
            "not supported: fmi2DoStep is never asynchronous",
        )
    }
}

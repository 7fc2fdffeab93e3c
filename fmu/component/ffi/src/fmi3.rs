//! The FMI 3.0 Co-Simulation API of the component FMUs: the same instance ([`Instance`], flagged
//! `fmi3` so that its messages name FMI 3's calls) behind FMI 3's names and argument conventions
//! (a count of values beside the count of value references, C `bool`, the step's out-arguments,
//! a resource *path*). Where a function's FMI 3 form differs from its FMI 2 one only in its name
//! (freeing, terminating, resetting, the FMU state), it calls the FMI 2 function of this library:
//! the component and state handles and the status numbering are the same C types in both.
//! Model Exchange, Scheduled Execution, event mode, clocks and the narrower types are absent; their
//! functions are `fmi-abi`'s shared list, which log why and return fmi3Error.
#![allow(
    clippy::missing_safety_doc,
    clippy::too_many_arguments,
    non_upper_case_globals,
    missing_docs
)]

use std::ffi::{CString, c_char, c_void};
use std::panic::catch_unwind;

use fmi_abi::ffi::{resource_path, slice, slice_mut, str_arg};
use fmi_abi::sys3::*;
use fmu_component::model::{Status, Value};
use fmu_component::vars::Ty;

use crate::{Boxed, new_instance, to_c, with};

/// The value reference of the independent variable `time`, which FMI 3 requires: the first after
/// the table's, so that every other value reference is the FMI 2 twin's.
fn time_vr(b: &Boxed) -> u32 {
    b.inst.variables().len() as u32
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instance_name: fmi3String,
    instantiation_token: fmi3String,
    resource_path_arg: fmi3String,
    _visible: fmi3Boolean,
    logging_on: fmi3Boolean,
    event_mode_used: fmi3Boolean,
    _early_return_allowed: fmi3Boolean,
    _required_intermediate: *const fmi3ValueReference,
    n_required_intermediate: usize,
    env: fmi3InstanceEnvironment,
    log_message: fmi3LogMessageCallback,
    _intermediate_update: fmi3IntermediateUpdateCallback,
) -> fmi3Instance {
    let result = catch_unwind(|| {
        let Some(logger) = log_message else {
            return std::ptr::null_mut();
        };
        let env = env as usize;
        let log = move |status: Status, category: &str, msg: &str| {
            // FMI 3's logger takes plain text (no printf), so nothing is escaped but NUL.
            let clean = |s: &str| CString::new(s.replace('\0', " ")).unwrap_or_default();
            let (c, m) = (clean(category), clean(msg));
            // SAFETY: the host's callback, with NUL-terminated strings that outlive the call.
            unsafe { logger(env as *mut c_void, to_c(status), c.as_ptr(), m.as_ptr()) };
        };
        let refuse = |msg: &str| {
            log(
                Status::Error,
                "logStatusError",
                &format!("fmi3InstantiateCoSimulation: {msg}"),
            );
            std::ptr::null_mut()
        };
        if event_mode_used {
            return refuse("event mode was requested, but this FMU has none (hasEventMode=\"false\")");
        }
        if n_required_intermediate > 0 {
            return refuse(
                "intermediate variables were requested, but this FMU has none (providesIntermediateUpdate=\"false\")",
            );
        }
        // SAFETY: strings from the host, NULL-checked by str_arg.
        let name = unsafe { str_arg(instance_name) }.unwrap_or("").to_owned();
        // FMI 3 passes an absolute path with a trailing separator; a file: URI is taken too.
        // SAFETY: as above.
        let dir = unsafe { str_arg(resource_path_arg) }.and_then(|r| {
            if r.starts_with('/') {
                Some(r.to_owned())
            } else {
                resource_path(r)
            }
        });
        // SAFETY: as above.
        let token = unsafe { str_arg(instantiation_token) };
        new_instance(&name, token, dir, logging_on, true, log)
    });
    result.unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeInstance(instance: fmi3Instance) {
    unsafe { crate::fmi2FreeInstance(instance) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    instance: fmi3Instance,
    logging_on: fmi3Boolean,
    n: usize,
    categories: *const fmi3String,
) -> fmi3Status {
    unsafe {
        with(instance, "fmi3SetDebugLogging", |b| match slice(categories, n) {
            Some(_) => b.inst.set_debug_logging(logging_on),
            None => b.inst.error("fmi3SetDebugLogging: categories is NULL"),
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    instance: fmi3Instance,
    _tolerance_defined: fmi3Boolean,
    _tolerance: fmi3Float64,
    start_time: fmi3Float64,
    _stop_time_defined: fmi3Boolean,
    _stop_time: fmi3Float64,
) -> fmi3Status {
    unsafe {
        with(instance, "fmi3EnterInitializationMode", |b| {
            match b.inst.setup_experiment(start_time) {
                Status::Ok => {
                    b.last_time = start_time;
                    b.inst.enter_initialization()
                }
                s => s,
            }
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3ExitInitializationMode(instance: fmi3Instance) -> fmi3Status {
    unsafe { crate::fmi2ExitInitializationMode(instance) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterStepMode(instance: fmi3Instance) -> fmi3Status {
    unsafe {
        unsupported(
            instance,
            "fmi3EnterStepMode",
            "is not supported: this FMU has no event mode; it is in step mode after fmi3ExitInitializationMode",
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Terminate(instance: fmi3Instance) -> fmi3Status {
    unsafe { crate::fmi2Terminate(instance) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Reset(instance: fmi3Instance) -> fmi3Status {
    unsafe { crate::fmi2Reset(instance) }
}

/// fmi3Get<Type>: scalars only, so as many values as value references; Float64 also answers
/// `time`.
unsafe fn get<T>(
    instance: fmi3Instance,
    func: &'static str,
    ty: Ty,
    (vr, nvr): (*const fmi3ValueReference, usize),
    (out, n_values): (*mut T, usize),
    from: fn(Value) -> Option<T>,
    time: Option<fn(f64) -> T>,
) -> fmi3Status {
    unsafe {
        with(instance, func, |b| {
            let (Some(vrs), Some(out)) = (slice(vr, nvr), slice_mut(out, n_values)) else {
                return b.inst.error(&format!("{func}: NULL array"));
            };
            if n_values != nvr {
                return b.inst.error(&format!(
                    "{func}: {nvr} value references but room for {n_values} values (this FMU has scalars only)"
                ));
            }
            let t = time_vr(b);
            match (time, vrs.iter().position(|&r| r == t)) {
                // The independent variable among the others: each read on its own.
                (Some(as_t), Some(_)) => {
                    for (i, &r) in vrs.iter().enumerate() {
                        if r == t {
                            out[i] = as_t(b.last_time);
                            continue;
                        }
                        let s = b.inst.get(func, ty, &[r], &mut |_, v| {
                            if let Some(x) = from(v) {
                                out[i] = x;
                            }
                        });
                        if s != Status::Ok {
                            return s;
                        }
                    }
                    Status::Ok
                }
                _ => b.inst.get(func, ty, vrs, &mut |i, v| {
                    if let Some(x) = from(v) {
                        out[i] = x;
                    }
                }),
            }
        })
    }
}

/// fmi3Set<Type>: scalars only; `time` is not settable (it is the independent variable).
unsafe fn set<T: Copy>(
    instance: fmi3Instance,
    func: &'static str,
    ty: Ty,
    (vr, nvr): (*const fmi3ValueReference, usize),
    (values, n_values): (*const T, usize),
    into: fn(T) -> Value,
) -> fmi3Status {
    unsafe {
        with(instance, func, |b| {
            let (Some(vrs), Some(vals)) = (slice(vr, nvr), slice(values, n_values)) else {
                return b.inst.error(&format!("{func}: NULL array"));
            };
            if n_values != nvr {
                return b.inst.error(&format!(
                    "{func}: {nvr} value references but {n_values} values (this FMU has scalars only)"
                ));
            }
            if vrs.contains(&time_vr(b)) {
                return b.inst.error(&format!(
                    "{func}: value reference {} is `time`, the independent variable, which a host does not set",
                    time_vr(b)
                ));
            }
            b.inst.set(func, ty, vrs, &|i| into(vals[i]))
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFloat64(
    instance: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *mut fmi3Float64,
    n_values: usize,
) -> fmi3Status {
    let real = |v| match v {
        Value::Real(x) => Some(x),
        _ => None,
    };
    unsafe {
        get(
            instance,
            "fmi3GetFloat64",
            Ty::Real,
            (vr, nvr),
            (values, n_values),
            real,
            Some(|t| t),
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetInt32(
    instance: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *mut fmi3Int32,
    n_values: usize,
) -> fmi3Status {
    let int = |v| match v {
        Value::Integer(x) => Some(x),
        _ => None,
    };
    unsafe {
        get(
            instance,
            "fmi3GetInt32",
            Ty::Integer,
            (vr, nvr),
            (values, n_values),
            int,
            None,
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetBoolean(
    instance: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *mut fmi3Boolean,
    n_values: usize,
) -> fmi3Status {
    let boolean = |v| match v {
        Value::Boolean(x) => Some(x),
        _ => None,
    };
    unsafe {
        get(
            instance,
            "fmi3GetBoolean",
            Ty::Boolean,
            (vr, nvr),
            (values, n_values),
            boolean,
            None,
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFloat64(
    instance: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *const fmi3Float64,
    n_values: usize,
) -> fmi3Status {
    unsafe {
        set(
            instance,
            "fmi3SetFloat64",
            Ty::Real,
            (vr, nvr),
            (values, n_values),
            Value::Real,
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetInt32(
    instance: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *const fmi3Int32,
    n_values: usize,
) -> fmi3Status {
    unsafe {
        set(
            instance,
            "fmi3SetInt32",
            Ty::Integer,
            (vr, nvr),
            (values, n_values),
            Value::Integer,
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetBoolean(
    instance: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *const fmi3Boolean,
    n_values: usize,
) -> fmi3Status {
    unsafe {
        set(
            instance,
            "fmi3SetBoolean",
            Ty::Boolean,
            (vr, nvr),
            (values, n_values),
            Value::Boolean,
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFMUState(instance: fmi3Instance, state: *mut fmi3FMUState) -> fmi3Status {
    unsafe { crate::fmi2GetFMUstate(instance, state) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFMUState(instance: fmi3Instance, state: fmi3FMUState) -> fmi3Status {
    unsafe { crate::fmi2SetFMUstate(instance, state) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeFMUState(instance: fmi3Instance, state: *mut fmi3FMUState) -> fmi3Status {
    unsafe { crate::fmi2FreeFMUstate(instance, state) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializedFMUStateSize(
    instance: fmi3Instance,
    state: fmi3FMUState,
    size: *mut usize,
) -> fmi3Status {
    unsafe { crate::fmi2SerializedFMUstateSize(instance, state, size) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializeFMUState(
    instance: fmi3Instance,
    state: fmi3FMUState,
    bytes: *mut fmi3Byte,
    size: usize,
) -> fmi3Status {
    unsafe { crate::fmi2SerializeFMUstate(instance, state, bytes.cast(), size) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DeserializeFMUState(
    instance: fmi3Instance,
    bytes: *const fmi3Byte,
    size: usize,
    state: *mut fmi3FMUState,
) -> fmi3Status {
    unsafe { crate::fmi2DeSerializeFMUstate(instance, bytes.cast(), size, state) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DoStep(
    instance: fmi3Instance,
    current: fmi3Float64,
    h: fmi3Float64,
    _no_set_fmu_state_prior: fmi3Boolean,
    event_handling_needed: *mut fmi3Boolean,
    terminate_simulation: *mut fmi3Boolean,
    early_return: *mut fmi3Boolean,
    last_successful_time: *mut fmi3Float64,
) -> fmi3Status {
    unsafe {
        with(instance, "fmi3DoStep", |b| {
            if event_handling_needed.is_null()
                || terminate_simulation.is_null()
                || early_return.is_null()
                || last_successful_time.is_null()
            {
                return b.inst.error("fmi3DoStep: NULL output argument");
            }
            let s = b.inst.do_step(current, h);
            if s == Status::Ok {
                b.last_time = current + h;
            }
            *event_handling_needed = false;
            *terminate_simulation = false;
            *early_return = false;
            *last_successful_time = b.last_time;
            s
        })
    }
}

/// A function of a capability this FMU does not declare: an error naming it and why.
unsafe fn unsupported(instance: fmi3Instance, func: &str, why: &str) -> fmi3Status {
    unsafe { with(instance, func, |b| b.inst.error(&format!("{func} {why}"))) }
}

/// Get/Set of a type without variables: zero value references is a legal no-op, any other an
/// error naming the first.
unsafe fn no_variables_of(
    instance: fmi3Instance,
    (vr, nvr): (*const fmi3ValueReference, usize),
    func: &str,
    what: &str,
    _set: bool,
) -> fmi3Status {
    unsafe {
        with(instance, func, |b| match slice(vr, nvr) {
            Some([]) => Status::Ok,
            Some(v) => b.inst.error(&format!(
                "{func}: unknown value reference {} (this FMU has no {what} variables)",
                v[0]
            )),
            None => b.inst.error(&format!("{func}: NULL array")),
        })
    }
}

fmi_abi::fmi3_absent_functions!(
    unsupported: unsupported,
    no_variables: no_variables_of,
    no_me: "this component FMU is Co-Simulation only",
    directional: "no output depends on an input of its own communication point (dependencies=\"\"), so there is no derivative to give",
);

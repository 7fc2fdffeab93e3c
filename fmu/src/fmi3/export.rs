//! The FMI 3.0 C API. Every function of the standard exists (hosts resolve them at load time);
//! those of interfaces or features this FMU does not declare (Model Exchange, Scheduled Execution,
//! event mode, clocks, configuration mode, directional and adjoint derivatives, types without
//! variables) log why and return fmi3Error. The body of each runs under the same NULL checks and
//! panic guard as the FMI 2 functions ([`crate::export`]): a panic becomes fmi3Error and poisons
//! the instance, never an unwind across the C boundary.
#![allow(
    clippy::missing_safety_doc,
    non_upper_case_globals,
    missing_docs,
    clippy::too_many_arguments
)]

use std::ffi::{CString, c_char};
use std::panic::catch_unwind;

use super::sys::*;
use crate::export::{
    as_boolean, as_integer, as_real, debug_logging, free_instance, get_scalars, resource_path, set_scalars,
    slice, str_arg, unsupported, with,
};
use crate::model::{Instance, Status};
use crate::vars::Value;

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
    early_return_allowed: fmi3Boolean,
    required_intermediate: *const fmi3ValueReference,
    n_required_intermediate: usize,
    env: fmi3InstanceEnvironment,
    log_message: fmi3LogMessageCallback,
    intermediate_update: fmi3IntermediateUpdateCallback,
) -> fmi3Instance {
    let result = catch_unwind(|| {
        let Some(logger) = log_message else {
            return std::ptr::null_mut();
        };
        let log_raw = move |status: Status, category: &str, msg: &str| {
            let clean = |s: &str| CString::new(s.replace('\0', " ")).unwrap_or_default();
            let (c, m) = (clean(category), clean(msg));
            // SAFETY: the host's callback, with NUL-terminated strings that outlive the call.
            unsafe { logger(env, crate::export::to_c(status), c.as_ptr(), m.as_ptr()) };
        };
        // SAFETY: strings from the host, NULL-checked by str_arg.
        let name = unsafe { str_arg(instance_name) }.unwrap_or("");
        let refuse = |msg: &str| {
            log_raw(
                Status::Error,
                "logStatusError",
                &format!("fmi3InstantiateCoSimulation: {msg}"),
            );
            std::ptr::null_mut()
        };
        if name.is_empty() {
            return refuse("the instance name is NULL or empty");
        }
        // An airframe's FMU carries its defaults in the resources folder (crate::airframe); FMI 3
        // passes a path with a trailing separator.
        // SAFETY: as above.
        let resources = unsafe { str_arg(resource_path_arg) };
        let defaults = match resources.filter(|r| r.starts_with('/')) {
            Some(dir) => match crate::airframe::read(std::path::Path::new(dir)) {
                Ok(d) => d,
                Err(e) => return refuse(&format!("the airframe in the resources is refused: {e}")),
            },
            None => None,
        };
        let expected = crate::airframe::expected_guid(defaults.as_ref());
        // SAFETY: as above.
        let token = unsafe { str_arg(instantiation_token) };
        if token != Some(&*expected) {
            return refuse(&format!(
                "wrong instantiation token {token:?}, this FMU is {expected}"
            ));
        }
        if event_mode_used {
            return refuse("event mode was requested, but this FMU has none (hasEventMode=\"false\")");
        }
        // SAFETY: an array of n values from the host (the standard's contract), NULL-checked.
        let Some(required) = (unsafe { slice(required_intermediate, n_required_intermediate) }) else {
            return refuse("requiredIntermediateVariables is NULL");
        };
        if let Some(r) = required.iter().find(|r| !super::intermediate::readable(**r)) {
            return refuse(&format!(
                "value reference {r} is not an intermediate variable (intermediateUpdate=\"true\": the states and altitude, or time)"
            ));
        }
        let logger: crate::model::Logger = Box::new(move |s, c, m| log_raw(s, c, m));
        let mut inst = Instance::new(name, logger, logging_on, false);
        inst.fmi3 = true;
        if let Some(d) = defaults {
            inst.set_defaults(d);
        }
        inst.intermediate_hook = intermediate_update.map(|callback| super::intermediate::Hook {
            callback,
            env,
            early_return_allowed,
        });
        // FMI 3 passes a path (with a trailing separator), not a URI; it is not needed either way.
        // SAFETY: as above.
        if let Some(r) = unsafe { str_arg(resource_path_arg) }
            && !r.starts_with('/')
            && resource_path(r).is_none()
        {
            inst.log(
                Status::Warning,
                "logStatusWarning",
                &format!("resource path {r:?} is not an absolute path (not needed)"),
            );
        }
        Box::into_raw(Box::new(inst)).cast()
    });
    result.unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeInstance(instance: fmi3Instance) {
    unsafe { free_instance(instance) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    instance: fmi3Instance,
    logging_on: fmi3Boolean,
    n: usize,
    categories: *const fmi3String,
) -> fmi3Status {
    unsafe { debug_logging(instance, "fmi3SetDebugLogging", logging_on, n, categories) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    instance: fmi3Instance,
    _tolerance_defined: fmi3Boolean,
    _tolerance: fmi3Float64,
    start_time: fmi3Float64,
    stop_time_defined: fmi3Boolean,
    stop_time: fmi3Float64,
) -> fmi3Status {
    let stop = stop_time_defined.then_some(stop_time);
    unsafe {
        with(instance, "fmi3EnterInitializationMode", |inst| {
            if inst.phase() != crate::model::Phase::Instantiated {
                return inst.enter_initialization_mode(); // reports the illegal call
            }
            match inst.experiment(start_time, stop) {
                Status::Ok => inst.enter_initialization_mode(),
                s => s,
            }
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3ExitInitializationMode(instance: fmi3Instance) -> fmi3Status {
    unsafe {
        with(
            instance,
            "fmi3ExitInitializationMode",
            Instance::exit_initialization_mode,
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Terminate(instance: fmi3Instance) -> fmi3Status {
    unsafe { with(instance, "fmi3Terminate", Instance::terminate) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Reset(instance: fmi3Instance) -> fmi3Status {
    unsafe { with(instance, "fmi3Reset", Instance::reset) }
}

/// fmi3Get<Type> / fmi3Set<Type>: a count of value references and a count of values.
macro_rules! scalar_access {
    (get $fn:ident, $ty:ty, $from:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fn(
            instance: fmi3Instance,
            vr: *const fmi3ValueReference,
            nvr: usize,
            values: *mut $ty,
            n_values: usize,
        ) -> fmi3Status {
            unsafe {
                get_scalars(
                    instance,
                    stringify!($fn),
                    (vr, nvr),
                    (values, n_values),
                    $from,
                )
            }
        }
    };
    (set $fn:ident, $ty:ty, $into:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fn(
            instance: fmi3Instance,
            vr: *const fmi3ValueReference,
            nvr: usize,
            values: *const $ty,
            n_values: usize,
        ) -> fmi3Status {
            unsafe {
                set_scalars(
                    instance,
                    stringify!($fn),
                    (vr, nvr),
                    (values, n_values),
                    $into,
                )
            }
        }
    };
}

scalar_access!(get fmi3GetFloat64, fmi3Float64, as_real);
scalar_access!(get fmi3GetInt32, fmi3Int32, as_integer);
scalar_access!(get fmi3GetBoolean, fmi3Boolean, as_boolean);
scalar_access!(set fmi3SetFloat64, fmi3Float64, Value::Real);
scalar_access!(set fmi3SetInt32, fmi3Int32, Value::Integer);
scalar_access!(set fmi3SetBoolean, fmi3Boolean, Value::Boolean);

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFMUState(instance: fmi3Instance, state: *mut fmi3FMUState) -> fmi3Status {
    unsafe { crate::export::get_fmu_state(instance, state, "fmi3GetFMUState") }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFMUState(instance: fmi3Instance, state: fmi3FMUState) -> fmi3Status {
    unsafe { crate::export::set_fmu_state(instance, state, "fmi3SetFMUState") }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeFMUState(instance: fmi3Instance, state: *mut fmi3FMUState) -> fmi3Status {
    unsafe { crate::export::free_fmu_state(instance, state, "fmi3FreeFMUState") }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializedFMUStateSize(
    instance: fmi3Instance,
    state: fmi3FMUState,
    size: *mut usize,
) -> fmi3Status {
    unsafe { crate::export::serialized_fmu_state_size(instance, state, size, "fmi3SerializedFMUStateSize") }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializeFMUState(
    instance: fmi3Instance,
    state: fmi3FMUState,
    bytes: *mut fmi3Byte,
    size: usize,
) -> fmi3Status {
    unsafe {
        crate::export::serialize_fmu_state(instance, state, bytes.cast(), size, "fmi3SerializeFMUState")
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DeserializeFMUState(
    instance: fmi3Instance,
    bytes: *const fmi3Byte,
    size: usize,
    state: *mut fmi3FMUState,
) -> fmi3Status {
    unsafe {
        crate::export::deserialize_fmu_state(instance, bytes.cast(), size, state, "fmi3DeserializeFMUState")
    }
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
pub unsafe extern "C" fn fmi3DoStep(
    instance: fmi3Instance,
    current_communication_point: fmi3Float64,
    communication_step_size: fmi3Float64,
    _no_set_fmu_state_prior: fmi3Boolean,
    event_handling_needed: *mut fmi3Boolean,
    terminate_simulation: *mut fmi3Boolean,
    early_return: *mut fmi3Boolean,
    last_successful_time: *mut fmi3Float64,
) -> fmi3Status {
    let (t, h) = (current_communication_point, communication_step_size);
    // Without an intermediate-update callback: the plain step, under the usual guard.
    let hook = unsafe {
        let mut hook = None;
        let s = with(instance, "fmi3DoStep", |inst| {
            if event_handling_needed.is_null()
                || terminate_simulation.is_null()
                || early_return.is_null()
                || last_successful_time.is_null()
            {
                return inst.error("fmi3DoStep: NULL output argument");
            }
            hook = inst.intermediate_hook;
            if hook.is_some() {
                return Status::Ok;
            }
            let s = inst.do_step(t, h);
            *event_handling_needed = false;
            *early_return = false;
            *terminate_simulation = inst.terminated();
            *last_successful_time = inst.last_successful_time();
            s
        });
        match hook {
            Some(hook) if s == fmi3OK => hook,
            _ => return s,
        }
    };
    // With one: the step reports its sub-steps (no reference to the instance is held meanwhile).
    // SAFETY: a live instance (checked non-NULL by `with` above) and valid out pointers.
    unsafe {
        let raw = instance.cast::<Instance>();
        let (s, outcome) = super::intermediate::observed_step(raw, hook, t, h);
        *event_handling_needed = false;
        *early_return = outcome.early_return;
        *terminate_simulation = (*raw).terminated();
        *last_successful_time = (*raw).last_successful_time();
        crate::export::to_c(s)
    }
}

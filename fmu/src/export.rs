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

use std::ffi::{CString, c_char};
use std::panic::catch_unwind;

use crate::model::{Instance, Status};
use crate::sys::*;
use crate::vars::Value;

mod me;
mod shared;
mod state;
pub use me::*;
pub(crate) use shared::{
    as_boolean, as_integer, as_real, debug_logging, free_instance, get_scalars, no_variables_of, set_scalars,
    slice, slice_mut, str_arg, to_c, unsupported, with,
};
pub(crate) use state::{
    deserialize_fmu_state, free_fmu_state, get_fmu_state, serialize_fmu_state, serialized_fmu_state_size,
    set_fmu_state,
};
pub use state::{
    fmi2DeSerializeFMUstate, fmi2FreeFMUstate, fmi2GetFMUstate, fmi2SerializeFMUstate,
    fmi2SerializedFMUstateSize, fmi2SetFMUstate,
};

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

pub use fmi_abi::ffi::resource_path;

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
        // An airframe's FMU carries its defaults in the resources folder (crate::airframe).
        // SAFETY: as above.
        let res = unsafe { str_arg(fmu_resource_location) };
        let defaults = match res.and_then(resource_path) {
            Some(dir) => match crate::airframe::read(std::path::Path::new(&dir)) {
                Ok(d) => d,
                Err(e) => {
                    log_raw(
                        Status::Error,
                        "logStatusError",
                        &format!("fmi2Instantiate: the airframe in the resources is refused: {e}"),
                        name,
                    );
                    return std::ptr::null_mut();
                }
            },
            None => None,
        };
        let expected = crate::airframe::expected_guid(defaults.as_ref());
        // SAFETY: as above.
        let given = unsafe { str_arg(fmu_guid) };
        if given != Some(&*expected) {
            log_raw(
                Status::Error,
                "logStatusError",
                &format!("fmi2Instantiate: wrong GUID {given:?}, this FMU is {expected}"),
                name,
            );
            return std::ptr::null_mut();
        }
        let owned = name.to_owned();
        let logger: crate::model::Logger = Box::new(move |s, c, m| log_raw(s, c, m, &owned));
        let mut inst = Instance::new(
            name,
            logger,
            logging_on != fmi2False,
            fmu_type == fmi2ModelExchange,
        );
        if let Some(d) = defaults {
            inst.set_defaults(d);
        }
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
    unsafe { free_instance(c) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    logging_on: fmi2Boolean,
    n: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    unsafe { debug_logging(c, "fmi2SetDebugLogging", logging_on != fmi2False, n, categories) }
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

/// fmi2Get<Type> / fmi2Set<Type>: one count for value references and values.
macro_rules! scalar_access {
    (get $fn:ident, $ty:ty, $from:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fn(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            value: *mut $ty,
        ) -> fmi2Status {
            unsafe { get_scalars(c, stringify!($fn), (vr, n), (value, n), $from) }
        }
    };
    (set $fn:ident, $ty:ty, $into:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fn(
            c: fmi2Component,
            vr: *const fmi2ValueReference,
            n: usize,
            value: *const $ty,
        ) -> fmi2Status {
            unsafe { set_scalars(c, stringify!($fn), (vr, n), (value, n), $into) }
        }
    };
}

scalar_access!(get fmi2GetReal, fmi2Real, as_real);
scalar_access!(get fmi2GetInteger, fmi2Integer, as_integer);
scalar_access!(get fmi2GetBoolean, fmi2Boolean, |v| as_boolean(v)
    .map(|b| if b { fmi2True } else { fmi2False }));
scalar_access!(set fmi2SetReal, fmi2Real, Value::Real);
scalar_access!(set fmi2SetInteger, fmi2Integer, Value::Integer);
scalar_access!(set fmi2SetBoolean, fmi2Boolean, |x| Value::Boolean(x != fmi2False));

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    _value: *mut fmi2String,
) -> fmi2Status {
    unsafe { no_variables_of(c, (vr, n), "fmi2GetString", "String", false) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    _value: *const fmi2String,
) -> fmi2Status {
    unsafe { no_variables_of(c, (vr, n), "fmi2SetString", "String", true) }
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
            "is not supported (canInterpolateInputs=\"false\")",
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
            "is not supported (maxOutputDerivativeOrder=\"0\")",
        )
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
        unsupported(
            c,
            "fmi2CancelStep",
            "is not supported: steps are never asynchronous (canRunAsynchronuously=\"false\")",
        )
    }
}

/// The fmi2Get*Status functions: legal after a step, in Co-Simulation only; `answer` is the value
/// for the kind asked (None: Discard, nothing written, as for a kind this FMU has no answer to).
unsafe fn status_query<T>(
    c: fmi2Component,
    func: &str,
    value: *mut T,
    answer: impl FnOnce(&Instance) -> Option<T>,
) -> fmi2Status {
    use crate::model::Phase::*;
    unsafe {
        with(c, func, |inst| {
            if inst.model_exchange() {
                return inst.error(&format!(
                    "{func} is a Co-Simulation function; this instance was instantiated for Model Exchange"
                ));
            }
            if !matches!(inst.phase(), StepComplete | StepFailed | Terminated) {
                return inst.error(&format!(
                    "illegal call sequence: {func} is not allowed in state {:?}",
                    inst.phase()
                ));
            }
            match answer(inst) {
                None => Status::Discard,
                Some(_) if value.is_null() => inst.error(&format!("{func}: NULL value")),
                Some(v) => {
                    *value = v;
                    Status::Ok
                }
            }
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    // No asynchronous steps: there is no pending status to report.
    unsafe { status_query(c, "fmi2GetStatus", value, |_| None) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    unsafe {
        status_query(c, "fmi2GetRealStatus", value, |inst| {
            (kind == fmi2LastSuccessfulTime).then(|| inst.last_successful_time())
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    value: *mut fmi2Integer,
) -> fmi2Status {
    unsafe { status_query(c, "fmi2GetIntegerStatus", value, |_| None) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    unsafe {
        status_query(c, "fmi2GetBooleanStatus", value, |inst| {
            (kind == fmi2Terminated).then(|| if inst.terminated() { fmi2True } else { fmi2False })
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    value: *mut fmi2String,
) -> fmi2Status {
    unsafe { status_query(c, "fmi2GetStringStatus", value, |_| None) }
}

//! The FMI 2.0 Model Exchange functions and `fmi2GetDirectionalDerivative`, converting pointers and
//! statuses for [`crate::me`], under the same NULL checks and panic guard as the rest of the C API.
#![allow(clippy::missing_safety_doc, missing_docs)]

use super::{slice, slice_mut, with};
use crate::model::{Instance, Status};
use crate::sys::*;

fn boolean(b: bool) -> fmi2Boolean {
    if b { fmi2True } else { fmi2False }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterEventMode(c: fmi2Component) -> fmi2Status {
    unsafe { with(c, "fmi2EnterEventMode", Instance::enter_event_mode) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2NewDiscreteStates(c: fmi2Component, info: *mut fmi2EventInfo) -> fmi2Status {
    unsafe {
        with(c, "fmi2NewDiscreteStates", |inst| {
            if info.is_null() {
                return inst.error("fmi2NewDiscreteStates: NULL fmi2EventInfo");
            }
            match inst.new_discrete_states() {
                Ok(e) => {
                    *info = fmi2EventInfo {
                        newDiscreteStatesNeeded: boolean(e.new_discrete_states_needed),
                        terminateSimulation: boolean(e.terminate_simulation),
                        nominalsOfContinuousStatesChanged: fmi2False,
                        valuesOfContinuousStatesChanged: fmi2False,
                        nextEventTimeDefined: boolean(e.next_event_time.is_some()),
                        nextEventTime: e.next_event_time.unwrap_or(0.0),
                    };
                    Status::Ok
                }
                Err(s) => s,
            }
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterContinuousTimeMode(c: fmi2Component) -> fmi2Status {
    unsafe {
        with(
            c,
            "fmi2EnterContinuousTimeMode",
            Instance::enter_continuous_time_mode,
        )
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CompletedIntegratorStep(
    c: fmi2Component,
    _no_set_fmu_state_prior: fmi2Boolean,
    enter_event_mode: *mut fmi2Boolean,
    terminate_simulation: *mut fmi2Boolean,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2CompletedIntegratorStep", |inst| {
            if enter_event_mode.is_null() || terminate_simulation.is_null() {
                return inst.error("fmi2CompletedIntegratorStep: NULL argument");
            }
            match inst.completed_integrator_step() {
                Ok(event) => {
                    *enter_event_mode = boolean(event);
                    *terminate_simulation = fmi2False;
                    Status::Ok
                }
                Err(s) => s,
            }
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetTime(c: fmi2Component, time: fmi2Real) -> fmi2Status {
    unsafe { with(c, "fmi2SetTime", |inst| inst.set_time(time)) }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetContinuousStates(
    c: fmi2Component,
    x: *const fmi2Real,
    nx: usize,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2SetContinuousStates", |inst| match slice(x, nx) {
            Some(x) => inst.set_continuous_states(x),
            None => inst.error("fmi2SetContinuousStates: NULL array"),
        })
    }
}

/// The four "fill an array of nx Reals" functions.
macro_rules! reals_out {
    ($fn:ident, $method:ident) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fn(c: fmi2Component, out: *mut fmi2Real, n: usize) -> fmi2Status {
            unsafe {
                with(c, stringify!($fn), |inst| match slice_mut(out, n) {
                    Some(out) => inst.$method(out),
                    None => inst.error(concat!(stringify!($fn), ": NULL array")),
                })
            }
        }
    };
}

reals_out!(fmi2GetDerivatives, get_derivatives);
reals_out!(fmi2GetContinuousStates, get_continuous_states);
reals_out!(fmi2GetNominalsOfContinuousStates, get_nominals);

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetEventIndicators(
    c: fmi2Component,
    out: *mut fmi2Real,
    n: usize,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2GetEventIndicators", |inst| match slice_mut(out, n) {
            Some(out) => inst.get_event_indicators(out.len()),
            None => inst.error("fmi2GetEventIndicators: NULL array"),
        })
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    v_unknown: *const fmi2ValueReference,
    n_unknown: usize,
    v_known: *const fmi2ValueReference,
    n_known: usize,
    dv_known: *const fmi2Real,
    dv_unknown: *mut fmi2Real,
) -> fmi2Status {
    unsafe {
        with(c, "fmi2GetDirectionalDerivative", |inst| {
            let (Some(unknowns), Some(knowns), Some(dv_k), Some(dv_u)) = (
                slice(v_unknown, n_unknown),
                slice(v_known, n_known),
                slice(dv_known, n_known),
                slice_mut(dv_unknown, n_unknown),
            ) else {
                return inst.error("fmi2GetDirectionalDerivative: NULL array");
            };
            inst.directional_derivative(unknowns, knowns, dv_k, dv_u)
        })
    }
}

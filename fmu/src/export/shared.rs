//! The bodies the FMI 2 and FMI 3 functions share. The two standards differ in names, in the
//! types of a boolean and in FMI 3's separate count of values, not in what a call does, so each
//! exported function is a few lines that translate its arguments and call one of these. Both
//! standards' components and statuses are the same C types (`void*`, an unsigned enum with the
//! same numbering), which is what lets one body serve both.

use std::ffi::{c_char, c_uint, c_void};

pub(crate) use fmi_abi::ffi::{panic_text, slice, slice_mut, str_arg};
use std::panic::{AssertUnwindSafe, catch_unwind};

use crate::model::{Instance, Status};
use crate::vars::Value;

/// A status as both standards number it (fmi2Status and fmi3Status: OK 0 … Fatal 4).
pub(crate) type CStatus = c_uint;
/// A component (fmi2Component) or instance (fmi3Instance).
pub(crate) type Component = *mut c_void;

const C_OK: CStatus = 0;
const C_ERROR: CStatus = 3;

pub(crate) fn to_c(s: Status) -> CStatus {
    match s {
        Status::Ok => C_OK,
        Status::Warning => 1,
        Status::Discard => 2,
        Status::Error => C_ERROR,
        Status::Fatal => 4,
    }
}

/// Runs `f` on the instance behind `c`, with NULL check and panic guard.
pub(crate) unsafe fn with(c: Component, func: &str, f: impl FnOnce(&mut Instance) -> Status) -> CStatus {
    if c.is_null() {
        return C_ERROR;
    }
    // SAFETY: a non-NULL component is one the instantiate function returned (the standards' contract).
    let inst = unsafe { &mut *c.cast::<Instance>() };
    match catch_unwind(AssertUnwindSafe(|| f(inst))) {
        Ok(s) => to_c(s),
        Err(p) => {
            inst.poison();
            inst.error(&format!(
                "{func}: internal error (panic: {}); the instance must be reset or freed",
                panic_text(&*p)
            ));
            C_ERROR
        }
    }
}

/// Frees an instance; NULL is a no-op, as both standards say.
pub(crate) unsafe fn free_instance(c: Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(|| {
        // SAFETY: a component from the instantiate function, freed once (the standards' contract).
        drop(unsafe { Box::from_raw(c.cast::<Instance>()) });
    });
}

/// fmi2SetDebugLogging / fmi3SetDebugLogging.
pub(crate) unsafe fn debug_logging(
    c: Component,
    func: &str,
    on: bool,
    n: usize,
    categories: *const *const c_char,
) -> CStatus {
    unsafe {
        with(c, func, |inst| {
            let Some(cats) = slice(categories, n) else {
                return inst.error(&format!("{func}: categories is NULL"));
            };
            let names: Option<Vec<&str>> = cats.iter().map(|s| str_arg(*s)).collect();
            match names {
                Some(names) => inst.set_debug_logging(on, &names),
                None => inst.error(&format!("{func}: a category name is NULL or not UTF-8")),
            }
        })
    }
}

/// Every variable of this FMU is a scalar, so FMI 3's count of values must equal its count of
/// value references (FMI 2 has one count for both).
fn scalars(inst: &Instance, func: &str, nvr: usize, n_values: usize) -> Result<(), Status> {
    if nvr == n_values {
        Ok(())
    } else {
        Err(inst.error(&format!(
            "{func}: {n_values} values for {nvr} value references; every variable of this FMU is a scalar"
        )))
    }
}

/// The value if it is a Real (what a Get of that type may return).
pub(crate) fn as_real(v: Value) -> Option<f64> {
    if let Value::Real(x) = v { Some(x) } else { None }
}

/// The value if it is an Integer.
pub(crate) fn as_integer(v: Value) -> Option<i32> {
    if let Value::Integer(x) = v { Some(x) } else { None }
}

/// The value if it is a Boolean.
pub(crate) fn as_boolean(v: Value) -> Option<bool> {
    if let Value::Boolean(x) = v { Some(x) } else { None }
}

/// A Get of one C type: `from` takes the value out of the variable, None when it is of another type.
pub(crate) unsafe fn get_scalars<T>(
    c: Component,
    func: &str,
    (vr, nvr): (*const u32, usize),
    (values, n_values): (*mut T, usize),
    from: fn(Value) -> Option<T>,
) -> CStatus {
    unsafe {
        with(c, func, |inst| {
            if let Err(s) = scalars(inst, func, nvr, n_values) {
                return s;
            }
            let (Some(vrs), Some(out)) = (slice(vr, nvr), slice_mut(values, n_values)) else {
                return inst.error(&format!("{func}: NULL array"));
            };
            inst.get(func, vrs, &mut |i, v| match from(v) {
                Some(x) => {
                    out[i] = x;
                    true
                }
                None => false,
            })
        })
    }
}

/// A Set of one C type: `into` makes the variable's value of the C value.
pub(crate) unsafe fn set_scalars<T: Copy>(
    c: Component,
    func: &str,
    (vr, nvr): (*const u32, usize),
    (values, n_values): (*const T, usize),
    into: fn(T) -> Value,
) -> CStatus {
    unsafe {
        with(c, func, |inst| {
            if let Err(s) = scalars(inst, func, nvr, n_values) {
                return s;
            }
            let (Some(vrs), Some(vals)) = (slice(vr, nvr), slice(values, n_values)) else {
                return inst.error(&format!("{func}: NULL array"));
            };
            inst.set(func, vrs, &|i| into(vals[i]))
        })
    }
}

/// Get (`set` false) or Set for a type this FMU has no variables of: OK for none (after the same
/// state checks as any Get or Set), an error naming the first value reference otherwise.
pub(crate) unsafe fn no_variables_of(
    c: Component,
    (vr, nvr): (*const u32, usize),
    func: &str,
    what: &str,
    set: bool,
) -> CStatus {
    unsafe {
        with(c, func, |inst| match slice(vr, nvr) {
            Some([]) if set => inst.set(func, &[], &|_| Value::Boolean(false)),
            Some([]) => inst.get(func, &[], &mut |_, _| true),
            Some(v) => inst.error(&format!(
                "{func}: unknown value reference {} (this FMU has no {what} variables)",
                v[0]
            )),
            None => inst.error(&format!("{func}: NULL array")),
        })
    }
}

/// A function of an interface or capability this FMU does not declare: an error saying which.
pub(crate) unsafe fn unsupported(c: Component, func: &str, why: &str) -> CStatus {
    unsafe { with(c, func, |inst| inst.error(&format!("{func} {why}"))) }
}

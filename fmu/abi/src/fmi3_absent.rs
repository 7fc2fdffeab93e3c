//! The FMI 3.0 functions a Co-Simulation-only FMU without clocks, event mode, structural
//! parameters, derivatives or variables of the narrower types still has to export (hosts resolve
//! every symbol of fmi3Functions.h at load time): one list, written once, for both FMU libraries.
//!
//! Each library invokes [`fmi3_absent_functions!`] once, naming its own two handlers; the macro
//! expands to `#[no_mangle]` functions in the invoking crate (this crate exports no symbol itself).

/// Defines every FMI 3.0 function of a capability such an FMU does not declare.
///
/// - `unsupported`: `unsafe fn(fmi3Instance, func: &str, why: &str) -> fmi3Status`, which logs
///   `func why` and returns fmi3Error (`why` starts with "is not supported: ");
/// - `no_variables`: `unsafe fn(fmi3Instance, (vr, nvr), func, what, set) -> fmi3Status`, for the
///   Get/Set functions of a type the FMU has no variable of (zero value references is fmi3OK
///   in a state where the call is legal, any other an error naming the first);
/// - `no_me`: why Model Exchange is absent (also what instantiating it or Scheduled Execution
///   logs, before it returns NULL); `directional`: why directional derivatives are absent.
#[macro_export]
macro_rules! fmi3_absent_functions {
    (unsupported: $u:path, no_variables: $nv:path, no_me: $no_me:expr, directional: $dd:expr $(,)?) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn fmi3InstantiateModelExchange(
            _instance_name: $crate::sys3::fmi3String,
            _instantiation_token: $crate::sys3::fmi3String,
            _resource_path: $crate::sys3::fmi3String,
            _visible: $crate::sys3::fmi3Boolean,
            _logging_on: $crate::sys3::fmi3Boolean,
            env: $crate::sys3::fmi3InstanceEnvironment,
            log_message: $crate::sys3::fmi3LogMessageCallback,
        ) -> $crate::sys3::fmi3Instance {
            unsafe { $crate::ffi::refuse_interface3(log_message, env, "fmi3InstantiateModelExchange", $no_me) }
        }

        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
            _instance_name: $crate::sys3::fmi3String,
            _instantiation_token: $crate::sys3::fmi3String,
            _resource_path: $crate::sys3::fmi3String,
            _visible: $crate::sys3::fmi3Boolean,
            _logging_on: $crate::sys3::fmi3Boolean,
            env: $crate::sys3::fmi3InstanceEnvironment,
            log_message: $crate::sys3::fmi3LogMessageCallback,
            _clock_update: $crate::sys3::fmi3ClockUpdateCallback,
            _lock: $crate::sys3::fmi3LockPreemptionCallback,
            _unlock: $crate::sys3::fmi3UnlockPreemptionCallback,
        ) -> $crate::sys3::fmi3Instance {
            unsafe { $crate::ffi::refuse_interface3(log_message, env, "fmi3InstantiateScheduledExecution", $no_me) }
        }

        $crate::__fmi3_unsupported!($u, fmi3EnterEventMode(), "this FMU has no event mode (hasEventMode=\"false\")");
        $crate::__fmi3_unsupported!($u, fmi3EnterConfigurationMode(), "this FMU has no structural parameters");
        $crate::__fmi3_unsupported!($u, fmi3ExitConfigurationMode(), "this FMU has no structural parameters");
        $crate::__fmi3_unsupported!($u, fmi3EvaluateDiscreteStates(), "this FMU has no event mode");
        $crate::__fmi3_unsupported!($u, fmi3UpdateDiscreteStates(a: *mut $crate::sys3::fmi3Boolean, b: *mut $crate::sys3::fmi3Boolean, c: *mut $crate::sys3::fmi3Boolean, d: *mut $crate::sys3::fmi3Boolean, e: *mut $crate::sys3::fmi3Boolean, f: *mut $crate::sys3::fmi3Float64), "this FMU has no event mode");
        $crate::__fmi3_unsupported!($u, fmi3GetNumberOfVariableDependencies(vr: $crate::sys3::fmi3ValueReference, n: *mut usize), "the dependencies are in modelDescription.xml (providesPerElementDependencies=\"false\")");
        $crate::__fmi3_unsupported!($u, fmi3GetVariableDependencies(dependent: $crate::sys3::fmi3ValueReference, a: *mut usize, b: *mut $crate::sys3::fmi3ValueReference, c: *mut usize, d: *mut $crate::sys3::fmi3DependencyKind, n: usize), "the dependencies are in modelDescription.xml (providesPerElementDependencies=\"false\")");
        $crate::__fmi3_unsupported!($u, fmi3GetDirectionalDerivative(a: *const $crate::sys3::fmi3ValueReference, b: usize, c: *const $crate::sys3::fmi3ValueReference, d: usize, e: *const $crate::sys3::fmi3Float64, f: usize, g: *mut $crate::sys3::fmi3Float64, h: usize), $dd);
        $crate::__fmi3_unsupported!($u, fmi3GetAdjointDerivative(a: *const $crate::sys3::fmi3ValueReference, b: usize, c: *const $crate::sys3::fmi3ValueReference, d: usize, e: *const $crate::sys3::fmi3Float64, f: usize, g: *mut $crate::sys3::fmi3Float64, h: usize), "providesAdjointDerivatives=\"false\"");
        $crate::__fmi3_unsupported!($u, fmi3GetOutputDerivatives(a: *const $crate::sys3::fmi3ValueReference, b: usize, c: *const $crate::sys3::fmi3Int32, d: *mut $crate::sys3::fmi3Float64, e: usize), "maxOutputDerivativeOrder=\"0\"");
        $crate::__fmi3_unsupported!($u, fmi3GetIntervalDecimal(a: *const $crate::sys3::fmi3ValueReference, b: usize, c: *mut $crate::sys3::fmi3Float64, d: *mut $crate::sys3::fmi3IntervalQualifier), "this FMU has no clocks");
        $crate::__fmi3_unsupported!($u, fmi3GetIntervalFraction(a: *const $crate::sys3::fmi3ValueReference, b: usize, c: *mut $crate::sys3::fmi3UInt64, d: *mut $crate::sys3::fmi3UInt64, e: *mut $crate::sys3::fmi3IntervalQualifier), "this FMU has no clocks");
        $crate::__fmi3_unsupported!($u, fmi3GetShiftDecimal(a: *const $crate::sys3::fmi3ValueReference, b: usize, c: *mut $crate::sys3::fmi3Float64), "this FMU has no clocks");
        $crate::__fmi3_unsupported!($u, fmi3GetShiftFraction(a: *const $crate::sys3::fmi3ValueReference, b: usize, c: *mut $crate::sys3::fmi3UInt64, d: *mut $crate::sys3::fmi3UInt64), "this FMU has no clocks");
        $crate::__fmi3_unsupported!($u, fmi3SetIntervalDecimal(a: *const $crate::sys3::fmi3ValueReference, b: usize, c: *const $crate::sys3::fmi3Float64), "this FMU has no clocks");
        $crate::__fmi3_unsupported!($u, fmi3SetIntervalFraction(a: *const $crate::sys3::fmi3ValueReference, b: usize, c: *const $crate::sys3::fmi3UInt64, d: *const $crate::sys3::fmi3UInt64), "this FMU has no clocks");
        $crate::__fmi3_unsupported!($u, fmi3SetShiftDecimal(a: *const $crate::sys3::fmi3ValueReference, b: usize, c: *const $crate::sys3::fmi3Float64), "this FMU has no clocks");
        $crate::__fmi3_unsupported!($u, fmi3SetShiftFraction(a: *const $crate::sys3::fmi3ValueReference, b: usize, c: *const $crate::sys3::fmi3UInt64, d: *const $crate::sys3::fmi3UInt64), "this FMU has no clocks");
        $crate::__fmi3_unsupported!($u, fmi3ActivateModelPartition(clock: $crate::sys3::fmi3ValueReference, t: $crate::sys3::fmi3Float64), "this FMU has no Scheduled Execution interface");
        $crate::__fmi3_unsupported!($u, fmi3EnterContinuousTimeMode(), $no_me);
        $crate::__fmi3_unsupported!($u, fmi3CompletedIntegratorStep(a: $crate::sys3::fmi3Boolean, b: *mut $crate::sys3::fmi3Boolean, c: *mut $crate::sys3::fmi3Boolean), $no_me);
        $crate::__fmi3_unsupported!($u, fmi3SetTime(t: $crate::sys3::fmi3Float64), $no_me);
        $crate::__fmi3_unsupported!($u, fmi3SetContinuousStates(x: *const $crate::sys3::fmi3Float64, n: usize), $no_me);
        $crate::__fmi3_unsupported!($u, fmi3GetContinuousStateDerivatives(x: *mut $crate::sys3::fmi3Float64, n: usize), $no_me);
        $crate::__fmi3_unsupported!($u, fmi3GetEventIndicators(x: *mut $crate::sys3::fmi3Float64, n: usize), $no_me);
        $crate::__fmi3_unsupported!($u, fmi3GetContinuousStates(x: *mut $crate::sys3::fmi3Float64, n: usize), $no_me);
        $crate::__fmi3_unsupported!($u, fmi3GetNominalsOfContinuousStates(x: *mut $crate::sys3::fmi3Float64, n: usize), $no_me);
        $crate::__fmi3_unsupported!($u, fmi3GetNumberOfEventIndicators(n: *mut usize), $no_me);
        $crate::__fmi3_unsupported!($u, fmi3GetNumberOfContinuousStates(n: *mut usize), $no_me);

        $crate::__fmi3_no_variables!($nv, fmi3GetFloat32, *mut $crate::sys3::fmi3Float32, "Float32", false);
        $crate::__fmi3_no_variables!($nv, fmi3GetInt8, *mut $crate::sys3::fmi3Int8, "Int8", false);
        $crate::__fmi3_no_variables!($nv, fmi3GetUInt8, *mut $crate::sys3::fmi3UInt8, "UInt8", false);
        $crate::__fmi3_no_variables!($nv, fmi3GetInt16, *mut $crate::sys3::fmi3Int16, "Int16", false);
        $crate::__fmi3_no_variables!($nv, fmi3GetUInt16, *mut $crate::sys3::fmi3UInt16, "UInt16", false);
        $crate::__fmi3_no_variables!($nv, fmi3GetUInt32, *mut $crate::sys3::fmi3UInt32, "UInt32", false);
        $crate::__fmi3_no_variables!($nv, fmi3GetInt64, *mut $crate::sys3::fmi3Int64, "Int64", false);
        $crate::__fmi3_no_variables!($nv, fmi3GetUInt64, *mut $crate::sys3::fmi3UInt64, "UInt64", false);
        $crate::__fmi3_no_variables!($nv, fmi3GetString, *mut $crate::sys3::fmi3String, "String", false);
        $crate::__fmi3_no_variables!($nv, fmi3SetFloat32, *const $crate::sys3::fmi3Float32, "Float32", true);
        $crate::__fmi3_no_variables!($nv, fmi3SetInt8, *const $crate::sys3::fmi3Int8, "Int8", true);
        $crate::__fmi3_no_variables!($nv, fmi3SetUInt8, *const $crate::sys3::fmi3UInt8, "UInt8", true);
        $crate::__fmi3_no_variables!($nv, fmi3SetInt16, *const $crate::sys3::fmi3Int16, "Int16", true);
        $crate::__fmi3_no_variables!($nv, fmi3SetUInt16, *const $crate::sys3::fmi3UInt16, "UInt16", true);
        $crate::__fmi3_no_variables!($nv, fmi3SetUInt32, *const $crate::sys3::fmi3UInt32, "UInt32", true);
        $crate::__fmi3_no_variables!($nv, fmi3SetInt64, *const $crate::sys3::fmi3Int64, "Int64", true);
        $crate::__fmi3_no_variables!($nv, fmi3SetUInt64, *const $crate::sys3::fmi3UInt64, "UInt64", true);
        $crate::__fmi3_no_variables!($nv, fmi3SetString, *const $crate::sys3::fmi3String, "String", true);

        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn fmi3GetBinary(
            instance: $crate::sys3::fmi3Instance,
            vr: *const $crate::sys3::fmi3ValueReference,
            nvr: usize,
            _sizes: *mut usize,
            _values: *mut $crate::sys3::fmi3Binary,
            _n_values: usize,
        ) -> $crate::sys3::fmi3Status {
            unsafe { $nv(instance, (vr, nvr), "fmi3GetBinary", "Binary", false) }
        }

        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn fmi3SetBinary(
            instance: $crate::sys3::fmi3Instance,
            vr: *const $crate::sys3::fmi3ValueReference,
            nvr: usize,
            _sizes: *const usize,
            _values: *const $crate::sys3::fmi3Binary,
            _n_values: usize,
        ) -> $crate::sys3::fmi3Status {
            unsafe { $nv(instance, (vr, nvr), "fmi3SetBinary", "Binary", true) }
        }

        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn fmi3GetClock(
            instance: $crate::sys3::fmi3Instance,
            vr: *const $crate::sys3::fmi3ValueReference,
            nvr: usize,
            _values: *mut $crate::sys3::fmi3Clock,
        ) -> $crate::sys3::fmi3Status {
            unsafe { $nv(instance, (vr, nvr), "fmi3GetClock", "Clock", false) }
        }

        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn fmi3SetClock(
            instance: $crate::sys3::fmi3Instance,
            vr: *const $crate::sys3::fmi3ValueReference,
            nvr: usize,
            _values: *const $crate::sys3::fmi3Clock,
        ) -> $crate::sys3::fmi3Status {
            unsafe { $nv(instance, (vr, nvr), "fmi3SetClock", "Clock", true) }
        }
    };
}

/// One function of [`fmi3_absent_functions!`]: fmi3Error through the library's handler.
#[doc(hidden)]
#[macro_export]
macro_rules! __fmi3_unsupported {
    ($u:path, $fn:ident ( $($arg:ident : $ty:ty),* ), $why:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fn(instance: $crate::sys3::fmi3Instance $(, $arg: $ty)*) -> $crate::sys3::fmi3Status {
            $(let _ = $arg;)*
            unsafe { $u(instance, stringify!($fn), &format!("is not supported: {}", $why)) }
        }
    };
}

/// One Get/Set function of a type without variables, for [`fmi3_absent_functions!`].
#[doc(hidden)]
#[macro_export]
macro_rules! __fmi3_no_variables {
    ($nv:path, $fn:ident, $ty:ty, $what:expr, $set:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fn(
            instance: $crate::sys3::fmi3Instance,
            vr: *const $crate::sys3::fmi3ValueReference,
            nvr: usize,
            _values: $ty,
            _n_values: usize,
        ) -> $crate::sys3::fmi3Status {
            unsafe { $nv(instance, (vr, nvr), stringify!($fn), $what, $set) }
        }
    };
}

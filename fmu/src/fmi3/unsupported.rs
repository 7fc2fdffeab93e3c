//! The FMI 3.0 functions of the interfaces and features this FMU does not declare (Model Exchange,
//! Scheduled Execution, event mode, clocks, configuration mode, directional and adjoint
//! derivatives): each exists, because hosts resolve every symbol at load time, and each logs why and
//! returns fmi3Error.
#![allow(
    clippy::missing_safety_doc,
    non_upper_case_globals,
    missing_docs,
    clippy::too_many_arguments
)]

use super::sys::*;
use crate::export::unsupported;

/// Functions of features this FMU does not declare: fmi3Error and a log line saying which.
macro_rules! unsupported {
    ($fn:ident ( $($arg:ident : $ty:ty),* ), $why:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fn(instance: fmi3Instance $(, $arg: $ty)*) -> fmi3Status {
            $(let _ = $arg;)*
            unsafe { unsupported(instance, stringify!($fn), &format!("is not supported: {}", $why)) }
        }
    };
}

const NO_ME: &str = "this FMI 3 FMU is Co-Simulation only (quadcopter.fmu, FMI 2, offers Model Exchange)";
const NO_CLOCKS: &str = "this FMU has no clocks";

unsupported!(
    fmi3EnterEventMode(),
    "this FMU has no event mode (hasEventMode=\"false\")"
);
unsupported!(
    fmi3EnterConfigurationMode(),
    "this FMU has no structural parameters"
);
unsupported!(
    fmi3ExitConfigurationMode(),
    "this FMU has no structural parameters"
);
unsupported!(fmi3EvaluateDiscreteStates(), "this FMU has no event mode");
unsupported!(
    fmi3UpdateDiscreteStates(
        a: *mut fmi3Boolean,
        b: *mut fmi3Boolean,
        c: *mut fmi3Boolean,
        d: *mut fmi3Boolean,
        e: *mut fmi3Boolean,
        f: *mut fmi3Float64
    ),
    "this FMU has no event mode"
);
unsupported!(
    fmi3GetNumberOfVariableDependencies(vr: fmi3ValueReference, n: *mut usize),
    "the dependencies are in modelDescription.xml (providesPerElementDependencies=\"false\")"
);
unsupported!(
    fmi3GetVariableDependencies(
        dependent: fmi3ValueReference,
        a: *mut usize,
        b: *mut fmi3ValueReference,
        c: *mut usize,
        d: *mut fmi3DependencyKind,
        n: usize
    ),
    "the dependencies are in modelDescription.xml (providesPerElementDependencies=\"false\")"
);
unsupported!(
    fmi3GetDirectionalDerivative(
        a: *const fmi3ValueReference,
        b: usize,
        c: *const fmi3ValueReference,
        d: usize,
        e: *const fmi3Float64,
        f: usize,
        g: *mut fmi3Float64,
        h: usize
    ),
    "in Co-Simulation the outputs (states) do not depend on the inputs at the same instant; quadcopter.fmu's Model Exchange interface (FMI 2) offers exact directional derivatives"
);
unsupported!(
    fmi3GetAdjointDerivative(
        a: *const fmi3ValueReference,
        b: usize,
        c: *const fmi3ValueReference,
        d: usize,
        e: *const fmi3Float64,
        f: usize,
        g: *mut fmi3Float64,
        h: usize
    ),
    "providesAdjointDerivatives=\"false\""
);
unsupported!(
    fmi3GetOutputDerivatives(
        a: *const fmi3ValueReference,
        b: usize,
        c: *const fmi3Int32,
        d: *mut fmi3Float64,
        e: usize
    ),
    "maxOutputDerivativeOrder=\"0\""
);
unsupported!(
    fmi3GetIntervalDecimal(a: *const fmi3ValueReference, b: usize, c: *mut fmi3Float64, d: *mut fmi3IntervalQualifier),
    NO_CLOCKS
);
unsupported!(
    fmi3GetIntervalFraction(
        a: *const fmi3ValueReference,
        b: usize,
        c: *mut fmi3UInt64,
        d: *mut fmi3UInt64,
        e: *mut fmi3IntervalQualifier
    ),
    NO_CLOCKS
);
unsupported!(
    fmi3GetShiftDecimal(a: *const fmi3ValueReference, b: usize, c: *mut fmi3Float64),
    NO_CLOCKS
);
unsupported!(
    fmi3GetShiftFraction(a: *const fmi3ValueReference, b: usize, c: *mut fmi3UInt64, d: *mut fmi3UInt64),
    NO_CLOCKS
);
unsupported!(
    fmi3SetIntervalDecimal(a: *const fmi3ValueReference, b: usize, c: *const fmi3Float64),
    NO_CLOCKS
);
unsupported!(
    fmi3SetIntervalFraction(a: *const fmi3ValueReference, b: usize, c: *const fmi3UInt64, d: *const fmi3UInt64),
    NO_CLOCKS
);
unsupported!(
    fmi3SetShiftDecimal(a: *const fmi3ValueReference, b: usize, c: *const fmi3Float64),
    NO_CLOCKS
);
unsupported!(
    fmi3SetShiftFraction(a: *const fmi3ValueReference, b: usize, c: *const fmi3UInt64, d: *const fmi3UInt64),
    NO_CLOCKS
);
unsupported!(fmi3ActivateModelPartition(clock: fmi3ValueReference, t: fmi3Float64), "this FMU has no Scheduled Execution interface");
unsupported!(fmi3EnterContinuousTimeMode(), NO_ME);
unsupported!(
    fmi3CompletedIntegratorStep(a: fmi3Boolean, b: *mut fmi3Boolean, c: *mut fmi3Boolean),
    NO_ME
);
unsupported!(fmi3SetTime(t: fmi3Float64), NO_ME);
unsupported!(fmi3SetContinuousStates(x: *const fmi3Float64, n: usize), NO_ME);
unsupported!(fmi3GetContinuousStateDerivatives(x: *mut fmi3Float64, n: usize), NO_ME);
unsupported!(fmi3GetEventIndicators(x: *mut fmi3Float64, n: usize), NO_ME);
unsupported!(fmi3GetContinuousStates(x: *mut fmi3Float64, n: usize), NO_ME);
unsupported!(fmi3GetNominalsOfContinuousStates(x: *mut fmi3Float64, n: usize), NO_ME);
unsupported!(fmi3GetNumberOfEventIndicators(n: *mut usize), NO_ME);
unsupported!(fmi3GetNumberOfContinuousStates(n: *mut usize), NO_ME);

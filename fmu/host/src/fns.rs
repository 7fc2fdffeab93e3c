//! The FMI 2 function table the host resolves from an FMU's library, and the macro that declares
//! such tables (also used for the Model Exchange and FMI 3 ones).

use std::ffi::c_char;

use fmu::sys::*;

use crate::host::HostError;

macro_rules! fns {
    ($(#[$doc:meta])* $table:ident; $($name:ident: $ty:ty,)*) => {
        $(#[$doc])*
        #[allow(non_snake_case, missing_docs)]
        pub struct $table { $(pub $name: $ty,)* }

        impl $table {
            pub(crate) fn load(lib: &libloading::Library, path: &str) -> Result<Self, HostError> {
                Ok(Self { $($name: {
                    // SAFETY: the symbol is an FMI function of the declared C signature (the standard).
                    let sym: libloading::Symbol<$ty> = unsafe { lib.get(concat!(stringify!($name), "\0").as_bytes()) }
                        .map_err(|_| HostError::MissingFunction { library: path.to_owned(), function: stringify!($name) })?;
                    *sym
                },)* })
            }
        }
    };
}

pub(crate) use fns;

pub(crate) type C = fmi2Component;
type Vr = *const fmi2ValueReference;
fns! {
    /// Every FMI 2 common and CS function, resolved at load time.
    Fns;
    fmi2GetTypesPlatform: unsafe extern "C" fn() -> *const c_char,
    fmi2GetVersion: unsafe extern "C" fn() -> *const c_char,
    fmi2SetDebugLogging: unsafe extern "C" fn(C, fmi2Boolean, usize, *const fmi2String) -> fmi2Status,
    fmi2Instantiate: unsafe extern "C" fn(fmi2String, fmi2Type, fmi2String, fmi2String, *const fmi2CallbackFunctions, fmi2Boolean, fmi2Boolean) -> C,
    fmi2FreeInstance: unsafe extern "C" fn(C),
    fmi2SetupExperiment: unsafe extern "C" fn(C, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real) -> fmi2Status,
    fmi2EnterInitializationMode: unsafe extern "C" fn(C) -> fmi2Status,
    fmi2ExitInitializationMode: unsafe extern "C" fn(C) -> fmi2Status,
    fmi2Terminate: unsafe extern "C" fn(C) -> fmi2Status,
    fmi2Reset: unsafe extern "C" fn(C) -> fmi2Status,
    fmi2GetReal: unsafe extern "C" fn(C, Vr, usize, *mut fmi2Real) -> fmi2Status,
    fmi2GetInteger: unsafe extern "C" fn(C, Vr, usize, *mut fmi2Integer) -> fmi2Status,
    fmi2GetBoolean: unsafe extern "C" fn(C, Vr, usize, *mut fmi2Boolean) -> fmi2Status,
    fmi2GetString: unsafe extern "C" fn(C, Vr, usize, *mut fmi2String) -> fmi2Status,
    fmi2SetReal: unsafe extern "C" fn(C, Vr, usize, *const fmi2Real) -> fmi2Status,
    fmi2SetInteger: unsafe extern "C" fn(C, Vr, usize, *const fmi2Integer) -> fmi2Status,
    fmi2SetBoolean: unsafe extern "C" fn(C, Vr, usize, *const fmi2Boolean) -> fmi2Status,
    fmi2SetString: unsafe extern "C" fn(C, Vr, usize, *const fmi2String) -> fmi2Status,
    fmi2GetFMUstate: unsafe extern "C" fn(C, *mut fmi2FMUstate) -> fmi2Status,
    fmi2SetFMUstate: unsafe extern "C" fn(C, fmi2FMUstate) -> fmi2Status,
    fmi2FreeFMUstate: unsafe extern "C" fn(C, *mut fmi2FMUstate) -> fmi2Status,
    fmi2SerializedFMUstateSize: unsafe extern "C" fn(C, fmi2FMUstate, *mut usize) -> fmi2Status,
    fmi2SerializeFMUstate: unsafe extern "C" fn(C, fmi2FMUstate, *mut fmi2Byte, usize) -> fmi2Status,
    fmi2DeSerializeFMUstate: unsafe extern "C" fn(C, *const fmi2Byte, usize, *mut fmi2FMUstate) -> fmi2Status,
    fmi2GetDirectionalDerivative: unsafe extern "C" fn(C, Vr, usize, Vr, usize, *const fmi2Real, *mut fmi2Real) -> fmi2Status,
    fmi2SetRealInputDerivatives: unsafe extern "C" fn(C, Vr, usize, *const fmi2Integer, *const fmi2Real) -> fmi2Status,
    fmi2GetRealOutputDerivatives: unsafe extern "C" fn(C, Vr, usize, *const fmi2Integer, *mut fmi2Real) -> fmi2Status,
    fmi2DoStep: unsafe extern "C" fn(C, fmi2Real, fmi2Real, fmi2Boolean) -> fmi2Status,
    fmi2CancelStep: unsafe extern "C" fn(C) -> fmi2Status,
    fmi2GetStatus: unsafe extern "C" fn(C, fmi2StatusKind, *mut fmi2Status) -> fmi2Status,
    fmi2GetRealStatus: unsafe extern "C" fn(C, fmi2StatusKind, *mut fmi2Real) -> fmi2Status,
    fmi2GetIntegerStatus: unsafe extern "C" fn(C, fmi2StatusKind, *mut fmi2Integer) -> fmi2Status,
    fmi2GetBooleanStatus: unsafe extern "C" fn(C, fmi2StatusKind, *mut fmi2Boolean) -> fmi2Status,
    fmi2GetStringStatus: unsafe extern "C" fn(C, fmi2StatusKind, *mut fmi2String) -> fmi2Status,
}

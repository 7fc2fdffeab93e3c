//! Our hand-written FMI 2 types and exported signatures against bindgen's bindings of the official
//! headers (fmi-sys): a mismatch is a compile error here.

use fmi_sys::fmi2 as b;
use fmu::export::*;

#[test]
fn exported_functions_have_the_standard_signatures() {
    let _: b::fmi2GetTypesPlatformTYPE = Some(fmi2GetTypesPlatform);
    let _: b::fmi2GetVersionTYPE = Some(fmi2GetVersion);
    let _: b::fmi2SetDebugLoggingTYPE = Some(fmi2SetDebugLogging);
    let _: b::fmi2FreeInstanceTYPE = Some(fmi2FreeInstance);
    let _: b::fmi2SetupExperimentTYPE = Some(fmi2SetupExperiment);
    let _: b::fmi2EnterInitializationModeTYPE = Some(fmi2EnterInitializationMode);
    let _: b::fmi2ExitInitializationModeTYPE = Some(fmi2ExitInitializationMode);
    let _: b::fmi2TerminateTYPE = Some(fmi2Terminate);
    let _: b::fmi2ResetTYPE = Some(fmi2Reset);
    let _: b::fmi2GetRealTYPE = Some(fmi2GetReal);
    let _: b::fmi2GetIntegerTYPE = Some(fmi2GetInteger);
    let _: b::fmi2GetBooleanTYPE = Some(fmi2GetBoolean);
    let _: b::fmi2GetStringTYPE = Some(fmi2GetString);
    let _: b::fmi2SetRealTYPE = Some(fmi2SetReal);
    let _: b::fmi2SetIntegerTYPE = Some(fmi2SetInteger);
    let _: b::fmi2SetBooleanTYPE = Some(fmi2SetBoolean);
    let _: b::fmi2SetStringTYPE = Some(fmi2SetString);
    let _: b::fmi2GetFMUstateTYPE = Some(fmi2GetFMUstate);
    let _: b::fmi2SetFMUstateTYPE = Some(fmi2SetFMUstate);
    let _: b::fmi2FreeFMUstateTYPE = Some(fmi2FreeFMUstate);
    let _: b::fmi2SerializedFMUstateSizeTYPE = Some(fmi2SerializedFMUstateSize);
    let _: b::fmi2SerializeFMUstateTYPE = Some(fmi2SerializeFMUstate);
    let _: b::fmi2DeSerializeFMUstateTYPE = Some(fmi2DeSerializeFMUstate);
    let _: b::fmi2GetDirectionalDerivativeTYPE = Some(fmi2GetDirectionalDerivative);
    let _: b::fmi2SetRealInputDerivativesTYPE = Some(fmi2SetRealInputDerivatives);
    let _: b::fmi2GetRealOutputDerivativesTYPE = Some(fmi2GetRealOutputDerivatives);
    let _: b::fmi2DoStepTYPE = Some(fmi2DoStep);
    let _: b::fmi2CancelStepTYPE = Some(fmi2CancelStep);
    let _: b::fmi2GetStatusTYPE = Some(fmi2GetStatus);
    let _: b::fmi2GetRealStatusTYPE = Some(fmi2GetRealStatus);
    let _: b::fmi2GetIntegerStatusTYPE = Some(fmi2GetIntegerStatus);
    let _: b::fmi2GetBooleanStatusTYPE = Some(fmi2GetBooleanStatus);
    let _: b::fmi2GetStringStatusTYPE = Some(fmi2GetStringStatus);
    // Model Exchange.
    let _: b::fmi2EnterEventModeTYPE = Some(fmi2EnterEventMode);
    // Its argument is our own fmi2EventInfo, whose layout the next test checks against the header's.
    let _: unsafe extern "C" fn(b::fmi2Component, *mut fmu::sys::fmi2EventInfo) -> b::fmi2Status =
        fmi2NewDiscreteStates;
    let _: b::fmi2EnterContinuousTimeModeTYPE = Some(fmi2EnterContinuousTimeMode);
    let _: b::fmi2CompletedIntegratorStepTYPE = Some(fmi2CompletedIntegratorStep);
    let _: b::fmi2SetTimeTYPE = Some(fmi2SetTime);
    let _: b::fmi2SetContinuousStatesTYPE = Some(fmi2SetContinuousStates);
    let _: b::fmi2GetDerivativesTYPE = Some(fmi2GetDerivatives);
    let _: b::fmi2GetEventIndicatorsTYPE = Some(fmi2GetEventIndicators);
    let _: b::fmi2GetContinuousStatesTYPE = Some(fmi2GetContinuousStates);
    let _: b::fmi2GetNominalsOfContinuousStatesTYPE = Some(fmi2GetNominalsOfContinuousStates);
}

#[test]
fn the_event_info_struct_matches_the_header() {
    use fmu::sys as s;
    assert_eq!(
        std::mem::size_of::<s::fmi2EventInfo>(),
        std::mem::size_of::<b::fmi2EventInfo>()
    );
    assert_eq!(
        std::mem::offset_of!(s::fmi2EventInfo, nextEventTime),
        std::mem::offset_of!(b::fmi2EventInfo, nextEventTime)
    );
    assert_eq!(
        std::mem::offset_of!(s::fmi2EventInfo, nextEventTimeDefined),
        std::mem::offset_of!(b::fmi2EventInfo, nextEventTimeDefined)
    );
    assert_eq!(s::fmi2ModelExchange, b::fmi2Type_fmi2ModelExchange);
}

#[test]
fn constants_and_the_callback_struct_match_the_headers() {
    use fmu::sys as s;
    assert_eq!(s::fmi2OK, b::fmi2Status_fmi2OK);
    assert_eq!(s::fmi2Discard, b::fmi2Status_fmi2Discard);
    assert_eq!(s::fmi2Error, b::fmi2Status_fmi2Error);
    assert_eq!(s::fmi2Fatal, b::fmi2Status_fmi2Fatal);
    assert_eq!(s::fmi2CoSimulation, b::fmi2Type_fmi2CoSimulation);
    assert_eq!(s::fmi2Terminated, b::fmi2StatusKind_fmi2Terminated);
    assert_eq!(
        s::fmi2LastSuccessfulTime,
        b::fmi2StatusKind_fmi2LastSuccessfulTime
    );
    assert_eq!(
        std::mem::size_of::<s::fmi2CallbackFunctions>(),
        std::mem::size_of::<b::fmi2CallbackFunctions>()
    );
    assert_eq!(
        std::mem::offset_of!(s::fmi2CallbackFunctions, componentEnvironment),
        std::mem::offset_of!(b::fmi2CallbackFunctions, componentEnvironment)
    );
    // The instantiate signature, with our callback struct in place of bindgen's (same layout, checked above).
    let _: unsafe extern "C" fn(
        s::fmi2String,
        s::fmi2Type,
        s::fmi2String,
        s::fmi2String,
        *const s::fmi2CallbackFunctions,
        s::fmi2Boolean,
        s::fmi2Boolean,
    ) -> s::fmi2Component = fmi2Instantiate;
}

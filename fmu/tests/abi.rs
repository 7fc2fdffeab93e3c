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

/// The FMI 3 exports against the bindings of fmi3Functions.h: all 75 functions of the standard,
/// each with the header's signature (a mismatch is a compile error here).
#[test]
fn fmi3_exported_functions_have_the_standard_signatures() {
    use fmi_sys::fmi3 as b3;
    use fmu::fmi3::export::*;
    use fmu::fmi3::unsupported::*;
    macro_rules! same {
        ($($f:ident),* $(,)?) => {
            $( paste_type!($f); )*
        };
    }
    macro_rules! paste_type {
        ($f:ident) => {{
            let _: concat_type!($f) = Some($f);
        }};
    }
    // `concat_idents!` is unstable: the TYPE names are spelled out by a second macro.
    macro_rules! concat_type {
        (fmi3GetVersion) => {
            b3::fmi3GetVersionTYPE
        };
        (fmi3SetDebugLogging) => {
            b3::fmi3SetDebugLoggingTYPE
        };
        (fmi3InstantiateModelExchange) => {
            b3::fmi3InstantiateModelExchangeTYPE
        };
        (fmi3InstantiateCoSimulation) => {
            b3::fmi3InstantiateCoSimulationTYPE
        };
        (fmi3InstantiateScheduledExecution) => {
            b3::fmi3InstantiateScheduledExecutionTYPE
        };
        (fmi3FreeInstance) => {
            b3::fmi3FreeInstanceTYPE
        };
        (fmi3EnterInitializationMode) => {
            b3::fmi3EnterInitializationModeTYPE
        };
        (fmi3ExitInitializationMode) => {
            b3::fmi3ExitInitializationModeTYPE
        };
        (fmi3EnterEventMode) => {
            b3::fmi3EnterEventModeTYPE
        };
        (fmi3Terminate) => {
            b3::fmi3TerminateTYPE
        };
        (fmi3Reset) => {
            b3::fmi3ResetTYPE
        };
        (fmi3GetFloat32) => {
            b3::fmi3GetFloat32TYPE
        };
        (fmi3GetFloat64) => {
            b3::fmi3GetFloat64TYPE
        };
        (fmi3GetInt8) => {
            b3::fmi3GetInt8TYPE
        };
        (fmi3GetUInt8) => {
            b3::fmi3GetUInt8TYPE
        };
        (fmi3GetInt16) => {
            b3::fmi3GetInt16TYPE
        };
        (fmi3GetUInt16) => {
            b3::fmi3GetUInt16TYPE
        };
        (fmi3GetInt32) => {
            b3::fmi3GetInt32TYPE
        };
        (fmi3GetUInt32) => {
            b3::fmi3GetUInt32TYPE
        };
        (fmi3GetInt64) => {
            b3::fmi3GetInt64TYPE
        };
        (fmi3GetUInt64) => {
            b3::fmi3GetUInt64TYPE
        };
        (fmi3GetBoolean) => {
            b3::fmi3GetBooleanTYPE
        };
        (fmi3GetString) => {
            b3::fmi3GetStringTYPE
        };
        (fmi3GetBinary) => {
            b3::fmi3GetBinaryTYPE
        };
        (fmi3GetClock) => {
            b3::fmi3GetClockTYPE
        };
        (fmi3SetFloat32) => {
            b3::fmi3SetFloat32TYPE
        };
        (fmi3SetFloat64) => {
            b3::fmi3SetFloat64TYPE
        };
        (fmi3SetInt8) => {
            b3::fmi3SetInt8TYPE
        };
        (fmi3SetUInt8) => {
            b3::fmi3SetUInt8TYPE
        };
        (fmi3SetInt16) => {
            b3::fmi3SetInt16TYPE
        };
        (fmi3SetUInt16) => {
            b3::fmi3SetUInt16TYPE
        };
        (fmi3SetInt32) => {
            b3::fmi3SetInt32TYPE
        };
        (fmi3SetUInt32) => {
            b3::fmi3SetUInt32TYPE
        };
        (fmi3SetInt64) => {
            b3::fmi3SetInt64TYPE
        };
        (fmi3SetUInt64) => {
            b3::fmi3SetUInt64TYPE
        };
        (fmi3SetBoolean) => {
            b3::fmi3SetBooleanTYPE
        };
        (fmi3SetString) => {
            b3::fmi3SetStringTYPE
        };
        (fmi3SetBinary) => {
            b3::fmi3SetBinaryTYPE
        };
        (fmi3SetClock) => {
            b3::fmi3SetClockTYPE
        };
        (fmi3GetNumberOfVariableDependencies) => {
            b3::fmi3GetNumberOfVariableDependenciesTYPE
        };
        (fmi3GetVariableDependencies) => {
            b3::fmi3GetVariableDependenciesTYPE
        };
        (fmi3GetFMUState) => {
            b3::fmi3GetFMUStateTYPE
        };
        (fmi3SetFMUState) => {
            b3::fmi3SetFMUStateTYPE
        };
        (fmi3FreeFMUState) => {
            b3::fmi3FreeFMUStateTYPE
        };
        (fmi3SerializedFMUStateSize) => {
            b3::fmi3SerializedFMUStateSizeTYPE
        };
        (fmi3SerializeFMUState) => {
            b3::fmi3SerializeFMUStateTYPE
        };
        (fmi3DeserializeFMUState) => {
            b3::fmi3DeserializeFMUStateTYPE
        };
        (fmi3GetDirectionalDerivative) => {
            b3::fmi3GetDirectionalDerivativeTYPE
        };
        (fmi3GetAdjointDerivative) => {
            b3::fmi3GetAdjointDerivativeTYPE
        };
        (fmi3EnterConfigurationMode) => {
            b3::fmi3EnterConfigurationModeTYPE
        };
        (fmi3ExitConfigurationMode) => {
            b3::fmi3ExitConfigurationModeTYPE
        };
        (fmi3GetIntervalDecimal) => {
            b3::fmi3GetIntervalDecimalTYPE
        };
        (fmi3GetIntervalFraction) => {
            b3::fmi3GetIntervalFractionTYPE
        };
        (fmi3GetShiftDecimal) => {
            b3::fmi3GetShiftDecimalTYPE
        };
        (fmi3GetShiftFraction) => {
            b3::fmi3GetShiftFractionTYPE
        };
        (fmi3SetIntervalDecimal) => {
            b3::fmi3SetIntervalDecimalTYPE
        };
        (fmi3SetIntervalFraction) => {
            b3::fmi3SetIntervalFractionTYPE
        };
        (fmi3SetShiftDecimal) => {
            b3::fmi3SetShiftDecimalTYPE
        };
        (fmi3SetShiftFraction) => {
            b3::fmi3SetShiftFractionTYPE
        };
        (fmi3EvaluateDiscreteStates) => {
            b3::fmi3EvaluateDiscreteStatesTYPE
        };
        (fmi3UpdateDiscreteStates) => {
            b3::fmi3UpdateDiscreteStatesTYPE
        };
        (fmi3EnterContinuousTimeMode) => {
            b3::fmi3EnterContinuousTimeModeTYPE
        };
        (fmi3CompletedIntegratorStep) => {
            b3::fmi3CompletedIntegratorStepTYPE
        };
        (fmi3SetTime) => {
            b3::fmi3SetTimeTYPE
        };
        (fmi3SetContinuousStates) => {
            b3::fmi3SetContinuousStatesTYPE
        };
        (fmi3GetContinuousStateDerivatives) => {
            b3::fmi3GetContinuousStateDerivativesTYPE
        };
        (fmi3GetEventIndicators) => {
            b3::fmi3GetEventIndicatorsTYPE
        };
        (fmi3GetContinuousStates) => {
            b3::fmi3GetContinuousStatesTYPE
        };
        (fmi3GetNominalsOfContinuousStates) => {
            b3::fmi3GetNominalsOfContinuousStatesTYPE
        };
        (fmi3GetNumberOfEventIndicators) => {
            b3::fmi3GetNumberOfEventIndicatorsTYPE
        };
        (fmi3GetNumberOfContinuousStates) => {
            b3::fmi3GetNumberOfContinuousStatesTYPE
        };
        (fmi3EnterStepMode) => {
            b3::fmi3EnterStepModeTYPE
        };
        (fmi3GetOutputDerivatives) => {
            b3::fmi3GetOutputDerivativesTYPE
        };
        (fmi3DoStep) => {
            b3::fmi3DoStepTYPE
        };
        (fmi3ActivateModelPartition) => {
            b3::fmi3ActivateModelPartitionTYPE
        };
    }
    same!(
        fmi3GetVersion,
        fmi3SetDebugLogging,
        fmi3InstantiateModelExchange,
        fmi3InstantiateCoSimulation,
        fmi3InstantiateScheduledExecution,
        fmi3FreeInstance,
        fmi3EnterInitializationMode,
        fmi3ExitInitializationMode,
        fmi3EnterEventMode,
        fmi3Terminate,
        fmi3Reset,
        fmi3GetFloat32,
        fmi3GetFloat64,
        fmi3GetInt8,
        fmi3GetUInt8,
        fmi3GetInt16,
        fmi3GetUInt16,
        fmi3GetInt32,
        fmi3GetUInt32,
        fmi3GetInt64,
        fmi3GetUInt64,
        fmi3GetBoolean,
        fmi3GetString,
        fmi3GetBinary,
        fmi3GetClock,
        fmi3SetFloat32,
        fmi3SetFloat64,
        fmi3SetInt8,
        fmi3SetUInt8,
        fmi3SetInt16,
        fmi3SetUInt16,
        fmi3SetInt32,
        fmi3SetUInt32,
        fmi3SetInt64,
        fmi3SetUInt64,
        fmi3SetBoolean,
        fmi3SetString,
        fmi3SetBinary,
        fmi3SetClock,
        fmi3GetNumberOfVariableDependencies,
        fmi3GetVariableDependencies,
        fmi3GetFMUState,
        fmi3SetFMUState,
        fmi3FreeFMUState,
        fmi3SerializedFMUStateSize,
        fmi3SerializeFMUState,
        fmi3DeserializeFMUState,
        fmi3GetDirectionalDerivative,
        fmi3GetAdjointDerivative,
        fmi3EnterConfigurationMode,
        fmi3ExitConfigurationMode,
        fmi3GetIntervalDecimal,
        fmi3GetIntervalFraction,
        fmi3GetShiftDecimal,
        fmi3GetShiftFraction,
        fmi3SetIntervalDecimal,
        fmi3SetIntervalFraction,
        fmi3SetShiftDecimal,
        fmi3SetShiftFraction,
        fmi3EvaluateDiscreteStates,
        fmi3UpdateDiscreteStates,
        fmi3EnterContinuousTimeMode,
        fmi3CompletedIntegratorStep,
        fmi3SetTime,
        fmi3SetContinuousStates,
        fmi3GetContinuousStateDerivatives,
        fmi3GetEventIndicators,
        fmi3GetContinuousStates,
        fmi3GetNominalsOfContinuousStates,
        fmi3GetNumberOfEventIndicators,
        fmi3GetNumberOfContinuousStates,
        fmi3EnterStepMode,
        fmi3GetOutputDerivatives,
        fmi3DoStep,
        fmi3ActivateModelPartition,
    );
    assert_eq!(fmu::fmi3::sys::fmi3Discard, b3::fmi3Status_fmi3Discard);
    assert_eq!(fmu::fmi3::sys::fmi3Error, b3::fmi3Status_fmi3Error);
}

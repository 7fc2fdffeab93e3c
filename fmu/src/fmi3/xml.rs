//! The FMI 3.0 modelDescription.xml, from the same variable table as the FMI 2 one: Float64,
//! Int32 and Boolean elements with the same value references, the independent variable `time`
//! after them ([`super::time_vr`]), the instantiation token = the FMI 2 GUID (the interface is the
//! same table), and a CoSimulation element only.

use std::fmt::Write as _;

use crate::model::Model;
use crate::vars::{Causality, Ty, variables};
use crate::xml::{MODEL_IDENTIFIER, escape, guid_of, value_text};

/// The archive's name beside `quadcopter.fmu`.
pub const ARCHIVE: &str = "quadcopter-fmi3.fmu";

/// modelDescription.xml of `quadcopter-fmi3.fmu`.
pub fn model_description() -> String {
    model_description_of(&Model::default())
}

/// modelDescription.xml of an FMI 3 FMU whose variables start from `defaults` (an airframe's).
pub fn model_description_of(defaults: &Model) -> String {
    let vars = variables();
    let units = crate::xml::units(&["s"]);
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="quadcopter" instantiationToken="{token}" description="6-DOF quadcopter of the PIDA paper (pida-cosim plant), FMI 3.0 Co-Simulation" author="pida-cosim" version="{version}" generationTool="pida-cosim fmu crate" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="true" canSerializeFMUState="true" canBeInstantiatedOnlyOncePerProcess="false" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" maxOutputDerivativeOrder="0" providesIntermediateUpdate="true" mightReturnEarlyFromDoStep="true" canReturnEarlyAfterIntermediateUpdate="true" hasEventMode="false" providesEvaluateDiscreteStates="false"/>
  <UnitDefinitions>
"#,
        token = guid_of(defaults),
        version = env!("CARGO_PKG_VERSION"),
    );
    s.push_str(&crate::xml::units_categories_experiment(&units));
    for (vr, v) in vars.iter().enumerate() {
        let (element, causality, variability, initial) = match (v.causality, v.ty) {
            (_, Ty::Real) if v.causality == Causality::Parameter => {
                ("Float64", "parameter", "fixed", Some("exact"))
            }
            (_, Ty::Integer) if v.causality == Causality::Parameter => {
                ("Int32", "parameter", "fixed", Some("exact"))
            }
            (_, Ty::Boolean) if v.causality == Causality::Parameter => {
                ("Boolean", "parameter", "fixed", Some("exact"))
            }
            (Causality::Input, Ty::Real) => ("Float64", "input", "continuous", None),
            (Causality::Input, Ty::Integer) => ("Int32", "input", "discrete", None),
            (Causality::Input, Ty::Boolean) => ("Boolean", "input", "discrete", None),
            (Causality::Output, Ty::Real) if !v.sampled => {
                ("Float64", "output", "continuous", Some("calculated"))
            }
            (Causality::Output, Ty::Real) => ("Float64", "output", "discrete", Some("calculated")),
            (Causality::Output, Ty::Integer) => ("Int32", "output", "discrete", Some("calculated")),
            (Causality::Output, Ty::Boolean) => ("Boolean", "output", "discrete", Some("calculated")),
            (_, Ty::Real) => ("Float64", "local", "continuous", Some("calculated")),
            (_, Ty::Integer) => ("Int32", "local", "discrete", Some("calculated")),
            (_, Ty::Boolean) => ("Boolean", "local", "discrete", Some("calculated")),
        };
        let _ = write!(
            s,
            "    <{element} name=\"{}\" valueReference=\"{vr}\" description=\"{}\" causality=\"{causality}\" variability=\"{variability}\"",
            escape(v.name),
            escape(v.description)
        );
        if let Some(i) = initial {
            let _ = write!(s, " initial=\"{i}\"");
        }
        if v.ty == Ty::Real && !v.unit.is_empty() {
            let _ = write!(s, " unit=\"{}\"", escape(v.unit));
        }
        if super::intermediate::readable(vr as u32) {
            s.push_str(" intermediateUpdate=\"true\"");
        }
        if let Some(start) = v.start_in(defaults) {
            let _ = write!(s, " start=\"{}\"", value_text(start));
        }
        s.push_str("/>\n");
    }
    let _ = writeln!(
        s,
        "    <Float64 name=\"time\" valueReference=\"{}\" description=\"Simulation time\" causality=\"independent\" variability=\"continuous\" unit=\"s\"/>",
        super::time_vr()
    );
    s.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    let outputs: Vec<usize> = vars
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(i, _)| i)
        .collect();
    for vr in &outputs {
        let _ = writeln!(s, "    <Output valueReference=\"{vr}\"/>");
    }
    for vr in &outputs {
        let _ = writeln!(s, "    <InitialUnknown valueReference=\"{vr}\"/>");
    }
    s.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    s
}

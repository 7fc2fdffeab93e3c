//! modelDescription.xml, the documentation page and the GUID, all generated from the variable table.
//!
//! Written with `format!` and one escape function rather than an XML crate: the document has a fixed
//! shape, and every text that goes into it passes through [`escape`].

use std::fmt::Write as _;
use std::sync::OnceLock;

use sha2::{Digest, Sha256};

use crate::model::{LOG_CATEGORIES, Model};
use crate::vars::{Causality, Ty, Value, Var, variables};

/// The modelIdentifier: the shared library's base name inside the .fmu.
pub const MODEL_IDENTIFIER: &str = "quadcopter";

pub(crate) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

pub(crate) fn value_text(v: Value) -> String {
    match v {
        // `{:?}` prints the shortest round-trip form, always with a decimal point or exponent.
        Value::Real(x) => format!("{x:?}"),
        Value::Integer(i) => i.to_string(),
        Value::Boolean(b) => b.to_string(),
    }
}

fn table_fingerprint(defaults: &Model) -> String {
    let mut s = String::from("pida-quadcopter/1\n");
    for (i, v) in variables().iter().enumerate() {
        let _ = writeln!(
            s,
            "{i} {} {:?} {:?} {} {:?}",
            v.name,
            v.ty,
            v.causality,
            v.unit,
            v.start_in(defaults)
        );
    }
    s
}

/// The GUID: a hash of the variable table (names, types, causalities, units, start values), so the
/// XML and the binary agree by construction and any change to the interface changes it.
pub fn guid() -> &'static str {
    static GUID: OnceLock<String> = OnceLock::new();
    GUID.get_or_init(|| guid_of(&Model::default()))
}

/// The GUID of an FMU whose variables start from `defaults` (an airframe's): its start values
/// are part of the interface.
pub fn guid_of(defaults: &Model) -> String {
    let d = Sha256::digest(table_fingerprint(defaults).as_bytes());
    let h: String = d.iter().take(16).map(|b| format!("{b:02x}")).collect();
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &h[0..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..32]
    )
}

fn scalar(v: &Var, vr: usize, defaults: &Model) -> String {
    let (causality, variability, initial) = match (v.causality, v.ty) {
        (Causality::Parameter, _) => ("parameter", "fixed", Some("exact")),
        (Causality::Input, Ty::Real) => ("input", "continuous", None),
        (Causality::Input, _) => ("input", "discrete", None),
        (Causality::Output, Ty::Real) if !v.sampled => ("output", "continuous", Some("calculated")),
        (Causality::Output, _) => ("output", "discrete", Some("calculated")),
        (Causality::Local, _) => ("local", "continuous", Some("calculated")),
    };
    let mut s = format!(
        "    <ScalarVariable name=\"{}\" valueReference=\"{vr}\" description=\"{}\" causality=\"{causality}\" variability=\"{variability}\"",
        escape(v.name),
        escape(v.description)
    );
    if let Some(i) = initial {
        let _ = write!(s, " initial=\"{i}\"");
    }
    s.push_str(">\n      <");
    s.push_str(match v.ty {
        Ty::Real => "Real",
        Ty::Integer => "Integer",
        Ty::Boolean => "Boolean",
    });
    if v.ty == Ty::Real && !v.unit.is_empty() {
        let _ = write!(s, " unit=\"{}\"", escape(v.unit));
    }
    if let Some(state) = v.derivative_of() {
        let _ = write!(s, " derivative=\"{}\"", state + 1);
    }
    if let Some(start) = v.start_in(defaults) {
        let _ = write!(s, " start=\"{}\"", value_text(start));
    }
    s.push_str("/>\n    </ScalarVariable>\n");
    s
}

/// Every unit of the table's Reals and of `extra`, sorted, once each.
pub(crate) fn units(extra: &[&'static str]) -> Vec<&'static str> {
    let mut units: Vec<&str> = variables()
        .iter()
        .filter(|v| v.ty == Ty::Real && !v.unit.is_empty())
        .map(|v| v.unit)
        .chain(extra.iter().copied())
        .collect();
    units.sort_unstable();
    units.dedup();
    units
}

/// The unit definitions' entries, the log categories, the default experiment and the opening of
/// ModelVariables: the same in both versions' descriptions (after the UnitDefinitions tag).
pub(crate) fn units_categories_experiment(units: &[&str]) -> String {
    let mut s = String::new();
    for u in units {
        let _ = writeln!(s, "    <Unit name=\"{}\"/>", escape(u));
    }
    s.push_str("  </UnitDefinitions>\n  <LogCategories>\n");
    for (n, d) in LOG_CATEGORIES {
        let _ = writeln!(s, "    <Category name=\"{n}\" description=\"{}\"/>", escape(d));
    }
    s.push_str("  </LogCategories>\n  <DefaultExperiment startTime=\"0.0\" stopTime=\"10.0\" stepSize=\"0.001\"/>\n  <ModelVariables>\n");
    s
}

/// modelDescription.xml.
pub fn model_description() -> String {
    model_description_of(&Model::default())
}

/// modelDescription.xml of an FMU whose variables start from `defaults` (an airframe's).
pub fn model_description_of(defaults: &Model) -> String {
    let vars = variables();
    let units = units(&[]);
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="quadcopter" guid="{guid}" description="6-DOF quadcopter of the PIDA paper (pida-cosim plant)" author="pida-cosim" version="{version}" generationTool="pida-cosim fmu crate" variableNamingConvention="structured" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="{MODEL_IDENTIFIER}" completedIntegratorStepNotNeeded="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="true"/>
  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
"#,
        guid = guid_of(defaults),
        version = env!("CARGO_PKG_VERSION"),
    );
    s.push_str(&units_categories_experiment(&units));
    for (i, v) in vars.iter().enumerate() {
        s.push_str(&scalar(v, i, defaults));
    }
    s.push_str("  </ModelVariables>\n");
    s.push_str(&model_structure());
    s.push_str("</fmiModelDescription>\n");
    s
}

/// `ModelStructure`: the outputs with their dependencies (a state output none: it is a known; the
/// altitude on z; an applied thrust on its input; the sampled outputs, left without the attribute,
/// on anything), the 12 derivatives with the structure of their Jacobians (the states, the rotor
/// inputs, and through the air's drag the wind inputs: `me::derivative_structure`), and the initial
/// unknowns (every output and derivative is calculated at initialisation from the parameters, so
/// they are listed without dependencies: on every parameter and input).
fn model_structure() -> String {
    let vars = variables();
    let index = |vr: u32| vr as usize + 1;
    let list = |d: &[usize]| d.iter().map(usize::to_string).collect::<Vec<_>>().join(" ");
    let states = crate::vars::states();
    let inputs = crate::me::input_refs();
    let mut s = String::from("  <ModelStructure>\n    <Outputs>\n");
    for (i, v) in vars.iter().enumerate() {
        if v.causality != Causality::Output {
            continue;
        }
        let deps: Option<Vec<usize>> = if states.contains(&(i as u32)) {
            Some(vec![])
        } else if v.name == "altitude" {
            Some(vec![index(states[2])])
        } else {
            (0..4)
                .find(|k| v.name == format!("applied.F{}", k + 1))
                .map(|k| vec![index(inputs[k])])
        };
        match deps {
            Some(d) => {
                let _ = writeln!(
                    s,
                    "      <Unknown index=\"{}\" dependencies=\"{}\"/>",
                    i + 1,
                    list(&d)
                );
            }
            None => {
                let _ = writeln!(s, "      <Unknown index=\"{}\"/>", i + 1);
            }
        }
    }
    s.push_str("    </Outputs>\n    <Derivatives>\n");
    let structure = crate::me::derivative_structure();
    let switch = crate::vars::vr("disturbance_enabled").map(index);
    for (i, der) in crate::vars::derivatives().iter().enumerate() {
        let wind = crate::me::wind_refs();
        let mut deps: Vec<usize> = (0..19)
            .filter(|j| structure[i][*j])
            .map(|j| match j {
                0..12 => index(states[j]),
                12..16 => index(inputs[j - 12]),
                _ => index(wind[j - 16]),
            })
            .collect();
        if i == plant::state::P {
            deps.extend(switch);
        }
        deps.sort_unstable();
        let _ = writeln!(
            s,
            "      <Unknown index=\"{}\" dependencies=\"{}\"/>",
            index(*der),
            list(&deps)
        );
    }
    s.push_str("    </Derivatives>\n    <InitialUnknowns>\n");
    for (i, v) in vars.iter().enumerate() {
        if matches!(v.causality, Causality::Output | Causality::Local) {
            let _ = writeln!(s, "      <Unknown index=\"{}\"/>", i + 1);
        }
    }
    s.push_str("    </InitialUnknowns>\n  </ModelStructure>\n");
    s
}

/// documentation/index.html: every variable with its unit, default and description.
pub fn documentation() -> String {
    documentation_of(&Model::default())
}

/// documentation/index.html of an FMU whose variables start from `defaults`.
pub fn documentation_of(defaults: &Model) -> String {
    let mut s = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>quadcopter.fmu</title></head><body>\n<h1>quadcopter.fmu</h1>\n<p>FMI 2.0 Co-Simulation and Model Exchange FMU of the 6-DOF quadcopter of the PIDA paper, exported by pida-cosim. GUID {}.</p><p>Model Exchange: the states are x … r with der(x) … der(r); the disturbance holds and the sensor samples (every param.sample_period) are time events; fmi2GetDirectionalDerivative gives the exact derivatives of der(…), the state outputs, altitude and applied.F* with respect to the states and F1 … F4.</p>\n<p>Inputs are the four rotor thrusts (N) and the disturbance switch; outputs are the true state, every sensor reading (held while a sensor drops out, with a validity flag) and the applied thrusts. Parameters are fixed once initialisation ends. Non-finite inputs are refused with fmi2Discard; a step that would leave the state non-finite or reach the Euler singularity returns fmi2Discard and the state of its start is kept.</p>\n<table border=\"1\"><tr><th>value reference</th><th>name</th><th>type</th><th>causality</th><th>unit</th><th>default</th><th>description</th></tr>\n",
        escape(&guid_of(defaults))
    );
    for (i, v) in variables().iter().enumerate() {
        let _ = writeln!(
            s,
            "<tr><td>{i}</td><td>{}</td><td>{:?}</td><td>{:?}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape(v.name),
            v.ty,
            v.causality,
            escape(v.unit),
            v.start_in(defaults).map(value_text).unwrap_or_default(),
            escape(v.description)
        );
    }
    s.push_str("</table></body></html>\n");
    s
}

//! modelDescription.xml and the GUID of a component FMU, generated from its variable table.
//!
//! Written with `format!` and one escape function rather than an XML crate, as the plant's is: the
//! document has a fixed shape, and every text that goes into it passes through [`escape`].

use std::fmt::Write as _;

use sha2::{Digest, Sha256};

use crate::config::{ComponentConfig, Role};
use crate::model::{Value, start_of};
use crate::vars::{Causality, Ty, units, variables};

/// Log categories declared in modelDescription.xml.
pub const LOG_CATEGORIES: [(&str, &str); 2] = [
    ("logStatusError", "Errors (always logged)"),
    ("logFmiCall", "Every step"),
];

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn value_text(v: Value) -> String {
    match v {
        // `{:?}` prints the shortest round-trip form, always with a decimal point or exponent.
        Value::Real(x) => format!("{x:?}"),
        Value::Integer(i) => i.to_string(),
        Value::Boolean(b) => b.to_string(),
    }
}

/// The GUID: a hash of the description (with the GUID left out) and of the component file, so the
/// XML, the resources and the binary agree by construction and any change to either changes it.
pub fn guid_of(config: &ComponentConfig) -> String {
    let mut h = Sha256::new();
    h.update(description(config, "").as_bytes());
    h.update(config.to_json().as_bytes());
    let d = h.finalize();
    let s: String = d.iter().take(16).map(|b| format!("{b:02x}")).collect();
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &s[0..8],
        &s[8..12],
        &s[12..16],
        &s[16..20],
        &s[20..32]
    )
}

/// modelDescription.xml of the FMU `config` describes.
pub fn model_description(config: &ComponentConfig) -> String {
    description(config, &guid_of(config))
}

fn description(config: &ComponentConfig, guid: &str) -> String {
    let gains = config.controller_gains().ok().flatten();
    let gain_values = gain_values(gains.as_ref());
    let vars = variables(config, gains.as_ref());
    let id = config.role.model_identifier();
    let what = what_of(config, gains.as_ref());
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(
        s,
        "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{id}\" guid=\"{guid}\" description=\"{}\" generationTool=\"pida-cosim {}\" variableNamingConvention=\"structured\" numberOfEventIndicators=\"0\">",
        escape(&what),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        s,
        "  <CoSimulation modelIdentifier=\"{id}\" canHandleVariableCommunicationStepSize=\"false\" canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\" canNotUseMemoryManagementFunctions=\"true\" providesDirectionalDerivative=\"false\"/>"
    );
    units_categories_experiment(&mut s, &units(&vars), config);
    let _ = writeln!(s, "  <ModelVariables>");
    for (vr, v) in vars.iter().enumerate() {
        let (causality, variability, initial) = attributes(v);
        let _ = write!(
            s,
            "    <ScalarVariable name=\"{}\" valueReference=\"{vr}\" description=\"{}\" causality=\"{causality}\" variability=\"{variability}\"",
            escape(&v.name),
            escape(&v.description)
        );
        if let Some(i) = initial {
            let _ = write!(s, " initial=\"{i}\"");
        }
        let ty = match v.ty {
            Ty::Real => "Real",
            Ty::Integer => "Integer",
            Ty::Boolean => "Boolean",
        };
        let _ = write!(s, ">\n      <{ty}");
        if !v.unit.is_empty() {
            let _ = write!(s, " unit=\"{}\"", escape(v.unit));
        }
        let _ = writeln!(
            s,
            " start=\"{}\"/>\n    </ScalarVariable>",
            value_text(start_of(config, &gain_values, v))
        );
    }
    let _ = writeln!(s, "  </ModelVariables>");
    let _ = writeln!(s, "  <ModelStructure>");
    let _ = writeln!(s, "    <Outputs>");
    for (i, v) in vars.iter().enumerate() {
        if v.causality == Causality::Output {
            // A step's answer is held until the next: no output depends on an input of its own
            // communication point.
            let _ = writeln!(s, "      <Unknown index=\"{}\" dependencies=\"\"/>", i + 1);
        }
    }
    let _ = writeln!(s, "    </Outputs>");
    let _ = writeln!(s, "  </ModelStructure>");
    let _ = writeln!(s, "</fmiModelDescription>");
    s
}

/// The gains' values in the table's order (none for a component without gains).
fn gain_values(gains: Option<&controller::ControllerGains>) -> Vec<f64> {
    gains
        .map(|g| g.named_values().into_iter().map(|(_, v)| v).collect())
        .unwrap_or_default()
}

/// A variable's causality, variability and initial attributes (the same in FMI 2 and 3).
fn attributes(v: &crate::vars::Var) -> (&'static str, &'static str, Option<&'static str>) {
    match (v.causality, v.ty) {
        (Causality::Parameter, _) => ("parameter", "fixed", Some("exact")),
        (Causality::Input, Ty::Real) => ("input", "continuous", None),
        (Causality::Input, _) => ("input", "discrete", None),
        // Held between steps: discrete, and known before the first (the start values).
        (Causality::Output, _) => ("output", "discrete", Some("exact")),
    }
}

/// UnitDefinitions, LogCategories and DefaultExperiment, whose form both versions share.
fn units_categories_experiment(s: &mut String, unit_names: &[&str], config: &ComponentConfig) {
    let _ = writeln!(s, "  <UnitDefinitions>");
    for u in unit_names {
        let _ = writeln!(s, "    <Unit name=\"{}\"/>", escape(u));
    }
    let _ = writeln!(s, "  </UnitDefinitions>");
    let _ = writeln!(s, "  <LogCategories>");
    for (n, d) in LOG_CATEGORIES {
        let _ = writeln!(s, "    <Category name=\"{n}\" description=\"{}\"/>", escape(d));
    }
    let _ = writeln!(s, "  </LogCategories>");
    let period = config.scenario.period;
    let _ = writeln!(
        s,
        "  <DefaultExperiment startTime=\"0.0\" stopTime=\"{:?}\" stepSize=\"{period:?}\"/>",
        config.scenario.steps() as f64 * period
    );
}

/// The description attribute: what the component is and what it was built for.
fn what_of(config: &ComponentConfig, gains: Option<&controller::ControllerGains>) -> String {
    match (config.role, gains) {
        (Role::Controller, Some(g)) => format!(
            "The {} controller of pida-cosim (beside the {} estimator), built for scenario {}: r_k and x̂_k in, the rotor thrusts u_k out",
            g.kind().name(),
            config.estimator.name(),
            config.scenario.name
        ),
        (Role::Reference, _) => format!(
            "The reference r(t) of scenario {} of pida-cosim (the inputs ref.* of a controller FMU)",
            config.scenario.name
        ),
        _ => format!(
            "The {} estimator of pida-cosim, built for scenario {}: y_k and the applied thrust in, x̂_k, σ_k, the parameter estimates and the health flag out",
            config.estimator.name(),
            config.scenario.name
        ),
    }
}

/// The archive name of a component's FMI 3 twin beside its FMI 2 archive `name` (`x.fmu` →
/// `x-fmi3.fmu`, as the plant's `quadcopter-fmi3.fmu`).
pub fn fmi3_archive(name: &str) -> String {
    match name.strip_suffix(".fmu") {
        Some(stem) => format!("{stem}-fmi3.fmu"),
        None => format!("{name}-fmi3"),
    }
}

/// modelDescription.xml of the FMI 3.0 Co-Simulation twin of the FMU `config` describes: the same
/// variables with the same value references (FMI 3's type elements instead of ScalarVariable),
/// the independent variable `time` after them, the instantiation token = the FMI 2 GUID (the
/// interface and the resources are the same), the same empty output dependencies.
pub fn model_description3(config: &ComponentConfig) -> String {
    let gains = config.controller_gains().ok().flatten();
    let gain_values = gain_values(gains.as_ref());
    let vars = variables(config, gains.as_ref());
    let id = config.role.model_identifier();
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(
        s,
        "<fmiModelDescription fmiVersion=\"3.0\" modelName=\"{id}\" instantiationToken=\"{}\" description=\"{}\" generationTool=\"pida-cosim {}\" variableNamingConvention=\"structured\">",
        guid_of(config),
        escape(&what_of(config, gains.as_ref())),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        s,
        "  <CoSimulation modelIdentifier=\"{id}\" canHandleVariableCommunicationStepSize=\"false\" fixedInternalStepSize=\"{:?}\" canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" providesDirectionalDerivatives=\"false\" providesAdjointDerivatives=\"false\" providesPerElementDependencies=\"false\" maxOutputDerivativeOrder=\"0\" providesIntermediateUpdate=\"false\" mightReturnEarlyFromDoStep=\"false\" canReturnEarlyAfterIntermediateUpdate=\"false\" hasEventMode=\"false\" providesEvaluateDiscreteStates=\"false\"/>",
        config.scenario.period
    );
    let mut unit_names = units(&vars);
    if !unit_names.contains(&"s") {
        unit_names.push("s");
    }
    units_categories_experiment(&mut s, &unit_names, config);
    let _ = writeln!(s, "  <ModelVariables>");
    for (vr, v) in vars.iter().enumerate() {
        let (causality, variability, initial) = attributes(v);
        let element = match v.ty {
            Ty::Real => "Float64",
            Ty::Integer => "Int32",
            Ty::Boolean => "Boolean",
        };
        let _ = write!(
            s,
            "    <{element} name=\"{}\" valueReference=\"{vr}\" description=\"{}\" causality=\"{causality}\" variability=\"{variability}\"",
            escape(&v.name),
            escape(&v.description)
        );
        if let Some(i) = initial {
            let _ = write!(s, " initial=\"{i}\"");
        }
        if !v.unit.is_empty() {
            let _ = write!(s, " unit=\"{}\"", escape(v.unit));
        }
        let _ = writeln!(
            s,
            " start=\"{}\"/>",
            value_text(start_of(config, &gain_values, v))
        );
    }
    let _ = writeln!(
        s,
        "    <Float64 name=\"time\" valueReference=\"{}\" description=\"Simulation time\" causality=\"independent\" variability=\"continuous\" unit=\"s\"/>",
        vars.len()
    );
    let _ = writeln!(s, "  </ModelVariables>");
    let _ = writeln!(s, "  <ModelStructure>");
    for (vr, v) in vars.iter().enumerate() {
        if v.causality == Causality::Output {
            // As in FMI 2: a step's answer is held until the next, no same-point dependency.
            let _ = writeln!(s, "    <Output valueReference=\"{vr}\" dependencies=\"\"/>");
        }
    }
    let _ = writeln!(s, "  </ModelStructure>");
    let _ = writeln!(s, "</fmiModelDescription>");
    s
}

/// A short documentation page: what the FMU is and its variables.
pub fn documentation(config: &ComponentConfig) -> String {
    let gains = config.controller_gains().ok().flatten();
    let vars = variables(config, gains.as_ref());
    let mut s = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{id}</title></head><body>\n<h1>{id}</h1>\n<p>Built for scenario {} (period {} s), estimator {}. Inputs set at t_k are taken by the step from t_k (fmi2DoStep / fmi3DoStep(t_k, h)), whose answer is held on the outputs until the next step.</p>\n<table><tr><th>name</th><th>causality</th><th>type</th><th>unit</th><th>description</th></tr>\n",
        escape(&config.scenario.name),
        config.scenario.period,
        config.estimator.name(),
        id = config.role.model_identifier()
    );
    for v in &vars {
        let _ = writeln!(
            s,
            "<tr><td>{}</td><td>{:?}</td><td>{:?}</td><td>{}</td><td>{}</td></tr>",
            escape(&v.name),
            v.causality,
            v.ty,
            escape(v.unit),
            escape(&v.description)
        );
    }
    s.push_str("</table></body></html>\n");
    s
}

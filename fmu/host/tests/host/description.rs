//! What the FMU declares and exports: the model description from the table, the exported symbols,
//! the log messages.

use super::*;

#[test]
fn the_model_description_is_generated_from_the_table() {
    let md = fmu::xml::model_description();
    let vars = fmu::vars::variables();
    assert_eq!(md.matches("<ScalarVariable ").count(), vars.len());
    assert!(md.contains(fmu::xml::guid()));
    let outputs = vars
        .iter()
        .filter(|v| v.causality == fmu::vars::Causality::Output)
        .count();
    let structure = &md[md.find("<ModelStructure>").unwrap()..];
    // Outputs and InitialUnknowns list every output, Derivatives and InitialUnknowns the 12 der(…).
    assert_eq!(
        structure.matches("<Unknown ").count(),
        2 * outputs + 2 * 12,
        "Outputs, Derivatives, InitialUnknowns"
    );
    // Every plant parameter is a parameter of the FMU.
    for p in [
        "param.mass",
        "param.max_thrust",
        "param.noise_attitude",
        "param.max_internal_step",
        "param.seed",
        "param.gyroscopic",
    ] {
        assert!(fmu().vr(p).is_ok(), "{p}");
    }
}

#[test]
fn only_fmi_functions_are_exported() {
    let lib = fmu_host::package::built_library().unwrap();
    let out = std::process::Command::new("nm")
        .args(["-D", "--defined-only"])
        .arg(&lib)
        .output()
        .unwrap();
    assert!(out.status.success(), "nm failed");
    let text = String::from_utf8_lossy(&out.stdout);
    let symbols: Vec<&str> = text.lines().filter_map(|l| l.split_whitespace().nth(2)).collect();
    assert!(symbols.len() >= 33, "too few exports: {symbols:?}");
    let foreign: Vec<&&str> = symbols
        .iter()
        .filter(|s| !s.starts_with("fmi2") && !s.starts_with("fmi3"))
        .collect();
    assert!(
        foreign.is_empty(),
        "exported besides fmi2* and fmi3*: {foreign:?}"
    );
    // FMI 2: the 25 common, 9 CS and 10 ME functions; FMI 3: all 75 of the standard (each checked
    // against the header's signature in fmu/tests/abi.rs).
    let count = |p: &str| symbols.iter().filter(|s| s.starts_with(p)).count();
    assert_eq!((count("fmi2"), count("fmi3")), (44, 75), "{symbols:?}");
}

#[test]
fn log_messages_reach_the_host_verbatim_through_printf() {
    let mut inst = fmu().instantiate("percent").unwrap();
    let f = fmu().fns().unwrap();
    // An unknown category name with printf directives in it: the FMU must escape them.
    let cat = c"100%s%d%n";
    let cats = [cat.as_ptr()];
    let s = unsafe { (f.fmi2SetDebugLogging)(inst.component(), fmi2True, 1, cats.as_ptr()) };
    assert_eq!(s, fmi2Error);
    let lines = inst.log_lines();
    assert!(lines.iter().any(|l| l.contains("`100%s%d%n`")), "{lines:?}");
    // Declared categories are accepted, and logFmiCall then reports calls.
    let cats = [c"logFmiCall".as_ptr()];
    assert_eq!(
        unsafe { (f.fmi2SetDebugLogging)(inst.component(), fmi2True, 1, cats.as_ptr()) },
        fmi2OK
    );
    inst.initialize(0.0, None, |_| Ok(())).unwrap();
    assert!(
        inst.log_lines()
            .iter()
            .any(|l| l.contains("fmi2ExitInitializationMode"))
    );
}

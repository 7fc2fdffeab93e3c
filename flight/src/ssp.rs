//! The closed loop as a system for other masters (`pida ssp`): an SSP 1.0 package (the
//! `SystemStructure.ssd`, the four FMUs under `resources/`: the plant, the estimator, the
//! controller and the scenario's reference) and, beside it, the same system as libcosim's
//! `OspSystemStructure.xml`, unpacked into a folder and zipped as `<scenario>.ssp`.
//!
//! What the plant is set to (its seed, the scenario's plant parameters, wind and initial state) is
//! what our coordinator sets ([`bridge::start_values`]), written as the SSD's parameter bindings and
//! the OSP file's initial values; the estimator's seed likewise. A master that applies them runs the
//! same flight as `pida fly --schedule jacobi --transport in-process` (every such master is Jacobi:
//! docs/fmi-components.md).
//!
//! Written with `format!` and one escape function rather than an XML crate, as the model
//! descriptions are: the documents have a fixed shape.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use bridge::{Mapping, Setup};
use controller::ControllerGains;
use fmu_component::vars::{MEAS, MEAS_VALID, REFERENCE, REFERENCE_VALID, state_short};
use fmu_component::{ComponentConfig, Role};
use fmu_host::Fmu;
use scenario::Scenario;
use sim::EstimatorKind;

use crate::{Context, Result};

/// What `pida ssp` wrote.
#[derive(Debug, Clone)]
pub struct SspFiles {
    /// The unpacked package's folder (the SSD, resources/).
    pub dir: PathBuf,
    /// `SystemStructure.ssd`.
    pub ssd: PathBuf,
    /// `OspSystemStructure.xml`.
    pub osp: PathBuf,
    /// The zipped package, `<scenario>.ssp`.
    pub archive: PathBuf,
}

/// A start value of the SSD / OSP file.
#[derive(Debug, Clone, Copy)]
enum Start {
    Real(f64),
    Integer(i32),
    Boolean(bool),
}

/// One connection: (from element, variable, to element, variable, SSP type).
type Wire = (&'static str, String, &'static str, String, &'static str);

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The loop's connections, every one output → input by the same name (the component FMUs take
/// the plant's names and each other's).
fn wires() -> Vec<Wire> {
    let mut w: Vec<Wire> = Vec::new();
    let mut same = |from: &'static str, to: &'static str, name: String, ty: &'static str| {
        w.push((from, name.clone(), to, name, ty));
    };
    for (n, _) in MEAS {
        same("plant", "estimator", n.to_owned(), "Real");
    }
    same("plant", "estimator", "meas.taken".into(), "Real");
    for i in 1..=4 {
        same("plant", "estimator", format!("applied.F{i}"), "Real");
    }
    for n in MEAS_VALID {
        same("plant", "estimator", n.to_owned(), "Boolean");
    }
    for i in 0..12 {
        same(
            "estimator",
            "controller",
            format!("xhat.{}", state_short(i)),
            "Real",
        );
    }
    same("estimator", "controller", "param.mass".into(), "Real");
    same("estimator", "controller", "param.roll_bias".into(), "Real");
    same("estimator", "controller", "param.valid".into(), "Boolean");
    for (n, _) in REFERENCE {
        same("reference", "controller", n.to_owned(), "Real");
    }
    for n in REFERENCE_VALID {
        same("reference", "controller", n.to_owned(), "Boolean");
    }
    for i in 1..=4 {
        same("controller", "plant", format!("F{i}"), "Real");
    }
    w
}

/// The plant's start values by name, as the coordinator sets them for `setup`.
fn plant_starts(plant: &Path, setup: &Setup) -> Result<Vec<(String, Start)>> {
    let fmu = Fmu::open(plant).context(format!("opening the plant FMU {}", plant.display()))?;
    let v = bridge::start_values(&fmu, &Mapping::default(), setup)?;
    let name = |vr: u32| -> Result<String> {
        fmu.variables
            .iter()
            .find(|x| x.vr == vr)
            .map(|x| x.name.clone())
            .context(format!("the plant FMU has no variable of value reference {vr}"))
    };
    let mut out = Vec::new();
    for (r, x) in v.seed.iter().chain(&v.integers) {
        out.push((name(*r)?, Start::Integer(*x)));
    }
    for (r, x) in &v.reals {
        out.push((name(*r)?, Start::Real(*x)));
    }
    for (r, x) in &v.booleans {
        out.push((name(*r)?, Start::Boolean(*x)));
    }
    Ok(out)
}

fn value_text(v: Start) -> (&'static str, String) {
    match v {
        // `{:?}`: the shortest form that reads back to the same f64.
        Start::Real(x) => ("Real", format!("{x:?}")),
        Start::Integer(i) => ("Integer", i.to_string()),
        Start::Boolean(b) => ("Boolean", b.to_string()),
    }
}

/// `SystemStructure.ssd`.
fn ssd(name: &str, period: f64, stop: f64, starts: &[(&str, Vec<(String, Start)>)]) -> String {
    let wires = wires();
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(
        s,
        "<ssd:SystemStructureDescription version=\"1.0\" name=\"{}\" generationTool=\"pida-cosim\" xmlns:ssd=\"http://ssp-standard.org/SSP1/SystemStructureDescription\" xmlns:ssc=\"http://ssp-standard.org/SSP1/SystemStructureCommon\" xmlns:ssv=\"http://ssp-standard.org/SSP1/SystemStructureParameterValues\" xmlns:osp=\"http://opensimulationplatform.com/SSP/OSPAnnotations\">",
        escape(name)
    );
    let _ = writeln!(
        s,
        "  <ssd:System name=\"loop\" description=\"plant, estimator, controller and reference of {}\">",
        escape(name)
    );
    let _ = writeln!(s, "    <ssd:Elements>");
    for element in ["plant", "estimator", "controller", "reference"] {
        let _ = writeln!(
            s,
            "      <ssd:Component name=\"{element}\" source=\"resources/{element}.fmu\" type=\"application/x-fmu-sharedlibrary\">"
        );
        let _ = writeln!(s, "        <ssd:Connectors>");
        let mut seen = std::collections::BTreeSet::new();
        for (from, fv, to, tv, ty) in &wires {
            for (e, v, kind) in [(from, fv, "output"), (to, tv, "input")] {
                if *e == element && seen.insert(v.clone()) {
                    let _ = writeln!(
                        s,
                        "          <ssd:Connector name=\"{}\" kind=\"{kind}\"><ssc:{ty}/></ssd:Connector>",
                        escape(v)
                    );
                }
            }
        }
        let _ = writeln!(s, "        </ssd:Connectors>");
        if let Some((_, values)) = starts.iter().find(|(e, _)| *e == element)
            && !values.is_empty()
        {
            let _ = writeln!(
                s,
                "        <ssd:ParameterBindings>\n          <ssd:ParameterBinding>\n            <ssd:ParameterValues>"
            );
            let _ = writeln!(
                s,
                "              <ssv:ParameterSet version=\"1.0\" name=\"{element}\">\n                <ssv:Parameters>"
            );
            for (n, v) in values {
                let (ty, text) = value_text(*v);
                let _ = writeln!(
                    s,
                    "                  <ssv:Parameter name=\"{}\"><ssv:{ty} value=\"{text}\"/></ssv:Parameter>",
                    escape(n)
                );
            }
            let _ = writeln!(
                s,
                "                </ssv:Parameters>\n              </ssv:ParameterSet>"
            );
            let _ = writeln!(
                s,
                "            </ssd:ParameterValues>\n          </ssd:ParameterBinding>\n        </ssd:ParameterBindings>"
            );
        }
        let _ = writeln!(s, "      </ssd:Component>");
    }
    let _ = writeln!(s, "    </ssd:Elements>");
    let _ = writeln!(s, "    <ssd:Connections>");
    for (from, fv, to, tv, _) in &wires {
        let _ = writeln!(
            s,
            "      <ssd:Connection startElement=\"{from}\" startConnector=\"{}\" endElement=\"{to}\" endConnector=\"{}\"/>",
            escape(fv),
            escape(tv)
        );
    }
    let _ = writeln!(s, "    </ssd:Connections>");
    let _ = writeln!(s, "  </ssd:System>");
    let _ = writeln!(
        s,
        "  <ssd:DefaultExperiment startTime=\"0.0\" stopTime=\"{stop:?}\">"
    );
    let _ = writeln!(
        s,
        "    <ssd:Annotations>\n      <ssc:Annotation type=\"com.opensimulationplatform\">\n        <osp:Algorithm>\n          <osp:FixedStepAlgorithm baseStepSize=\"{period:?}\"/>\n        </osp:Algorithm>\n      </ssc:Annotation>\n    </ssd:Annotations>"
    );
    let _ = writeln!(s, "  </ssd:DefaultExperiment>");
    let _ = writeln!(s, "</ssd:SystemStructureDescription>");
    s
}

/// `OspSystemStructure.xml`.
fn osp(period: f64, starts: &[(&str, Vec<(String, Start)>)]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\" encoding=\"utf-8\"?>");
    let _ = writeln!(
        s,
        "<OspSystemStructure xmlns=\"http://opensimulationplatform.com/MSMI/OSPSystemStructure\" version=\"0.1\">"
    );
    let _ = writeln!(
        s,
        "  <StartTime>0.0</StartTime>\n  <BaseStepSize>{period:?}</BaseStepSize>\n  <Algorithm>fixedStep</Algorithm>"
    );
    let _ = writeln!(s, "  <Simulators>");
    for element in ["plant", "estimator", "controller", "reference"] {
        let _ = writeln!(
            s,
            "    <Simulator name=\"{element}\" source=\"resources/{element}.fmu\" stepSize=\"{period:?}\">"
        );
        let _ = writeln!(s, "      <InitialValues>");
        if let Some((_, values)) = starts.iter().find(|(e, _)| *e == element) {
            for (n, v) in values {
                let (ty, text) = value_text(*v);
                let _ = writeln!(
                    s,
                    "        <InitialValue variable=\"{}\"><{ty} value=\"{text}\"/></InitialValue>",
                    escape(n)
                );
            }
        }
        let _ = writeln!(s, "      </InitialValues>\n    </Simulator>");
    }
    let _ = writeln!(s, "  </Simulators>\n  <Connections>");
    for (from, fv, to, tv, _) in wires() {
        let _ = writeln!(
            s,
            "    <VariableConnection>\n      <Variable simulator=\"{from}\" name=\"{}\"/>\n      <Variable simulator=\"{to}\" name=\"{}\"/>\n    </VariableConnection>",
            escape(&fv),
            escape(&tv)
        );
    }
    let _ = writeln!(s, "  </Connections>\n</OspSystemStructure>");
    s
}

/// Writes the loop of `scenario` (controller `gains` beside `estimator`, every draw from `seed`)
/// into `dir`: the SSP package unpacked, `OspSystemStructure.xml`, and `<scenario>.ssp`. `plant`
/// is the plant FMU (ours, packaged); the component FMUs are built from `library`.
pub fn write_ssp(
    dir: &Path,
    scenario: &Scenario,
    gains: &ControllerGains,
    estimator: EstimatorKind,
    seed: u64,
    plant: &Path,
    library: &Path,
) -> Result<SspFiles> {
    if !scenario.swap.is_empty() {
        crate::bail!(
            "scenario {} plans controller swaps, which a system of FMUs cannot make",
            scenario.name
        );
    }
    let resources = dir.join("resources");
    std::fs::create_dir_all(&resources).context(format!("creating {}", resources.display()))?;
    crate::written_atomically(&resources.join("plant.fmu"), |tmp| {
        std::fs::copy(plant, tmp).context(format!("copying {}", plant.display()))?;
        Ok(())
    })?;
    let config = |role, gains: Option<String>| ComponentConfig {
        format: fmu_component::config::FORMAT,
        role,
        scenario: scenario.clone(),
        gains,
        estimator,
    };
    for (element, c) in [
        ("estimator", config(Role::Estimator, None)),
        (
            "controller",
            config(Role::Controller, Some(gains.to_toml_string())),
        ),
        ("reference", config(Role::Reference, None)),
    ] {
        crate::fmu_component::write_component_fmu(library, &resources.join(format!("{element}.fmu")), &c)?;
    }
    let setup = Setup::new(scenario, gains, seed, estimator);
    let (low, high) = fmu::model::seed_to_halves(seed);
    let starts = vec![
        ("plant", plant_starts(plant, &setup)?),
        (
            "estimator",
            vec![
                ("param.seed".to_owned(), Start::Integer(low)),
                ("param.seed_high".to_owned(), Start::Integer(high)),
            ],
        ),
    ];
    let stop = scenario.steps() as f64 * scenario.period;
    let ssd_path = dir.join("SystemStructure.ssd");
    let ssd_text = ssd(&scenario.name, scenario.period, stop, &starts);
    crate::write_atomic(&ssd_path, ssd_text.as_bytes())?;
    let osp_path = dir.join("OspSystemStructure.xml");
    crate::write_atomic(&osp_path, osp(scenario.period, &starts).as_bytes())?;
    // The zipped package: the SSD at its root, the FMUs under resources/.
    let mut blobs = Vec::new();
    for element in ["plant", "estimator", "controller", "reference"] {
        let p = resources.join(format!("{element}.fmu"));
        blobs.push((
            format!("resources/{element}.fmu"),
            std::fs::read(&p).context(format!("reading {}", p.display()))?,
        ));
    }
    let mut entries: Vec<(String, &[u8])> = vec![("SystemStructure.ssd".into(), ssd_text.as_bytes())];
    entries.extend(blobs.iter().map(|(n, b)| (n.clone(), b.as_slice())));
    let archive = dir.join(format!("{}.ssp", scenario.name));
    fmu_host::package::write_archive(&archive, &entries)?;
    Ok(SspFiles {
        dir: dir.to_path_buf(),
        ssd: ssd_path,
        osp: osp_path,
        archive,
    })
}

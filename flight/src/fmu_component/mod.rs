//! Any FMI 2.0 or 3.0 Co-Simulation FMU as the loop's controller or estimator, and our own
//! components packaged as such FMUs.
//!
//! A hosted FMU fills a slot through the same component traits the line-up implements, so the
//! in-process loop, the zenoh peers (`pida fly`, `pida peer --fmu`) and the handover treat it as
//! any other component: its FMU state (fmi2GetFMUstate + fmi2SerializeFMUstate) is its snapshot.
//! Which variable carries which protocol signal is a [`ComponentMap`]: our own FMUs' names by
//! default (so they need none), another tool's from a mapping file (`--component-config`), checked
//! at load against the FMU's model description (every name exists, with the causality and the type
//! the signal needs).
//!
//! The step's timing (docs/fmi-components.md): the inputs of step k are set at t_k, fmi2DoStep(t_k,
//! h) computes the answer, read right after it and used in the same period (a sequential
//! schedule).
//!
//! A failed call (fmi2Error or fmi2Fatal), a non-finite output or a refused state is the
//! component's [`fault`](sim::ControllerComponent::fault): the run ends with that sentence, naming
//! the FMU and the call or the variable, and the results flown so far are kept.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use controller::Setpoint;
use fmu_host::{Fmu, HostVar, OwnedInstance};
use plant::{Measurement, State, StateVector};
use scenario::Scenario;
use serde::{Deserialize, Serialize};
use sim::{
    CommandRecord, ControllerComponent, ControllerSlot, Decision, EstimatorComponent, EstimatorKind,
    EstimatorSlot, Health, ParameterEstimate, RestoreError,
};

use crate::{Context, Result, bail};

/// The protocol's signals on a controller FMU's variables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerMap {
    /// u_k: the rotor thrust commands F1..F4 (Real outputs).
    pub thrust: [String; 4],
    /// r_k's roll, pitch, yaw references (Real inputs); empty: not given.
    pub ref_attitude: Vec<String>,
    /// r_k's altitude (Real input); none: not given.
    pub ref_altitude: Option<String>,
    /// The trajectory's north and east position (Real inputs); empty: not given.
    pub ref_position: Vec<String>,
    /// True when r_k carries a position (Boolean input); none: not given.
    pub ref_position_valid: Option<String>,
    /// The trajectory's north and east acceleration (Real inputs); empty: not given.
    pub ref_acceleration: Vec<String>,
    /// True when r_k carries an acceleration (Boolean input).
    pub ref_acceleration_valid: Option<String>,
    /// The trajectory's north, east and climb velocity (Real inputs); empty: not given.
    pub ref_velocity: Vec<String>,
    /// True when r_k carries a velocity (Boolean input).
    pub ref_velocity_valid: Option<String>,
    /// x̂_k: x, y, z, u, v, w, φ, θ, ψ, p, q, r (Real inputs); empty: not given.
    pub estimate: Vec<String>,
    /// The estimated mass and roll bias (Real inputs); empty: not given.
    pub parameters: Vec<String>,
    /// True when the parameters hold an estimate at this step (Boolean input).
    pub parameters_valid: Option<String>,
    /// The law's channel demands u_φ, u_θ, u_ψ, u_T (Real outputs), for the record; empty: none.
    pub command_wrench: Vec<String>,
    /// The attitude references the channels tracked (Real outputs), for the record; empty: none.
    pub command_attitude: Vec<String>,
    /// The mixer cut (Boolean output); none: never recorded as cut.
    pub command_saturated: Option<String>,
    /// The command record is present (Boolean output); none: present when `command_wrench` is named.
    pub command_valid: Option<String>,
    /// Parameters set before initialisation (name → value), e.g. gains.
    pub parameters_set: BTreeMap<String, ParamValue>,
}

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| (*s).to_owned()).collect()
}

fn state_names(prefix: &str) -> Vec<String> {
    (0..12)
        .map(|i| format!("{prefix}.{}", fmu_component::vars::state_short(i)))
        .collect()
}

impl Default for ControllerMap {
    fn default() -> Self {
        Self {
            thrust: ["F1", "F2", "F3", "F4"].map(str::to_owned),
            ref_attitude: names(&["ref.phi", "ref.theta", "ref.psi"]),
            ref_altitude: Some("ref.altitude".into()),
            ref_position: names(&["ref.north", "ref.east"]),
            ref_position_valid: Some("ref.position_valid".into()),
            ref_acceleration: names(&["ref.accel_north", "ref.accel_east"]),
            ref_acceleration_valid: Some("ref.acceleration_valid".into()),
            ref_velocity: names(&["ref.vel_north", "ref.vel_east", "ref.vel_up"]),
            ref_velocity_valid: Some("ref.velocity_valid".into()),
            estimate: state_names("xhat"),
            parameters: names(&["param.mass", "param.roll_bias"]),
            parameters_valid: Some("param.valid".into()),
            command_wrench: names(&["cmd.u_phi", "cmd.u_theta", "cmd.u_psi", "cmd.u_T"]),
            command_attitude: names(&["cmd.phi_ref", "cmd.theta_ref", "cmd.psi_ref"]),
            command_saturated: Some("cmd.saturated".into()),
            command_valid: Some("cmd.valid".into()),
            parameters_set: BTreeMap::new(),
        }
    }
}

/// The protocol's signals on an estimator FMU's variables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorMap {
    /// y_k: φ, θ, ψ, p, q, r, altitude, x, y, z (Real inputs; a group that did not deliver keeps
    /// its last values).
    pub measurement: [String; 10],
    /// The four groups' validity (Boolean inputs); empty: not given.
    pub valid: Vec<String>,
    /// y_k's stamp (Real input); none: not given.
    pub taken: Option<String>,
    /// The thrust applied over the last period (Real inputs); empty: not given.
    pub applied_thrust: Vec<String>,
    /// x̂_k (Real outputs).
    pub estimate: [String; 12],
    /// σ of x̂_k (Real outputs); empty: the FMU states none.
    pub sigma: Vec<String>,
    /// σ is stated at this step (Boolean output); none: whenever `sigma` is named.
    pub sigma_valid: Option<String>,
    /// The estimated mass and roll bias (Real outputs); empty: none.
    pub parameters: Vec<String>,
    /// The parameters are estimated (Boolean output); none: whenever `parameters` is named.
    pub parameters_valid: Option<String>,
    /// The estimator watches its innovations (Boolean output); none: whenever `diverged` is named.
    pub health_valid: Option<String>,
    /// The innovations left their band (Boolean output); none: no health reported.
    pub diverged: Option<String>,
    /// Integer parameter set to the run seed's low 32 bits; none: not set.
    pub seed: Option<String>,
    /// Integer parameter set to its high 32 bits.
    pub seed_high: Option<String>,
    /// Parameters set before initialisation (name → value).
    pub parameters_set: BTreeMap<String, ParamValue>,
}

impl Default for EstimatorMap {
    fn default() -> Self {
        let m = fmu_component::vars::MEAS.map(|(n, _)| n.to_owned());
        let estimate: [String; 12] =
            std::array::from_fn(|i| format!("xhat.{}", fmu_component::vars::state_short(i)));
        Self {
            measurement: m,
            valid: fmu_component::vars::MEAS_VALID
                .iter()
                .map(|s| (*s).to_owned())
                .collect(),
            taken: Some("meas.taken".into()),
            applied_thrust: names(&["applied.F1", "applied.F2", "applied.F3", "applied.F4"]),
            estimate,
            sigma: state_names("sigma"),
            sigma_valid: Some("sigma_valid".into()),
            parameters: names(&["param.mass", "param.roll_bias"]),
            parameters_valid: Some("param.valid".into()),
            health_valid: Some("health_valid".into()),
            diverged: Some("diverged".into()),
            seed: Some("param.seed".into()),
            seed_high: Some("param.seed_high".into()),
            parameters_set: BTreeMap::new(),
        }
    }
}

/// A parameter's value in a mapping file: a number or a Boolean; the FMU's declared type says what
/// it is set as (a whole number may set a Real or an Integer).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ParamValue {
    /// `true` / `false`.
    Boolean(bool),
    /// A whole number.
    Integer(i64),
    /// Any other number.
    Real(f64),
}

/// What is set on an FMU before initialisation, by value reference.
#[derive(Debug, Default)]
struct Starts {
    reals: Vec<(u32, f64)>,
    ints: Vec<(u32, i32)>,
    bools: Vec<(u32, bool)>,
}

/// A mapping file (`--component-config`): a `[controller]` and/or an `[estimator]` table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComponentMap {
    /// The controller FMU's variables.
    #[serde(default)]
    pub controller: ControllerMap,
    /// The estimator FMU's variables.
    #[serde(default)]
    pub estimator: EstimatorMap,
}

impl ComponentMap {
    /// Reads a mapping file; a missing file or an unknown key is an error naming it.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).context(format!("reading {}", path.display()))?;
        let map: Self = toml::from_str(&text).context(format!("mapping file {}", path.display()))?;
        Ok(map)
    }
}

/// Which FMUs fill the slots of a flight, and how their variables map.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ComponentFmus {
    /// The controller FMU, if one flies instead of our controller.
    pub controller: Option<PathBuf>,
    /// The estimator FMU, if one estimates instead of ours.
    pub estimator: Option<PathBuf>,
    /// The variable mapping (ours by default).
    pub map: ComponentMap,
    /// The longest a call of an FMU another tool made may take before the run ends naming it
    /// (None: called inline, unbounded, as ours always are).
    pub call_timeout: Option<std::time::Duration>,
}

impl ComponentFmus {
    /// Whether any slot is an FMU.
    pub fn any(&self) -> bool {
        self.controller.is_some() || self.estimator.is_some()
    }
}

/// A variable of `fmu` by its mapped name, checked for type and causality.
fn var<'a>(fmu: &'a Fmu, label: &str, name: &str, ty: &str, causality: &[&str]) -> Result<&'a HostVar> {
    let v = fmu
        .var(name)
        .map_err(|_| crate::Error::msg(format!("{label}: no variable `{name}` (check the mapping file)")))?;
    if v.ty != ty {
        bail!(
            "{label}: variable `{name}` is a {}, the mapping needs a {ty}",
            v.ty
        );
    }
    if !causality.contains(&v.causality.as_str()) {
        bail!(
            "{label}: variable `{name}` has causality {}, the mapping needs {}",
            v.causality,
            causality.join(" or ")
        );
    }
    Ok(v)
}

fn vrs(
    fmu: &Fmu,
    label: &str,
    names: &[String],
    ty: &str,
    causality: &[&str],
    n: &[usize],
    what: &str,
) -> Result<Vec<u32>> {
    if !n.contains(&names.len()) {
        bail!(
            "{label}: the mapping's `{what}` names {} variables; it needs {}",
            names.len(),
            n.iter().map(ToString::to_string).collect::<Vec<_>>().join(" or ")
        );
    }
    names
        .iter()
        .map(|s| var(fmu, label, s, ty, causality).map(|v| v.vr))
        .collect()
}

/// An optional signal's variable; none, or an empty name (how a mapping file says "this FMU has
/// no such variable" for a key whose default is ours), gives none.
fn opt_vr(
    fmu: &Fmu,
    label: &str,
    name: Option<&String>,
    ty: &str,
    causality: &[&str],
) -> Result<Option<u32>> {
    name.filter(|n| !n.is_empty())
        .map(|n| var(fmu, label, n, ty, causality).map(|v| v.vr))
        .transpose()
}

const INPUT: &[&str] = &["input"];
const OUTPUT: &[&str] = &["output"];
const PARAMETER: &[&str] = &["parameter"];

/// Opens, instantiates and initialises an FMU, setting what `set` says in initialisation mode.
fn open(
    path: &Path,
    label: &str,
    scenario: &Scenario,
    set: impl FnOnce(&Fmu) -> Result<Starts>,
) -> Result<OwnedInstance> {
    let fmu = Fmu::open(path).context(format!("opening {label}"))?;
    let starts = set(&fmu)?;
    let mut inst = OwnedInstance::new(fmu, label).context(format!("instantiating {label}"))?;
    let stop = scenario.steps() as f64 * scenario.period;
    inst.get_mut()
        .initialize(0.0, Some(stop), |i| {
            for (r, v) in &starts.reals {
                i.set_real(&[*r], &[*v])?;
            }
            for (r, v) in &starts.ints {
                i.set_integer(&[*r], &[*v])?;
            }
            for (r, v) in &starts.bools {
                i.set_boolean(&[*r], &[*v])?;
            }
            Ok(())
        })
        .context(format!("initialising {label}"))?;
    Ok(inst)
}

/// The mapping's `parameters_set`, each checked against the FMU's variable: a parameter, of a
/// type the value can set.
fn parameters_set(fmu: &Fmu, label: &str, set: &BTreeMap<String, ParamValue>) -> Result<Starts> {
    let mut s = Starts::default();
    for (n, v) in set {
        let x = fmu.var(n).map_err(|_| {
            crate::Error::msg(format!(
                "{label}: no variable `{n}` (check the mapping file's parameters_set)"
            ))
        })?;
        if x.causality != "parameter" {
            bail!(
                "{label}: variable `{n}` has causality {}, parameters_set sets parameters",
                x.causality
            );
        }
        match (x.ty.as_str(), *v) {
            ("Real", ParamValue::Real(f)) if f.is_finite() => s.reals.push((x.vr, f)),
            ("Real", ParamValue::Integer(i)) => s.reals.push((x.vr, i as f64)),
            ("Integer", ParamValue::Integer(i)) => match i32::try_from(i) {
                Ok(i) => s.ints.push((x.vr, i)),
                Err(_) => bail!("{label}: parameter `{n}` = {i} does not fit an FMI Integer"),
            },
            ("Boolean", ParamValue::Boolean(b)) => s.bools.push((x.vr, b)),
            (ty, v) => bail!(
                "{label}: parameter `{n}` is a {ty}; {v:?} cannot set it (a finite number for a Real, a whole number for an Integer, true or false for a Boolean)"
            ),
        }
    }
    Ok(s)
}

/// The FMU state as bytes (the component's snapshot), or why not.
/// fmi2DoStep over `period` from `t`, then the real outputs `real_out` into `out`: a discarded step
/// or an output that is not finite is the component's fault, named with the variable.
fn step_and_read(
    inst: &mut OwnedInstance,
    t: f64,
    period: f64,
    real_out: &[u32],
    out: &mut [f64],
    label: &str,
) -> std::result::Result<(), String> {
    let e = |e: fmu_host::HostError| format!("{label}: {e}");
    let i = inst.get_mut();
    if i.do_step(t, period).map_err(e)? == fmu::sys::fmi2Discard {
        return Err(format!("{label}: fmi2DoStep discarded the step at t = {t} s"));
    }
    i.get_real(real_out, out).map_err(e)?;
    if let Some(j) = out.iter().position(|v| !v.is_finite()) {
        let name = inst
            .fmu()
            .variables
            .iter()
            .find(|v| v.vr == real_out[j])
            .map(|v| v.name.clone());
        return Err(format!(
            "{label}: output `{}` = {} at t = {t} s is not finite",
            name.unwrap_or_default(),
            out[j]
        ));
    }
    Ok(())
}

fn snapshot_of(inst: &mut OwnedInstance) -> std::result::Result<Vec<u8>, fmu_host::HostError> {
    let i = inst.get_mut();
    let s = i.get_state()?;
    let bytes = i.serialize_state(&s);
    i.free_state(s)?;
    bytes
}

fn restore_into(inst: &mut OwnedInstance, bytes: &[u8]) -> std::result::Result<(), RestoreError> {
    let i = inst.get_mut();
    let s = i
        .deserialize_state(bytes)
        .map_err(|e| RestoreError::Mismatch(e.to_string()))?;
    let r = i.set_state(&s).map_err(|e| RestoreError::Mismatch(e.to_string()));
    let _ = i.free_state(s);
    r
}

mod controller_fmu;
mod estimator_fmu;
mod slot;

pub use controller_fmu::FmuController;
pub use estimator_fmu::FmuEstimator;
pub use slot::{AnyController, AnyEstimator};

/// The component FMUs' library built with this executable (`libcomponent_fmu.so`).
pub fn built_library() -> Option<PathBuf> {
    fmu_host::package::built_library_named("libcomponent_fmu.so")
}

/// Packages a component FMU described by `config` at `out`, from the library at `library`.
pub fn write_component_fmu(
    library: &Path,
    out: &Path,
    config: &fmu_component::ComponentConfig,
) -> Result<()> {
    write_component_fmu_as(library, out, config, fmu_host::package::FmiVersion::Two)
}

/// [`write_component_fmu`] for either FMI version: the FMI 3 twin has the same library (it exports
/// both APIs), resources and value references, its own model description and platform folder.
pub fn write_component_fmu_as(
    library: &Path,
    out: &Path,
    config: &fmu_component::ComponentConfig,
    version: fmu_host::package::FmiVersion,
) -> Result<()> {
    config.validate().map_err(crate::Error::msg)?;
    let so = std::fs::read(library).context(format!(
        "reading the component library {} (build it with `cargo build --release -p component-fmu`)",
        library.display()
    ))?;
    let (md, platform) = match version {
        fmu_host::package::FmiVersion::Two => (fmu_component::xml::model_description(config), "linux64"),
        fmu_host::package::FmiVersion::Three => {
            (fmu_component::xml::model_description3(config), "x86_64-linux")
        }
    };
    let doc = fmu_component::xml::documentation(config);
    let json = config.to_json();
    let id = config.role.model_identifier();
    let entries: Vec<(String, &[u8])> = vec![
        ("modelDescription.xml".into(), md.as_bytes()),
        (format!("binaries/{platform}/{id}.so"), &so),
        ("documentation/index.html".into(), doc.as_bytes()),
        (
            format!("resources/{}", fmu_component::config::FILE),
            json.as_bytes(),
        ),
    ];
    fmu_host::package::write_archive(out, &entries)?;
    Ok(())
}

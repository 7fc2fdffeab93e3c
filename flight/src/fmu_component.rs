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

/// A controller FMU in the controller's slot.
pub struct FmuController {
    /// In a cell: the trait's snapshot is `&self`, taking an FMU state is a call on the instance.
    inst: std::cell::RefCell<OwnedInstance>,
    label: String,
    period: f64,
    real_in: Vec<u32>,
    /// Where each Real input's value comes from: index into [`Self::gather`]'s layout.
    real_src: Vec<usize>,
    bool_in: Vec<u32>,
    bool_src: Vec<usize>,
    real_out: Vec<u32>,
    wrench: usize,
    attitude: usize,
    saturated: Option<u32>,
    valid: Option<u32>,
    pending: Option<ParameterEstimate>,
    values: Vec<f64>,
    out: Vec<f64>,
    fault: Option<String>,
}

impl FmuController {
    /// Whether this build's pida-cosim made the FMU (its generationTool says so): ours are called
    /// inline, another tool's on a thread of their own with a time-out ([`crate::fmu_watch`]).
    pub fn made_by_us(&self) -> bool {
        self.inst.borrow().fmu().generation_tool.starts_with("pida-cosim")
    }

    /// Opens the controller FMU at `path` for a run of `scenario`, its variables found by `map`.
    pub fn open(path: &Path, map: &ControllerMap, scenario: &Scenario) -> Result<Self> {
        let label = format!("controller FMU {}", path.display());
        let mut layout = None;
        let inst = open(path, &label, scenario, |fmu| {
            let l = &label;
            // The layout of `gather`: attitude 0..3, altitude 3, position 4..6, acceleration 6..8,
            // velocity 8..11, estimate 11..23, parameters 23..25.
            let mut real_in = Vec::new();
            let mut real_src = Vec::new();
            let groups: [(&[String], &[usize], usize, &str); 6] = [
                (&map.ref_attitude, &[0, 3], 0, "ref_attitude"),
                (&map.ref_position, &[0, 2], 4, "ref_position"),
                (&map.ref_acceleration, &[0, 2], 6, "ref_acceleration"),
                (&map.ref_velocity, &[0, 3], 8, "ref_velocity"),
                (&map.estimate, &[0, 12], 11, "estimate"),
                (&map.parameters, &[0, 2], 23, "parameters"),
            ];
            for (names, n, at, what) in groups {
                let v = vrs(fmu, l, names, "Real", INPUT, n, what)?;
                real_src.extend(at..at + v.len());
                real_in.extend(v);
            }
            if let Some(r) = opt_vr(fmu, l, map.ref_altitude.as_ref(), "Real", INPUT)? {
                real_in.push(r);
                real_src.push(3);
            }
            let mut bool_in = Vec::new();
            let mut bool_src = Vec::new();
            for (i, n) in [
                &map.ref_position_valid,
                &map.ref_acceleration_valid,
                &map.ref_velocity_valid,
                &map.parameters_valid,
            ]
            .into_iter()
            .enumerate()
            {
                if let Some(r) = opt_vr(fmu, l, n.as_ref(), "Boolean", INPUT)? {
                    bool_in.push(r);
                    bool_src.push(i);
                }
            }
            let thrust = vrs(fmu, l, &map.thrust, "Real", OUTPUT, &[4], "thrust")?;
            let wrench = vrs(
                fmu,
                l,
                &map.command_wrench,
                "Real",
                OUTPUT,
                &[0, 4],
                "command_wrench",
            )?;
            let attitude = vrs(
                fmu,
                l,
                &map.command_attitude,
                "Real",
                OUTPUT,
                &[0, 3],
                "command_attitude",
            )?;
            let saturated = opt_vr(fmu, l, map.command_saturated.as_ref(), "Boolean", OUTPUT)?;
            let valid = opt_vr(fmu, l, map.command_valid.as_ref(), "Boolean", OUTPUT)?;
            let mut real_out = thrust.clone();
            real_out.extend(&wrench);
            real_out.extend(&attitude);
            layout = Some((
                real_in,
                real_src,
                bool_in,
                bool_src,
                real_out,
                wrench.len(),
                attitude.len(),
                saturated,
                valid,
            ));
            parameters_set(fmu, l, &map.parameters_set)
        })?;
        let Some((real_in, real_src, bool_in, bool_src, real_out, wrench, attitude, saturated, valid)) =
            layout
        else {
            bail!("{label}: no layout");
        };
        let n = real_in.len();
        let m = real_out.len();
        Ok(Self {
            inst: std::cell::RefCell::new(inst),
            label,
            period: scenario.period,
            real_in,
            real_src,
            bool_in,
            bool_src,
            real_out,
            wrench,
            attitude,
            saturated,
            valid,
            pending: None,
            values: vec![0.0; n],
            out: vec![0.0; m],
            fault: None,
        })
    }

    fn step(&mut self, t: f64, sp: &Setpoint, x: &State) -> std::result::Result<Decision, String> {
        let p = self.pending.take();
        let mut all = [0.0; 25];
        all[0..3].copy_from_slice(&sp.attitude);
        all[3] = sp.altitude;
        all[4..6].copy_from_slice(&sp.position.unwrap_or_default());
        all[6..8].copy_from_slice(&sp.acceleration.unwrap_or_default());
        all[8..11].copy_from_slice(&sp.velocity.unwrap_or_default());
        all[11..23].copy_from_slice(x.x.as_slice());
        if let Some(p) = p {
            all[23] = p.mass;
            all[24] = p.roll_bias;
        }
        for (v, s) in self.values.iter_mut().zip(&self.real_src) {
            *v = all[*s];
        }
        let flags = [
            sp.position.is_some(),
            sp.acceleration.is_some(),
            sp.velocity.is_some(),
            p.is_some(),
        ];
        let bools: Vec<bool> = self.bool_src.iter().map(|i| flags[*i]).collect();
        let e = |e: fmu_host::HostError| format!("{}: {e}", self.label);
        let inst = self.inst.get_mut();
        let i = inst.get_mut();
        i.set_real(&self.real_in, &self.values).map_err(e)?;
        if !self.bool_in.is_empty() {
            i.set_boolean(&self.bool_in, &bools).map_err(e)?;
        }
        if i.do_step(t, self.period).map_err(e)? == fmu::sys::fmi2Discard {
            return Err(format!(
                "{}: fmi2DoStep discarded the step at t = {t} s",
                self.label
            ));
        }
        i.get_real(&self.real_out, &mut self.out).map_err(e)?;
        if let Some(j) = self.out.iter().position(|v| !v.is_finite()) {
            let name = inst
                .fmu()
                .variables
                .iter()
                .find(|v| v.vr == self.real_out[j])
                .map(|v| v.name.clone());
            return Err(format!(
                "{}: output `{}` = {} at t = {t} s is not finite",
                self.label,
                name.unwrap_or_default(),
                self.out[j]
            ));
        }
        let thrust = [self.out[0], self.out[1], self.out[2], self.out[3]];
        let flags = |vr: Option<u32>| -> std::result::Result<Option<bool>, String> {
            vr.map(|r| inst.get().get_booleans(&[r]).map(|[b]| b))
                .transpose()
                .map_err(|err| format!("{}: {err}", self.label))
        };
        let saturated = flags(self.saturated)?.unwrap_or(false);
        let present = flags(self.valid)?.unwrap_or(self.wrench == 4);
        let command = present.then(|| {
            let mut c = CommandRecord {
                wrench: [0.0; 4],
                attitude_ref: [0.0; 3],
                saturated,
            };
            if self.wrench == 4 {
                c.wrench.copy_from_slice(&self.out[4..8]);
            }
            if self.attitude == 3 {
                c.attitude_ref
                    .copy_from_slice(&self.out[4 + self.wrench..7 + self.wrench]);
            }
            c
        });
        Ok(Decision { thrust, command })
    }
}

impl ControllerComponent for FmuController {
    fn adapt(&mut self, p: &ParameterEstimate) {
        self.pending = Some(*p);
    }

    fn control(&mut self, _k: u64, t: f64, sp: &Setpoint, x: &State) -> Decision {
        let failed = Decision {
            thrust: [f64::NAN; 4],
            command: None,
        };
        if self.fault.is_some() {
            return failed;
        }
        match self.step(t, sp, x) {
            Ok(d) => d,
            Err(why) => {
                self.fault = Some(why);
                failed
            }
        }
    }

    fn fault(&self) -> Option<String> {
        self.fault.clone()
    }

    fn snapshot(&self) -> Option<Vec<u8>> {
        snapshot_of(&mut self.inst.borrow_mut()).ok()
    }

    fn restore(&mut self, bytes: &[u8]) -> std::result::Result<(), RestoreError> {
        restore_into(self.inst.get_mut(), bytes)
    }
}

/// An estimator FMU in the estimator's slot.
pub struct FmuEstimator {
    /// As [`FmuController`]'s.
    inst: std::cell::RefCell<OwnedInstance>,
    label: String,
    period: f64,
    real_in: Vec<u32>,
    real_src: Vec<usize>,
    bool_in: Vec<u32>,
    real_out: Vec<u32>,
    n_sigma: usize,
    n_params: usize,
    flags: [Option<u32>; 4],
    held: [f64; Measurement::FLAT],
    taken: f64,
    values: Vec<f64>,
    out: Vec<f64>,
    last: (Option<[f64; 12]>, Option<ParameterEstimate>, Option<Health>),
    fault: Option<String>,
}

impl FmuEstimator {
    /// Whether this build's pida-cosim made the FMU (its generationTool says so): ours are called
    /// inline, another tool's on a thread of their own with a time-out ([`crate::fmu_watch`]).
    pub fn made_by_us(&self) -> bool {
        self.inst.borrow().fmu().generation_tool.starts_with("pida-cosim")
    }

    /// Opens the estimator FMU at `path` for a run of `scenario` with `seed`, its variables found
    /// by `map`.
    pub fn open(path: &Path, map: &EstimatorMap, scenario: &Scenario, seed: u64) -> Result<Self> {
        let label = format!("estimator FMU {}", path.display());
        let mut layout = None;
        let inst = open(path, &label, scenario, |fmu| {
            let l = &label;
            // The layout of the inputs: y_k 0..10, stamp 10, applied thrust 11..15.
            let mut real_in = vrs(fmu, l, &map.measurement, "Real", INPUT, &[10], "measurement")?;
            let mut real_src: Vec<usize> = (0..10).collect();
            if let Some(r) = opt_vr(fmu, l, map.taken.as_ref(), "Real", INPUT)? {
                real_in.push(r);
                real_src.push(10);
            }
            let applied = vrs(
                fmu,
                l,
                &map.applied_thrust,
                "Real",
                INPUT,
                &[0, 4],
                "applied_thrust",
            )?;
            real_src.extend(11..11 + applied.len());
            real_in.extend(applied);
            let bool_in = vrs(fmu, l, &map.valid, "Boolean", INPUT, &[0, 4], "valid")?;
            let mut real_out = vrs(fmu, l, &map.estimate, "Real", OUTPUT, &[12], "estimate")?;
            let sigma = vrs(fmu, l, &map.sigma, "Real", OUTPUT, &[0, 12], "sigma")?;
            let params = vrs(fmu, l, &map.parameters, "Real", OUTPUT, &[0, 2], "parameters")?;
            let (n_sigma, n_params) = (sigma.len(), params.len());
            real_out.extend(sigma);
            real_out.extend(params);
            let mut flags = [None; 4];
            for (f, n) in flags.iter_mut().zip([
                &map.sigma_valid,
                &map.parameters_valid,
                &map.health_valid,
                &map.diverged,
            ]) {
                *f = opt_vr(fmu, l, n.as_ref(), "Boolean", OUTPUT)?;
            }
            let mut ints = Vec::new();
            if let Some(r) = opt_vr(fmu, l, map.seed.as_ref(), "Integer", PARAMETER)? {
                ints.push((r, seed as u32 as i32));
            }
            if let Some(r) = opt_vr(fmu, l, map.seed_high.as_ref(), "Integer", PARAMETER)? {
                ints.push((r, (seed >> 32) as u32 as i32));
            }
            layout = Some((real_in, real_src, bool_in, real_out, n_sigma, n_params, flags));
            let mut starts = parameters_set(fmu, l, &map.parameters_set)?;
            starts.ints.extend(ints);
            Ok(starts)
        })?;
        let Some((real_in, real_src, bool_in, real_out, n_sigma, n_params, flags)) = layout else {
            bail!("{label}: no layout");
        };
        let (n, m) = (real_in.len(), real_out.len());
        Ok(Self {
            inst: std::cell::RefCell::new(inst),
            label,
            period: scenario.period,
            real_in,
            real_src,
            bool_in,
            real_out,
            n_sigma,
            n_params,
            flags,
            held: [0.0; Measurement::FLAT],
            taken: 0.0,
            values: vec![0.0; n],
            out: vec![0.0; m],
            last: (None, None, None),
            fault: None,
        })
    }

    fn step(&mut self, k: u64, m: &Measurement, u: &[f64; 4]) -> std::result::Result<State, String> {
        m.store_into(&mut self.held);
        if let Some(t) = m.taken {
            self.taken = t;
        }
        let mut all = [0.0; 15];
        all[0..10].copy_from_slice(&self.held);
        all[10] = self.taken;
        all[11..15].copy_from_slice(u);
        for (v, s) in self.values.iter_mut().zip(&self.real_src) {
            *v = all[*s];
        }
        let t = k as f64 * self.period;
        let label = &self.label;
        let e = |e: fmu_host::HostError| format!("{label}: {e}");
        let inst = self.inst.get_mut();
        let i = inst.get_mut();
        i.set_real(&self.real_in, &self.values).map_err(e)?;
        if !self.bool_in.is_empty() {
            i.set_boolean(&self.bool_in, &m.validity()).map_err(e)?;
        }
        if i.do_step(t, self.period).map_err(e)? == fmu::sys::fmi2Discard {
            return Err(format!("{label}: fmi2DoStep discarded the step at t = {t} s"));
        }
        i.get_real(&self.real_out, &mut self.out).map_err(e)?;
        if let Some(j) = self.out.iter().position(|v| !v.is_finite()) {
            let name = inst
                .fmu()
                .variables
                .iter()
                .find(|v| v.vr == self.real_out[j])
                .map(|v| v.name.clone());
            return Err(format!(
                "{label}: output `{}` = {} at t = {t} s is not finite",
                name.unwrap_or_default(),
                self.out[j]
            ));
        }
        let mut f = [false; 4];
        for (b, vr) in f.iter_mut().zip(self.flags) {
            if let Some(r) = vr {
                *b = inst.get().get_booleans(&[r]).map_err(e)?[0];
            }
        }
        let has = |i: usize, named: bool| self.flags[i].map_or(named, |_| f[i]);
        let sigma = has(0, self.n_sigma == 12).then(|| std::array::from_fn(|i| self.out[12 + i]));
        let at = 12 + self.n_sigma;
        let params = has(1, self.n_params == 2).then(|| ParameterEstimate {
            mass: self.out[at],
            roll_bias: self.out[at + 1],
        });
        let health = has(2, self.flags[3].is_some()).then_some(if f[3] {
            Health::Diverged
        } else {
            Health::Consistent
        });
        self.last = (sigma, params, health);
        Ok(State {
            x: StateVector::from_column_slice(&self.out[0..12]),
        })
    }
}

impl EstimatorComponent for FmuEstimator {
    fn estimate(&mut self, k: u64, m: &Measurement, u: &[f64; 4]) -> State {
        if self.fault.is_none() {
            match self.step(k, m, u) {
                Ok(x) => return x,
                Err(why) => self.fault = Some(why),
            }
        }
        State {
            x: StateVector::from_element(f64::NAN),
        }
    }

    fn parameters(&self) -> Option<ParameterEstimate> {
        self.last.1
    }

    fn sigma(&self) -> Option<[f64; 12]> {
        self.last.0
    }

    fn health(&self) -> Option<Health> {
        self.last.2
    }

    fn fault(&self) -> Option<String> {
        self.fault.clone()
    }

    fn snapshot(&self) -> Option<Vec<u8>> {
        snapshot_of(&mut self.inst.borrow_mut()).ok()
    }

    fn restore(&mut self, bytes: &[u8]) -> std::result::Result<(), RestoreError> {
        restore_into(self.inst.get_mut(), bytes)
    }
}

/// Our estimator or an FMU, in one slot type.
pub enum AnyEstimator {
    /// Ours.
    Native(Box<EstimatorSlot>),
    /// An FMU of ours, called inline.
    Fmu(Box<FmuEstimator>),
    /// An FMU another tool made, on a thread of its own with a time-out ([`crate::fmu_watch`]).
    Watched(Box<crate::fmu_watch::WatchedEstimator<FmuEstimator>>),
}

/// Our controller or an FMU, in one slot type.
pub enum AnyController {
    /// Ours.
    Native(Box<ControllerSlot>),
    /// An FMU of ours, called inline.
    Fmu(Box<FmuController>),
    /// An FMU another tool made, on a thread of its own with a time-out ([`crate::fmu_watch`]).
    Watched(Box<crate::fmu_watch::WatchedController<FmuController>>),
}

impl AnyEstimator {
    /// The slot a run of `scenario` (seed, estimator kind) gets under `fmus`.
    pub fn new(scenario: &Scenario, seed: u64, kind: EstimatorKind, fmus: &ComponentFmus) -> Result<Self> {
        Ok(match &fmus.estimator {
            Some(p) => {
                let e = FmuEstimator::open(p, &fmus.map.estimator, scenario, seed)?;
                match fmus.call_timeout.filter(|_| !e.made_by_us()) {
                    Some(timeout) => {
                        let label = e.label.clone();
                        Self::Watched(Box::new(
                            crate::fmu_watch::WatchedEstimator::new(e, &label, timeout)
                                .context(format!("starting the thread of {label}"))?,
                        ))
                    }
                    None => Self::Fmu(Box::new(e)),
                }
            }
            None => Self::Native(Box::new(EstimatorSlot::new(scenario, seed, kind))),
        })
    }

    /// Mean wall time per update of our estimator, s; None for an FMU.
    pub fn seconds_per_update(&self) -> Option<f64> {
        match self {
            Self::Native(e) => Some(e.seconds_per_update()),
            Self::Fmu(_) | Self::Watched(_) => None,
        }
    }
}

impl AnyController {
    /// The slot a run of `scenario` (gains, beside estimator `kind`) gets under `fmus`; `planned`
    /// makes the scenario's planned swaps (the in-process loop's way), which an FMU cannot.
    pub fn new(
        scenario: &Scenario,
        gains: &controller::ControllerGains,
        kind: EstimatorKind,
        fmus: &ComponentFmus,
        planned: bool,
    ) -> Result<Self> {
        Ok(match &fmus.controller {
            Some(p) => {
                if planned && !scenario.swap.is_empty() {
                    bail!(
                        "scenario {} plans controller swaps, which a controller FMU cannot make: fly it without --controller-fmu",
                        scenario.name
                    );
                }
                let c = FmuController::open(p, &fmus.map.controller, scenario)?;
                match fmus.call_timeout.filter(|_| !c.made_by_us()) {
                    Some(timeout) => {
                        let label = c.label.clone();
                        Self::Watched(Box::new(
                            crate::fmu_watch::WatchedController::new(c, &label, timeout)
                                .context(format!("starting the thread of {label}"))?,
                        ))
                    }
                    None => Self::Fmu(Box::new(c)),
                }
            }
            None => {
                let slot = ControllerSlot::new(scenario, gains, kind);
                Self::Native(Box::new(if planned {
                    slot.with_planned_swaps(scenario)
                } else {
                    slot
                }))
            }
        })
    }
}

impl EstimatorComponent for AnyEstimator {
    fn estimate(&mut self, k: u64, m: &Measurement, u: &[f64; 4]) -> State {
        match self {
            Self::Native(e) => e.estimate(k, m, u),
            Self::Fmu(e) => e.estimate(k, m, u),
            Self::Watched(e) => e.estimate(k, m, u),
        }
    }
    fn parameters(&self) -> Option<ParameterEstimate> {
        match self {
            Self::Native(e) => e.parameters(),
            Self::Fmu(e) => e.parameters(),
            Self::Watched(e) => e.parameters(),
        }
    }
    fn sigma(&self) -> Option<[f64; 12]> {
        match self {
            Self::Native(e) => e.sigma(),
            Self::Fmu(e) => e.sigma(),
            Self::Watched(e) => e.sigma(),
        }
    }
    fn health(&self) -> Option<Health> {
        match self {
            Self::Native(e) => e.health(),
            Self::Fmu(e) => e.health(),
            Self::Watched(e) => e.health(),
        }
    }
    fn fault(&self) -> Option<String> {
        match self {
            Self::Native(e) => e.fault(),
            Self::Fmu(e) => e.fault(),
            Self::Watched(e) => e.fault(),
        }
    }
    fn snapshot(&self) -> Option<Vec<u8>> {
        match self {
            Self::Native(e) => e.snapshot(),
            Self::Fmu(e) => e.snapshot(),
            Self::Watched(e) => e.snapshot(),
        }
    }
    fn restore(&mut self, bytes: &[u8]) -> std::result::Result<(), RestoreError> {
        match self {
            Self::Native(e) => e.restore(bytes),
            Self::Fmu(e) => e.restore(bytes),
            Self::Watched(e) => e.restore(bytes),
        }
    }
}

impl ControllerComponent for AnyController {
    fn control(&mut self, k: u64, t: f64, sp: &Setpoint, x: &State) -> Decision {
        match self {
            Self::Native(c) => c.control(k, t, sp, x),
            Self::Fmu(c) => c.control(k, t, sp, x),
            Self::Watched(c) => c.control(k, t, sp, x),
        }
    }
    fn adapt(&mut self, p: &ParameterEstimate) {
        match self {
            Self::Native(c) => c.adapt(p),
            Self::Fmu(c) => c.adapt(p),
            Self::Watched(c) => c.adapt(p),
        }
    }
    fn fault(&self) -> Option<String> {
        match self {
            Self::Native(c) => c.fault(),
            Self::Fmu(c) => c.fault(),
            Self::Watched(c) => c.fault(),
        }
    }
    fn snapshot(&self) -> Option<Vec<u8>> {
        match self {
            Self::Native(c) => c.snapshot(),
            Self::Fmu(c) => c.snapshot(),
            Self::Watched(c) => c.snapshot(),
        }
    }
    fn restore(&mut self, bytes: &[u8]) -> std::result::Result<(), RestoreError> {
        match self {
            Self::Native(c) => c.restore(bytes),
            Self::Fmu(c) => c.restore(bytes),
            Self::Watched(c) => c.restore(bytes),
        }
    }
}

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

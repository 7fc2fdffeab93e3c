//! The coordinator's FMU: instantiated and initialised from the run's setup through the mapping,
//! read and stepped once per step, restored before every episode.

use super::*;

impl<'a> PlantPort<'a> {
    pub(super) fn start(
        fmu: &'a Fmu,
        m: &Mapping,
        setup: &Setup,
        run: &str,
        episodes: bool,
    ) -> Result<Self, BridgeError> {
        let vr = |n: &str| fmu.vr(n).map_err(|e| BridgeError::fmu("mapping", e));
        let vrs = |ns: &[String]| ns.iter().map(|n| vr(n)).collect::<Result<Vec<_>, _>>();
        let thrust = vrs(&m.thrust)?;
        let mut reals = vrs(&m.measurement)?;
        reals.extend(vrs(&m.truth)?);
        reals.extend(vrs(&m.applied_thrust)?);
        if let Some(d) = &m.disturbance {
            reals.push(vr(d)?);
        }
        if let Some(t) = &m.taken {
            reals.push(vr(t)?);
        }
        let valid = match vrs(&m.valid)?.as_slice() {
            [] => None,
            [a, b, c, d] => Some([*a, *b, *c, *d]),
            other => {
                return Err(BridgeError::Config(format!(
                    "the mapping names {} validity flags: 4 or none",
                    other.len()
                )));
            }
        };
        let StartValues {
            seed,
            reals: reals_in,
            integers: ints_in,
            booleans: bools_in,
        } = start_values(fmu, m, setup)?;
        let mut inst = fmu
            .instantiate(run)
            .map_err(|e| BridgeError::fmu("instantiating", e))?;
        let stop = setup.steps as f64 * setup.period;
        inst.initialize(0.0, Some(stop), |i| {
            for (r, s) in &seed {
                i.set_integer(&[*r], &[*s])?;
            }
            for (r, v) in &reals_in {
                i.set_real(&[*r], &[*v])?;
            }
            for (r, v) in &ints_in {
                i.set_integer(&[*r], &[*v])?;
            }
            for (r, b) in &bools_in {
                i.set_boolean(&[*r], &[*b])?;
            }
            Ok(())
        })
        .map_err(|e| BridgeError::fmu("initialising", e))?;
        let initial = if episodes {
            Some(
                inst.get_state()
                    .map_err(|e| BridgeError::fmu("saving the initial state (episode mode)", e))?,
            )
        } else {
            None
        };
        let n = reals.len();
        Ok(Self {
            inst,
            thrust,
            values: vec![0.0; n],
            reals,
            valid,
            n_truth: m.truth.len(),
            n_applied: m.applied_thrust.len(),
            has_disturbance: m.disturbance.is_some(),
            has_taken: m.taken.is_some(),
            last_thrust: [0.0; 4],
            initial,
        })
    }

    /// Back to the state right after initialisation (fmi2SetFMUstate, not a new instance).
    pub(super) fn restore(&mut self) -> Result<(), BridgeError> {
        let Some(s) = &self.initial else {
            return Err(BridgeError::Config("restore outside episode mode".into()));
        };
        self.inst
            .set_state(s)
            .map_err(|e| BridgeError::fmu("restoring the initial state", e))?;
        self.last_thrust = [0.0; 4];
        Ok(())
    }

    pub(super) fn read(&mut self) -> Result<Outputs, BridgeError> {
        self.inst
            .get_real(&self.reals, &mut self.values)
            .map_err(|e| BridgeError::fmu("", e))?;
        let valid = match &self.valid {
            None => [true; 4],
            Some(vrs) => self.inst.get_booleans(vrs).map_err(|e| BridgeError::fmu("", e))?,
        };
        let v = &self.values;
        let measurement = Measurement::from_flat(&v[..Measurement::FLAT], valid);
        let mut at = Measurement::FLAT;
        let truth = if self.n_truth == 12 {
            State {
                x: StateVector::from_column_slice(&v[at..at + 12]),
            }
        } else {
            State {
                x: StateVector::repeat(f64::NAN),
            }
        };
        at += self.n_truth;
        let applied = if self.n_applied == 4 {
            [v[at], v[at + 1], v[at + 2], v[at + 3]]
        } else {
            self.last_thrust
        };
        at += self.n_applied;
        let disturbance = if self.has_disturbance { v[at] } else { 0.0 };
        at += usize::from(self.has_disturbance);
        // Without a stamp output the sample is taken to be now (the caller knows t_k).
        let measurement = measurement.taken_at((self.has_taken && measurement.any()).then(|| v[at]));
        Ok(Outputs {
            measurement,
            truth,
            applied,
            disturbance,
        })
    }

    /// Applies u_k and advances; `Ok(Some(reason))` when the FMU discarded the step.
    pub(super) fn step(&mut self, thrust: [f64; 4], t: f64, h: f64) -> Result<Option<String>, BridgeError> {
        let discard = |inst: &Instance<'_>, what: &str| {
            inst.log_lines()
                .last()
                .cloned()
                .unwrap_or_else(|| format!("{what} returned fmi2Discard"))
        };
        let s = self
            .inst
            .set_real(&self.thrust, &thrust)
            .map_err(|e| BridgeError::fmu("", e))?;
        if s != fmu::sys::fmi2OK {
            return Ok(Some(discard(&self.inst, "fmi2SetReal")));
        }
        self.last_thrust = thrust;
        let s = self.inst.do_step(t, h).map_err(|e| BridgeError::fmu("", e))?;
        if s != fmu::sys::fmi2OK {
            return Ok(Some(discard(&self.inst, "fmi2DoStep")));
        }
        Ok(None)
    }
}

/// The scenario's wind as the FMU's wind parameters: the names and values of our FMU's table
/// (`param.wind_*`, `param.dryden_*`, `param.gust*`), looked up in the loaded FMU, so one without
/// them is refused by name instead of flying calm.
/// What the coordinator sets on a plant FMU before it runs `setup`, by value reference: the
/// Integers of the seed, then the scenario's effective plant parameters, its wind and its initial
/// state through the mapping. A master that runs the plant elsewhere (`pida ssp`) is handed the
/// same values, so the FMU starts as it does under our coordinator.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StartValues {
    /// The seed's Integers.
    pub seed: Vec<(u32, i32)>,
    /// Real parameters.
    pub reals: Vec<(u32, f64)>,
    /// Other Integer parameters.
    pub integers: Vec<(u32, i32)>,
    /// Boolean parameters and inputs.
    pub booleans: Vec<(u32, bool)>,
}

/// The [`StartValues`] of a run of `setup` on `fmu` through the mapping `m`.
pub fn start_values(fmu: &Fmu, m: &Mapping, setup: &Setup) -> Result<StartValues, BridgeError> {
    let vr = |n: &str| fmu.vr(n).map_err(|e| BridgeError::fmu("mapping", e));
    // (value reference, value) of each Integer that carries the seed.
    let seed: Vec<(u32, i32)> = match (&m.seed, &m.seed_high) {
        (Some(low), Some(high)) => {
            let (l, h) = fmu::model::seed_to_halves(setup.seed);
            vec![(vr(low)?, l), (vr(high)?, h)]
        }
        (Some(name), None) => vec![(
            vr(name)?,
            i32::try_from(setup.seed).map_err(|_| {
                BridgeError::Config(format!(
                    "seed {} does not fit the FMU's Integer seed `{name}` (at most {}; map \
                     `seed_high` too for 64-bit seeds)",
                    setup.seed,
                    i32::MAX
                ))
            })?,
        )],
        (None, Some(_)) => {
            return Err(BridgeError::Config(
                "the mapping has `seed_high` without `seed`".into(),
            ));
        }
        (None, None) => Vec::new(),
    };
    // Every plant parameter, by name, from the scenario's effective parameters.
    let mut reals_in: Vec<(u32, f64)> = Vec::new();
    let mut ints_in: Vec<(u32, i32)> = Vec::new();
    let mut bools_in: Vec<(u32, bool)> = Vec::new();
    if let Some(prefix) = &m.parameter_prefix {
        let v = serde_json::to_value(&setup.params).map_err(|e| BridgeError::Config(e.to_string()))?;
        for (field, value) in v.as_object().into_iter().flatten() {
            let name = format!("{prefix}{field}");
            let var = fmu.var(&name).map_err(|e| BridgeError::fmu("mapping", e))?;
            let r = var.vr;
            match value {
                serde_json::Value::Bool(b) => bools_in.push((r, *b)),
                // The FMU's declared type decides: a whole number may be an Integer parameter.
                serde_json::Value::Number(n) if var.ty == "Integer" => {
                    let i = n.as_i64().and_then(|i| i32::try_from(i).ok()).ok_or_else(|| {
                        BridgeError::Config(format!(
                            "plant parameter {field} = {n} does not fit the FMU's Integer `{name}`"
                        ))
                    })?;
                    ints_in.push((r, i));
                }
                serde_json::Value::Number(n) => {
                    let x = n
                        .as_f64()
                        .ok_or_else(|| BridgeError::Config(format!("parameter {field}")))?;
                    reals_in.push((r, x));
                }
                other => {
                    return Err(BridgeError::Config(format!(
                        "plant parameter {field} = {other} has no FMI type"
                    )));
                }
            }
        }
    }
    if !setup.scenario.wind.is_calm() {
        wind_parameters(fmu, &setup.scenario.wind, &mut reals_in, &mut bools_in)?;
    }
    if !m.initial.is_empty() {
        let values = setup.scenario.initial_state().initial_condition();
        for (name, v) in m.initial.iter().zip(values) {
            reals_in.push((vr(name)?, v));
        }
    }
    if let Some(name) = &m.disturbance_enabled {
        bools_in.push((vr(name)?, setup.scenario.environment.roll_disturbance));
    }
    Ok(StartValues {
        seed,
        reals: reals_in,
        integers: ints_in,
        booleans: bools_in,
    })
}

fn wind_parameters(
    fmu: &Fmu,
    wind: &scenario::WindSettings,
    reals: &mut Vec<(u32, f64)>,
    bools: &mut Vec<(u32, bool)>,
) -> Result<(), BridgeError> {
    let mut model = fmu::model::Model::default();
    model.wind = fmu::model::FmuWind::from_settings(wind).map_err(BridgeError::Config)?;
    for var in fmu::vars::variables().iter().filter(|v| {
        ["param.wind_", "param.dryden_", "param.gust"]
            .iter()
            .any(|p| v.name.starts_with(p))
    }) {
        let r = fmu
            .var(var.name)
            .map_err(|e| {
                BridgeError::Config(format!("the scenario has wind, and the FMU cannot take it: {e}"))
            })?
            .vr;
        match (var.get)(&model) {
            fmu::vars::Value::Real(x) => reals.push((r, x)),
            fmu::vars::Value::Boolean(b) => bools.push((r, b)),
            fmu::vars::Value::Integer(_) => {}
        }
    }
    Ok(())
}

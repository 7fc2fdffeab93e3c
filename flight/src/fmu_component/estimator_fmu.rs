//! An estimator FMU in the estimator's slot: y_k (values, validity flags, stamp) and the applied
//! thrust in, x̂_k, σ_k, the parameter estimates and the health flag out, through the variables
//! its [`EstimatorMap`] names.

use super::*;

/// An estimator FMU in the estimator's slot.
pub struct FmuEstimator {
    /// As [`FmuController`]'s.
    inst: std::cell::RefCell<OwnedInstance>,
    pub(super) label: String,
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
        step_and_read(inst, t, self.period, &self.real_out, &mut self.out, label)?;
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

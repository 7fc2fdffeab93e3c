//! A controller FMU in the controller's slot: the protocol's r_k and x̂_k in, the thrusts and the
//! command record out, through the variables its [`ControllerMap`] names.

use super::*;

/// A controller FMU in the controller's slot.
pub struct FmuController {
    /// In a cell: the trait's snapshot is `&self`, taking an FMU state is a call on the instance.
    inst: std::cell::RefCell<OwnedInstance>,
    pub(super) label: String,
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
        step_and_read(inst, t, self.period, &self.real_out, &mut self.out, &self.label)?;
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

//! The instance's variable values: fmi2Get*/fmi2Set* (and FMI 3's) through the one variable table,
//! each access checked against the variable's causality, variability and the instance's phase.

use super::*;

impl Instance {
    fn var(&self, vr: u32) -> Result<&'static Var, Status> {
        variables()
            .get(vr as usize)
            .ok_or_else(|| self.error(&format!("unknown value reference {vr}")))
    }

    /// fmi2GetReal / GetInteger / GetBoolean: `out` receives one value per reference.
    pub fn get(&self, func: &str, vrs: &[u32], out: &mut dyn FnMut(usize, Value) -> bool) -> Status {
        if let Err(s) = self.check(func, &GET_PHASES) {
            return s;
        }
        if self.phase == Phase::IntermediateUpdate
            && let Some(vr) = vrs.iter().find(|vr| !crate::fmi3::intermediate::readable(**vr))
        {
            return self.error(&format!(
                "{func}: value reference {vr} is not an intermediate variable (intermediateUpdate=\"true\": the states, altitude and time)"
            ));
        }
        for (i, vr) in vrs.iter().enumerate() {
            if self.fmi3 && *vr == crate::fmi3::time_vr() {
                if !out(i, Value::Real(self.time)) {
                    return self.error(&format!("{func}: value reference {vr} (`time`) is a Float64"));
                }
                continue;
            }
            let v = match self.var(*vr) {
                Ok(v) => v,
                Err(s) => return s,
            };
            if !out(i, (v.get)(&self.model)) {
                return self.error(&format!(
                    "{func}: value reference {vr} (`{}`) is a {:?}",
                    v.name, v.ty
                ));
            }
        }
        Status::Ok
    }

    /// fmi2SetReal / SetInteger / SetBoolean.
    pub fn set(&mut self, func: &str, vrs: &[u32], values: &dyn Fn(usize) -> Value) -> Status {
        if let Err(s) = self.check(func, &SET_PHASES) {
            return s;
        }
        // Check everything first, so a refused call changes nothing.
        let vars = variables();
        if self.phase == Phase::IntermediateUpdate
            && let Some(vr) = vrs.iter().find(|vr| !crate::fmi3::intermediate::readable(**vr))
        {
            return self.error(&format!(
                "{func}: value reference {vr} is not an intermediate variable (intermediateUpdate=\"true\": the states, altitude and time)"
            ));
        }
        for (i, vr) in vrs.iter().enumerate() {
            if self.fmi3 && *vr == crate::fmi3::time_vr() {
                return self.error(&format!(
                    "{func}: `time` is the independent variable and cannot be set"
                ));
            }
            let Some(var) = vars.get(*vr as usize) else {
                return self.error(&format!("unknown value reference {vr}"));
            };
            let value = values(i);
            if value.ty() != var.ty {
                return self.error(&format!(
                    "{func}: `{}` (value reference {vr}) is a {:?}",
                    var.name, var.ty
                ));
            }
            if var.set.is_none() {
                return self.error(&format!("{func}: `{}` is an output and cannot be set", var.name));
            }
            if var.is_parameter() && matches!(self.phase, StepComplete | EventMode | ContinuousTimeMode) {
                return self.error(&format!(
                    "{func}: parameter `{}` is fixed after initialisation",
                    var.name
                ));
            }
            if self.phase == ContinuousTimeMode && var.ty != crate::vars::Ty::Real {
                return self.error(&format!(
                    "{func}: `{}` is a discrete input: set it in event mode (fmi2EnterEventMode first)",
                    var.name
                ));
            }
            if let Value::Real(x) = value
                && !x.is_finite()
            {
                self.log(
                    Status::Discard,
                    "logStatusDiscard",
                    &format!(
                        "{func}: `{}` = {x} refused: values must be finite; the previous value is kept",
                        var.name
                    ),
                );
                return Status::Discard;
            }
        }
        // Each parameter's own range is checked on a copy, so a refused value changes nothing
        // (relations between parameters are checked at fmi2ExitInitializationMode, when all are set).
        if vrs.iter().any(|vr| vars[*vr as usize].is_parameter()) {
            let mut scratch = self.model.clone();
            for (i, vr) in vrs.iter().enumerate() {
                if let Some(set) = vars[*vr as usize].set {
                    set(&mut scratch, values(i));
                }
            }
            for (i, vr) in vrs.iter().enumerate() {
                if let Value::Integer(n) = values(i)
                    && n < 0
                    && vars[*vr as usize].name == "param.latency_periods"
                {
                    return self.error(&format!(
                        "{func}: `param.latency_periods` = {n} refused: a latency cannot be negative; nothing was set"
                    ));
                }
            }
            if let Err(e) = scratch.params.check_ranges() {
                return self.error(&format!("{func}: {e}; nothing was set"));
            }
            if !(scratch.sample_period > 0.0 && scratch.sample_period.is_finite()) {
                return self.error(&format!(
                    "{func}: `param.sample_period` = {} refused: a sampling period must be positive; nothing was set",
                    scratch.sample_period
                ));
            }
            self.model = scratch;
        } else {
            for (i, vr) in vrs.iter().enumerate() {
                if let Some(set) = vars[*vr as usize].set {
                    set(&mut self.model, values(i));
                }
            }
        }
        if let Some(p) = self.model.plant.as_mut() {
            p.set_disturbance_active(self.model.disturbance_on);
        }
        if self.model.plant.is_none() {
            self.model.preview_measurement();
        }
        Status::Ok
    }
}

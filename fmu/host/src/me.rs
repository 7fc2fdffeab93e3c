//! The Model Exchange side of the host: instantiate an FMU's ME interface, move its states and
//! time, read its derivatives, run its event iteration, and ask for directional derivatives (which
//! the common interface holds, but only ME instances of `quadcopter.fmu` offer).

use fmu::sys::*;

use crate::host::{C, Fmu, HostError, Instance, fns};

fns! {
    /// The FMI 2 Model Exchange functions, resolved at load time when the FMU declares the interface.
    MeFns;
    fmi2EnterEventMode: unsafe extern "C" fn(C) -> fmi2Status,
    fmi2NewDiscreteStates: unsafe extern "C" fn(C, *mut fmi2EventInfo) -> fmi2Status,
    fmi2EnterContinuousTimeMode: unsafe extern "C" fn(C) -> fmi2Status,
    fmi2CompletedIntegratorStep: unsafe extern "C" fn(C, fmi2Boolean, *mut fmi2Boolean, *mut fmi2Boolean) -> fmi2Status,
    fmi2SetTime: unsafe extern "C" fn(C, fmi2Real) -> fmi2Status,
    fmi2SetContinuousStates: unsafe extern "C" fn(C, *const fmi2Real, usize) -> fmi2Status,
    fmi2GetDerivatives: unsafe extern "C" fn(C, *mut fmi2Real, usize) -> fmi2Status,
    fmi2GetEventIndicators: unsafe extern "C" fn(C, *mut fmi2Real, usize) -> fmi2Status,
    fmi2GetContinuousStates: unsafe extern "C" fn(C, *mut fmi2Real, usize) -> fmi2Status,
    fmi2GetNominalsOfContinuousStates: unsafe extern "C" fn(C, *mut fmi2Real, usize) -> fmi2Status,
}

impl Fmu {
    /// Instantiates the Model Exchange interface.
    pub fn instantiate_me(&self, name: &str) -> Result<Instance<'_>, HostError> {
        if self.me.is_none() {
            return Err(HostError::MissingFunction {
                library: self.dir().display().to_string(),
                function: "fmi2EnterEventMode (the FMU has no ModelExchange interface)",
            });
        }
        self.instantiate_with(name, &self.guid, fmi2ModelExchange)
    }
}

impl Instance<'_> {
    fn me(&self) -> Result<&MeFns, HostError> {
        self.fmu.me.as_ref().ok_or(HostError::MissingFunction {
            library: self.fmu.dir().display().to_string(),
            function: "fmi2EnterEventMode (the FMU has no ModelExchange interface)",
        })
    }

    /// fmi2NewDiscreteStates until no further iteration is needed; the next time event, if any.
    pub fn event_iteration(&mut self) -> Result<Option<f64>, HostError> {
        let f = self.me()?.fmi2NewDiscreteStates;
        for _ in 0..100 {
            let mut info = fmi2EventInfo {
                newDiscreteStatesNeeded: fmi2False,
                terminateSimulation: fmi2False,
                nominalsOfContinuousStatesChanged: fmi2False,
                valuesOfContinuousStatesChanged: fmi2False,
                nextEventTimeDefined: fmi2False,
                nextEventTime: 0.0,
            };
            // SAFETY: a live component and a struct it fills.
            let s = unsafe { f(self.c, &mut info) };
            self.check("fmi2NewDiscreteStates", s)?;
            if info.newDiscreteStatesNeeded == fmi2False {
                return Ok((info.nextEventTimeDefined != fmi2False).then_some(info.nextEventTime));
            }
        }
        Err(HostError::Call {
            function: "fmi2NewDiscreteStates",
            status: fmi2Error,
            log: "the event iteration did not settle in 100 rounds".into(),
        })
    }

    /// fmi2EnterEventMode.
    pub fn enter_event_mode(&mut self) -> Result<(), HostError> {
        // SAFETY: a live component.
        let s = unsafe { (self.me()?.fmi2EnterEventMode)(self.c) };
        self.check("fmi2EnterEventMode", s).map(|_| ())
    }

    /// fmi2EnterContinuousTimeMode.
    pub fn enter_continuous_time_mode(&mut self) -> Result<(), HostError> {
        // SAFETY: a live component.
        let s = unsafe { (self.me()?.fmi2EnterContinuousTimeMode)(self.c) };
        self.check("fmi2EnterContinuousTimeMode", s).map(|_| ())
    }

    /// fmi2SetTime.
    pub fn set_time(&mut self, t: f64) -> Result<(), HostError> {
        // SAFETY: a live component.
        let s = unsafe { (self.me()?.fmi2SetTime)(self.c, t) };
        self.check("fmi2SetTime", s).map(|_| ())
    }

    /// fmi2SetContinuousStates; Ok(status) also for Discard (a refused state is reported).
    pub fn set_continuous_states(&mut self, x: &[f64]) -> Result<fmi2Status, HostError> {
        // SAFETY: an array of x.len() values.
        let s = unsafe { (self.me()?.fmi2SetContinuousStates)(self.c, x.as_ptr(), x.len()) };
        if s == fmi2Discard {
            Ok(s)
        } else {
            self.check("fmi2SetContinuousStates", s)
        }
    }

    /// fmi2GetContinuousStates into `x`.
    pub fn get_continuous_states(&self, x: &mut [f64]) -> Result<(), HostError> {
        // SAFETY: an array of x.len() values.
        let s = unsafe { (self.me()?.fmi2GetContinuousStates)(self.c, x.as_mut_ptr(), x.len()) };
        self.check("fmi2GetContinuousStates", s).map(|_| ())
    }

    /// fmi2GetDerivatives into `dx`.
    pub fn get_derivatives(&self, dx: &mut [f64]) -> Result<(), HostError> {
        // SAFETY: an array of dx.len() values.
        let s = unsafe { (self.me()?.fmi2GetDerivatives)(self.c, dx.as_mut_ptr(), dx.len()) };
        self.check("fmi2GetDerivatives", s).map(|_| ())
    }

    /// fmi2GetDirectionalDerivative: the derivative of `unknowns` along `dv_known` of `knowns`.
    pub fn directional_derivative(
        &self,
        unknowns: &[u32],
        knowns: &[u32],
        dv_known: &[f64],
    ) -> Result<Vec<f64>, HostError> {
        assert_eq!(knowns.len(), dv_known.len(), "one seed per known");
        let mut out = vec![0.0; unknowns.len()];
        let Some(fns) = self.fmu.fns() else {
            return Err(HostError::MissingFunction {
                library: self.fmu.dir().display().to_string(),
                function: "fmi2GetDirectionalDerivative (an FMI 3 FMU)",
            });
        };
        // SAFETY: arrays of the stated lengths.
        let s = unsafe {
            (fns.fmi2GetDirectionalDerivative)(
                self.c,
                unknowns.as_ptr(),
                unknowns.len(),
                knowns.as_ptr(),
                knowns.len(),
                dv_known.as_ptr(),
                out.as_mut_ptr(),
            )
        };
        self.check("fmi2GetDirectionalDerivative", s)?;
        Ok(out)
    }
}

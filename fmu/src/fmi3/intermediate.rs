//! FMI 3 intermediate update: during fmi3DoStep the FMU calls the importer's callback after every
//! internal RK4 sub-step, with the sub-step's time; inside the callback the importer may read the
//! intermediate variables (the 12 states, `altitude`, `time`) at that time, and, when early return
//! was allowed at instantiation, ask the step to end there (`earlyReturnRequested`; the step then
//! returns with `earlyReturn` and `lastSuccessfulTime` at the first sub-step at or after the time
//! asked for). The sub-steps are the ones every step takes, so results do not change.
//!
//! The importer calls back into the FMU while the step is under way, so no Rust reference to the
//! instance may live across the callback: the step takes the plant out of the instance
//! ([`Instance::prepare_step`]), integrates it outside, and only touches the instance through its
//! raw pointer between sub-steps, in short borrows that end before the callback is called.

use std::panic::{AssertUnwindSafe, catch_unwind};

use super::sys::*;
use crate::model::{Instance, Phase, Status};
use crate::vars::{states, vr};

/// The importer's callback and what it allowed.
#[derive(Debug, Clone, Copy)]
pub struct Hook {
    /// fmi3IntermediateUpdateCallback (non-NULL).
    pub callback: fmi3IntermediateUpdateFn,
    /// The instance environment passed back to it.
    pub env: fmi3InstanceEnvironment,
    /// earlyReturnAllowed at instantiation.
    pub early_return_allowed: bool,
}

/// The variables readable inside the callback (declared `intermediateUpdate="true"`, plus `time`).
pub fn readable(r: u32) -> bool {
    states().contains(&r) || Some(r) == vr("altitude") || r == super::time_vr()
}

/// What the step reports besides its status.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepOutcome {
    /// The step ended before `t + h` at the importer's request.
    pub early_return: bool,
}

/// fmi3DoStep with the callback: the same checks and result as [`Instance::do_step`], the
/// callback after every sub-step. `raw` is the instance; the caller holds no reference to it.
///
/// # Safety
/// `raw` is a live instance from fmi3InstantiateCoSimulation, and the importer does not free it
/// inside the callback (the standard's contract).
pub unsafe fn observed_step(raw: *mut Instance, hook: Hook, t: f64, h: f64) -> (Status, StepOutcome) {
    let guarded = |f: &mut dyn FnMut() -> Status| -> Status {
        match catch_unwind(AssertUnwindSafe(f)) {
            Ok(s) => s,
            Err(_) => {
                // SAFETY: no other reference to the instance is alive (see the module's doc).
                let inst = unsafe { &mut *raw };
                inst.poison();
                inst.error("fmi3DoStep: internal error (panic); the instance must be reset or freed")
            }
        }
    };
    // 1. The checks, then the plant leaves the instance for the duration of the step.
    let mut taken = None;
    let s = guarded(&mut || {
        // SAFETY: as above; this borrow ends with the closure.
        let inst = unsafe { &mut *raw };
        match inst.prepare_step(t, h) {
            Ok((func, thrust)) => match inst.model.plant.take() {
                Some(plant) => {
                    taken = Some((func, thrust, plant));
                    inst.phase = Phase::IntermediateUpdate;
                    Status::Ok
                }
                None => inst.error("fmi3DoStep: the plant is not initialised"),
            },
            Err(s) => s,
        }
    });
    let Some((func, thrust, mut plant)) = taken else {
        return (s, StepOutcome::default());
    };
    // 2. The step, the callback after each sub-step (which moves the instance's time; put back
    // below, so that a failed step leaves it where it was).
    // SAFETY: as above; a copy, no borrow kept.
    let t_before = unsafe { (*raw).time };
    let mut asked: Option<f64> = None;
    let mut result = None;
    let s = guarded(&mut || {
        let mut observe = |time: f64, x: &plant::StateVector| -> bool {
            {
                // SAFETY: as above; the borrow ends before the importer is called.
                let inst = unsafe { &mut *raw };
                let mut state = inst.model.initial_state();
                state.x = *x;
                inst.model.intermediate = Some(state);
                inst.time = time;
            }
            let (mut requested, mut when) = (false, time);
            // SAFETY: the importer's callback with valid out pointers; it may call back into the
            // FMU, which holds no reference to the instance now.
            unsafe {
                (hook.callback)(
                    hook.env,
                    time,
                    false,
                    true,
                    true,
                    hook.early_return_allowed,
                    &mut requested,
                    &mut when,
                )
            };
            if hook.early_return_allowed && requested && asked.is_none() {
                asked = Some(if when.is_finite() { when } else { time });
            }
            asked.is_some_and(|a| time >= a - 1e-12 * a.abs().max(1.0))
        };
        result = Some(plant.step_observed(thrust, h, &mut observe));
        Status::Ok
    });
    // 3. The plant back into the instance, and the step's end as in do_step.
    // SAFETY: as above; the importer's callback has returned.
    let inst = unsafe { &mut *raw };
    inst.model.plant = Some(plant);
    inst.model.intermediate = None;
    inst.time = t_before;
    if inst.phase == Phase::IntermediateUpdate {
        inst.phase = Phase::StepComplete;
    }
    let Some(result) = result.filter(|_| s == Status::Ok) else {
        return (s, StepOutcome::default());
    };
    let early_return = matches!(result, Ok(Some(_)));
    let status = catch_unwind(AssertUnwindSafe(|| inst.finish_step(func, t, result))).unwrap_or_else(|_| {
        inst.poison();
        inst.error("fmi3DoStep: internal error (panic); the instance must be reset or freed")
    });
    (status, StepOutcome { early_return })
}

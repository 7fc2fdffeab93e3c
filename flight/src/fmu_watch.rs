//! A hosted FMU that another tool made, on a thread of its own, so that a call that never returns
//! (an FMU that hangs inside fmi2DoStep) ends the run with an error naming the FMU and the call
//! after a time-out, instead of hanging the run.
//!
//! Why a thread: an FMU's call cannot be interrupted from outside, and in one process the zenoh
//! lockstep delivers a local message inside the publisher's own call (the coordinator's put of y_k
//! runs the estimator's step, whose put of x̂_k runs the controller's), so a component that hangs
//! there hangs the coordinator with it: its `--timeout` never gets to fire. On a thread of its own,
//! the caller waits for the answer at most the time-out, then gives the slot a fault (the loop and
//! the peer runtime end the run with it and keep what flew) and leaves the thread to the FMU: it is
//! never joined, and the process ends with it still inside the call.
//!
//! Why only for FMUs another tool made: the hand-over costs two thread wake-ups a step (measured in
//! `pida bench components`), an FMU of ours makes no call that can hang (its step is our
//! component's), and its overhead stays the ~1 µs of the FFI.
//!
//! One job a step: the wrapper batches what the loop asks of a component within a step into the
//! call that makes the step (the controller's `adapt` rides with its `control`; the estimator's
//! parameters, σ, health and fault come back with its `estimate` and are answered from there).

use std::cell::RefCell;
use std::sync::mpsc;
use std::time::Duration;

use controller::Setpoint;
use plant::{Measurement, State};
use sim::{ControllerComponent, Decision, EstimatorComponent, Health, ParameterEstimate, RestoreError};

type Job<C> = Box<dyn FnOnce(&mut C) + Send>;

/// A component on a thread of its own, each call bounded by a time-out.
pub struct Watched<C> {
    jobs: mpsc::Sender<Job<C>>,
    label: String,
    timeout: Duration,
    /// Why the component is no longer asked (a call that timed out, a thread that ended).
    dead: RefCell<Option<String>>,
}

impl<C: Send + 'static> Watched<C> {
    /// Moves `inner` to a thread named after `label`, where every later call runs.
    pub fn new(inner: C, label: &str, timeout: Duration) -> std::io::Result<Self> {
        let (jobs, rx) = mpsc::channel::<Job<C>>();
        std::thread::Builder::new()
            .name(format!("fmu {}", short(label)))
            .spawn(move || {
                let mut inner = inner;
                while let Ok(job) = rx.recv() {
                    job(&mut inner);
                }
            })?;
        Ok(Self {
            jobs,
            label: label.to_owned(),
            timeout,
            dead: RefCell::new(None),
        })
    }

    /// Runs `f` on the component's thread and waits at most the time-out for its answer.
    fn call<R: Send + 'static>(
        &self,
        what: &str,
        f: impl FnOnce(&mut C) -> R + Send + 'static,
    ) -> Result<R, String> {
        if let Some(why) = self.dead.borrow().as_ref() {
            return Err(why.clone());
        }
        let (tx, rx) = mpsc::sync_channel(1);
        let job: Job<C> = Box::new(move |c| {
            let _ = tx.send(f(c));
        });
        let answer = match self.jobs.send(job) {
            Ok(()) => rx.recv_timeout(self.timeout),
            Err(_) => Err(mpsc::RecvTimeoutError::Disconnected),
        };
        answer.map_err(|e| {
            let why = match e {
                mpsc::RecvTimeoutError::Timeout => format!(
                    "{}: {what} did not return within {:?} (the FMU is left inside the call; the run ends here)",
                    self.label, self.timeout
                ),
                mpsc::RecvTimeoutError::Disconnected => {
                    format!("{}: {what} ended its thread without an answer (a panic)", self.label)
                }
            };
            *self.dead.borrow_mut() = Some(why.clone());
            why
        })
    }
}

/// The file name of a label's path, for the thread's name (at most 15 bytes show in `top`).
fn short(label: &str) -> &str {
    label.rsplit('/').next().unwrap_or(label)
}

/// A decision that is no answer: the step's fault says why, and a thrust of NaN would be refused
/// by any path that did not look.
const NO_DECISION: Decision = Decision {
    thrust: [f64::NAN; 4],
    command: None,
};

/// A watched controller: the parameters to adapt to, kept for the next `control`, and the fault.
pub struct WatchedController<C> {
    inner: Watched<C>,
    pending: Option<ParameterEstimate>,
    fault: Option<String>,
}

impl<C: ControllerComponent + 'static> WatchedController<C> {
    /// `inner` on a thread of its own, each step bounded by `timeout`.
    pub fn new(inner: C, label: &str, timeout: Duration) -> std::io::Result<Self> {
        Ok(Self {
            inner: Watched::new(inner, label, timeout)?,
            pending: None,
            fault: None,
        })
    }
}

impl<C: ControllerComponent + 'static> ControllerComponent for WatchedController<C> {
    fn control(&mut self, k: u64, t: f64, setpoint: &Setpoint, estimate: &State) -> Decision {
        let (sp, x, p) = (*setpoint, *estimate, self.pending.take());
        let answer = self.inner.call(&format!("step {k} (t = {t} s)"), move |c| {
            if let Some(p) = &p {
                c.adapt(p);
            }
            let d = c.control(k, t, &sp, &x);
            (d, c.fault())
        });
        match answer {
            Ok((d, fault)) => {
                self.fault = fault;
                d
            }
            Err(why) => {
                self.fault = Some(why);
                NO_DECISION
            }
        }
    }
    fn adapt(&mut self, parameters: &ParameterEstimate) {
        self.pending = Some(*parameters);
    }
    fn fault(&self) -> Option<String> {
        self.fault.clone()
    }
    fn snapshot(&self) -> Option<Vec<u8>> {
        self.inner.call("the FMU state", |c| c.snapshot()).ok().flatten()
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), RestoreError> {
        let bytes = bytes.to_vec();
        let answer = self.inner.call("restoring the FMU state", move |c| {
            c.restore(&bytes).map_err(|e| e.to_string())
        });
        match answer {
            Ok(r) => r.map_err(RestoreError::Mismatch),
            Err(why) => Err(RestoreError::Mismatch(why)),
        }
    }
}

/// What an estimator said with its last x̂.
#[derive(Default)]
struct Said {
    parameters: Option<ParameterEstimate>,
    sigma: Option<[f64; 12]>,
    health: Option<Health>,
    fault: Option<String>,
}

fn said<E: EstimatorComponent>(e: &E) -> Said {
    Said {
        parameters: e.parameters(),
        sigma: e.sigma(),
        health: e.health(),
        fault: e.fault(),
    }
}

/// A watched estimator: what it said with its last x̂, answered without asking again.
pub struct WatchedEstimator<E> {
    inner: Watched<E>,
    said: Said,
}

impl<E: EstimatorComponent + 'static> WatchedEstimator<E> {
    /// `inner` on a thread of its own, each step bounded by `timeout`.
    pub fn new(inner: E, label: &str, timeout: Duration) -> std::io::Result<Self> {
        let said = said(&inner);
        Ok(Self {
            inner: Watched::new(inner, label, timeout)?,
            said,
        })
    }
}

impl<E: EstimatorComponent + 'static> EstimatorComponent for WatchedEstimator<E> {
    fn estimate(&mut self, k: u64, measurement: &Measurement, applied_thrust: &[f64; 4]) -> State {
        let (m, u) = (*measurement, *applied_thrust);
        let answer = self.inner.call(&format!("step {k}"), move |e| {
            let x = e.estimate(k, &m, &u);
            (x, said(e))
        });
        match answer {
            Ok((x, said)) => {
                self.said = said;
                x
            }
            Err(why) => {
                self.said = Said {
                    fault: Some(why),
                    ..Said::default()
                };
                let mut x = State::default();
                x.x.fill(f64::NAN);
                x
            }
        }
    }
    fn parameters(&self) -> Option<ParameterEstimate> {
        self.said.parameters
    }
    fn sigma(&self) -> Option<[f64; 12]> {
        self.said.sigma
    }
    fn health(&self) -> Option<Health> {
        self.said.health
    }
    fn fault(&self) -> Option<String> {
        self.said.fault.clone()
    }
    fn snapshot(&self) -> Option<Vec<u8>> {
        self.inner.call("the FMU state", |e| e.snapshot()).ok().flatten()
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), RestoreError> {
        let bytes = bytes.to_vec();
        let answer = self.inner.call("restoring the FMU state", move |e| {
            let r = e.restore(&bytes).map_err(|x| x.to_string());
            (r, said(e))
        });
        match answer {
            Ok((r, said)) => {
                self.said = said;
                r.map_err(RestoreError::Mismatch)
            }
            Err(why) => Err(RestoreError::Mismatch(why)),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // a failed unwrap is a failed test

    use super::*;

    /// A controller whose answer is a function of k, that never returns from step `hang_at`.
    struct Sleepy {
        hang_at: u64,
    }

    impl ControllerComponent for Sleepy {
        fn control(&mut self, k: u64, t: f64, _: &Setpoint, _: &State) -> Decision {
            if k == self.hang_at {
                loop {
                    std::thread::park();
                }
            }
            Decision {
                thrust: [k as f64, t, 1.0, 2.0],
                command: None,
            }
        }
        fn snapshot(&self) -> Option<Vec<u8>> {
            Some(self.hang_at.to_le_bytes().to_vec())
        }
    }

    fn setpoint() -> Setpoint {
        scenario::Scenario::load("step")
            .map(|s| s.reference.setpoint(0.0, &s.initial))
            .unwrap()
    }

    #[test]
    fn a_call_that_never_returns_becomes_a_fault_naming_it_after_the_time_out() {
        let timeout = Duration::from_millis(200);
        let mut c = WatchedController::new(Sleepy { hang_at: 3 }, "controller FMU x.fmu", timeout).unwrap();
        let (sp, x) = (setpoint(), State::default());
        for k in 0..3 {
            let d = c.control(k, k as f64 * 0.001, &sp, &x);
            assert_eq!(
                d.thrust,
                [k as f64, k as f64 * 0.001, 1.0, 2.0],
                "the inner answer, unchanged"
            );
            assert!(c.fault().is_none());
        }
        assert_eq!(c.snapshot(), Some(3u64.to_le_bytes().to_vec()));
        let started = std::time::Instant::now();
        let d = c.control(3, 0.003, &sp, &x);
        let waited = started.elapsed();
        assert!(waited >= timeout && waited < timeout * 20, "waited {waited:?}");
        assert!(d.thrust.iter().all(|f| f.is_nan()), "no answer is not a number");
        let why = c.fault().unwrap();
        assert!(
            why.starts_with("controller FMU x.fmu: step 3 (t = 0.003 s) did not return within 200ms"),
            "{why}"
        );
        // Dead from then on: no further call waits again.
        let started = std::time::Instant::now();
        assert!(c.snapshot().is_none());
        let _ = c.control(4, 0.004, &sp, &x);
        assert!(started.elapsed() < timeout, "a dead slot answers at once");
        assert!(
            c.fault().unwrap().contains("step 3"),
            "the first failure stays the reason"
        );
    }
}

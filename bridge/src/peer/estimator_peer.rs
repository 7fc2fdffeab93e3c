//! The estimator's side of a step: y_k in, x̂_k out (or the reason it cannot be sent), resets and
//! probes passed on.

use super::*;
use crate::protocol::first_non_finite;

impl<E: EstimatorComponent> EstimatorCore<E> {
    /// A replacement's start: the dead peer's memory restored and its inputs since replayed,
    /// publishing nothing (or, handed over without state, the fresh component at step `next`).
    pub(super) fn resume(&mut self, h: &crate::handover::Handover) -> Result<(), String> {
        let state = h.check(Role::Estimator)?;
        if let Some(bytes) = state {
            self.component.restore(&bytes).map_err(|e| error_chain(&e))?;
        }
        for i in &h.inputs {
            let (Some(y), Some(u)) = (i.measurement, i.applied_thrust) else {
                unreachable!("checked by Handover::check")
            };
            let comp = &mut self.component;
            catch_unwind(AssertUnwindSafe(|| comp.estimate(i.k, &y, &u)))
                .map_err(|_| format!("the estimator panicked replaying step {}", i.k))?;
        }
        self.base.resume_at(h.next);
        Ok(())
    }

    pub(super) fn on_measurement(&mut self, bytes: &[u8]) {
        if self.base.ended {
            return;
        }
        let arrived = crate::trace::enabled().then(crate::trace::now_ns);
        let m: MeasurementMsg = match decode_in(bytes, &self.base.run, &self.base.nonce) {
            Ok(m) => m,
            Err(r) => return self.base.rejected.count(&r),
        };
        if let (Some(ns), Kind::Step) = (arrived, m.kind) {
            crate::trace::mark_at(m.k, crate::trace::Mark::YReceived, ns);
        }
        type Extra = (Option<[f64; 12]>, Option<component::Health>);
        let reply = |k: u64,
                     t: f64,
                     estimate: Option<[f64; 12]>,
                     parameters: Option<[f64; 2]>,
                     (sigma, health): Extra| EstimateMsg {
            v: VERSION,
            run: self.base.run.clone(),
            nonce: self.base.nonce.clone(),
            kind: if estimate.is_some() {
                Kind::Step
            } else {
                Kind::Probe
            },
            k,
            t,
            estimate,
            parameters,
            sigma,
            health,
            error: None,
        };
        match m.kind {
            Kind::Probe => {
                self.base.alive();
                send(
                    &self.base.out,
                    &reply(m.k, m.t, None, None, (None, None)),
                    &self.base.tx,
                )
            }
            Kind::End => {
                self.base.ended = true;
                let _ = self.base.tx.send(PeerEvent::End);
            }
            Kind::Reset => match (self.make)(&self.base.setup) {
                Ok(c) => {
                    self.component = c;
                    self.base.reset();
                }
                Err(e) => {
                    let _ = self
                        .base
                        .tx
                        .send(PeerEvent::Failed(format!("rebuilding the estimator: {e}")));
                }
            },
            Kind::Step => {
                if m.k != self.base.expected {
                    return self.base.rejected.count(&Reject::Stale {
                        got: m.k,
                        expected: self.base.expected,
                    });
                }
                let (Some(y), Some(u)) = (m.measurement, m.applied_thrust) else {
                    return self.base.rejected.count(&Reject::Malformed(format!(
                        "step {} without y or applied thrust",
                        m.k
                    )));
                };
                if let Err(why) = crate::protocol::check_taken(&y, m.t) {
                    return self.base.rejected.count(&Reject::Malformed(why));
                }
                let comp = &mut self.component;
                let due = self.base.checkpoint_due(m.k);
                let started = Instant::now();
                let result = catch_unwind(AssertUnwindSafe(|| {
                    let snapshot = if due { comp.snapshot() } else { None };
                    let x = comp.estimate(m.k, &y, &u);
                    (
                        x,
                        comp.parameters(),
                        (comp.sigma(), comp.health()),
                        snapshot,
                        comp.fault(),
                    )
                }));
                self.base.busy += started.elapsed();
                match result {
                    Ok((x, parameters, extra, snapshot, fault)) => {
                        let mut a = [0.0; 12];
                        a.copy_from_slice(x.x.as_slice());
                        let p = parameters.map(|p| [p.mass, p.roll_bias]);
                        let bad = fault.map(|why| format!("the estimator failed at step {}: {why}", m.k));
                        let bad = bad.or_else(|| {
                            crate::protocol::first_non_finite(&a)
                                .or_else(|| p.and_then(|p| first_non_finite(&p)).map(|(i, v)| (12 + i, v)))
                                .or_else(|| {
                                    extra
                                        .0
                                        .and_then(|s| first_non_finite(&s))
                                        .map(|(i, v)| (14 + i, v))
                                })
                                .map(|(i, v)| format!("non-finite value in x̂_{} (element {i} = {v})", m.k))
                        });
                        if let Some(why) = bad {
                            // JSON has no NaN: say so to the coordinator instead of sending a null.
                            let mut msg = reply(m.k, m.t, None, None, (None, None));
                            msg.kind = Kind::Step;
                            msg.error = Some(why.clone());
                            self.base.send_step(&msg);
                            let _ = self.base.tx.send(PeerEvent::Failed(why));
                            return;
                        }
                        self.base.send_step_marked(
                            &reply(m.k, m.t, Some(a), p, extra),
                            Some((m.k, crate::trace::Mark::EstimateSent)),
                        );
                        self.base.send_checkpoint(m.k, snapshot);
                        self.base.advance();
                    }
                    Err(_) => {
                        let _ = self.base.tx.send(PeerEvent::Failed(format!(
                            "the estimator panicked at step {}",
                            m.k
                        )));
                    }
                }
            }
        }
    }
}

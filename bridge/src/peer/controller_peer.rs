//! The controller's side of a step: r_k and x̂_k in (either order), u_k out (or the reason it cannot
//! be sent); parameter queries; resets acknowledged.

use super::*;

impl<F: ControllerFactory> ControllerCore<F> {
    /// As [`super::EstimatorCore::resume`], for the controller.
    pub(super) fn resume(&mut self, h: &crate::handover::Handover) -> Result<(), String> {
        if !self.base.setup.schedule.is_sequential() {
            // The held x̂ is not in the handover's inputs; the coordinator never offers one.
            return Err("a Jacobi run is not handed over".into());
        }
        let state = h.check(Role::Controller)?;
        if let Some(bytes) = state {
            self.component.restore(&bytes).map_err(|e| error_chain(&e))?;
        }
        for i in &h.inputs {
            let (Some(sp), Some(x)) = (i.setpoint, i.estimate) else {
                unreachable!("checked by Handover::check")
            };
            let state = State {
                x: StateVector::from_column_slice(&x),
            };
            let comp = &mut self.component;
            catch_unwind(AssertUnwindSafe(|| {
                if let Some([mass, roll_bias]) = i.parameters {
                    comp.adapt(&component::ParameterEstimate { mass, roll_bias });
                }
                comp.control(i.k, i.t, &sp, &state)
            }))
            .map_err(|_| format!("the controller panicked replaying step {}", i.k))?;
        }
        self.base.resume_at(h.next);
        Ok(())
    }

    /// A `pida/<run>/params` query: describe, or set (kept for the next reset).
    pub(super) fn on_params(&mut self, bytes: &[u8]) -> Result<Vec<u8>, String> {
        let req: ParamsRequest =
            decode_in(bytes, &self.base.run, &self.base.nonce).map_err(|e| format!("refused: {e}"))?;
        if req.op == ParamsOp::Set {
            self.factory.set_parameters(&req.values)?;
        }
        let reply = ParamsReply {
            v: VERSION,
            run: self.base.run.clone(),
            params: self.factory.parameters(),
        };
        encode(&reply).map_err(|e| format!("encoding: {e}"))
    }

    pub(super) fn on_reference(&mut self, bytes: &[u8]) {
        if self.base.ended {
            return;
        }
        let m: ReferenceMsg = match decode_in(bytes, &self.base.run, &self.base.nonce) {
            Ok(m) => m,
            Err(r) => return self.base.rejected.count(&r),
        };
        match m.kind {
            // A keep-alive while the run waits for a replacement of another peer.
            Kind::Probe => self.base.alive(),
            Kind::End => {
                // Done: nothing more is answered (a successor may take the role at once, and a
                // probe answered from here would vouch for a route to a peer that is leaving).
                self.base.ended = true;
                let _ = self.base.tx.send(PeerEvent::End);
            }
            Kind::Reset => match self.factory.build(&self.base.setup) {
                Ok(c) => {
                    self.component = c;
                    self.reference = None;
                    self.estimate = None;
                    self.held = super::believed_start(&self.base.setup);
                    self.base.reset();
                    // The acknowledgement: x̂ comes from another peer, so the probe through the
                    // chain cannot tell whether this reset on `r` was taken.
                    send(
                        &self.base.out,
                        &ControlMsg::bare(&self.base.run, &self.base.nonce, Kind::Reset, 0, 0.0),
                        &self.base.tx,
                    );
                }
                Err(e) => {
                    let _ = self
                        .base
                        .tx
                        .send(PeerEvent::Failed(format!("rebuilding the controller: {e}")));
                }
            },
            Kind::Step => {
                if m.k != self.base.expected || self.reference.is_some() {
                    return self.base.rejected.count(&Reject::Stale {
                        got: m.k,
                        expected: self.base.expected,
                    });
                }
                let Some(sp) = m.setpoint else {
                    return self
                        .base
                        .rejected
                        .count(&Reject::Malformed(format!("step {} without its setpoint", m.k)));
                };
                self.reference = Some((m.t, sp));
                self.fire();
            }
        }
    }

    pub(super) fn on_estimate(&mut self, bytes: &[u8]) {
        if self.base.ended {
            return;
        }
        let arrived = crate::trace::enabled().then(crate::trace::now_ns);
        let m: EstimateMsg = match decode_in(bytes, &self.base.run, &self.base.nonce) {
            Ok(m) => m,
            Err(r) => return self.base.rejected.count(&r),
        };
        if let (Some(ns), Kind::Step) = (arrived, m.kind) {
            crate::trace::mark_at(m.k, crate::trace::Mark::EstimateReceived, ns);
        }
        match m.kind {
            Kind::Probe => {
                self.base.alive();
                send(
                    &self.base.out,
                    &ControlMsg::bare(&self.base.run, &self.base.nonce, Kind::Probe, m.k, m.t),
                    &self.base.tx,
                )
            }
            Kind::End | Kind::Reset => {}
            Kind::Step => {
                if m.k != self.base.expected || self.estimate.is_some() {
                    return self.base.rejected.count(&Reject::Stale {
                        got: m.k,
                        expected: self.base.expected,
                    });
                }
                let Some(x) = m.estimate else {
                    return self
                        .base
                        .rejected
                        .count(&Reject::Malformed(format!("step {} without its estimate", m.k)));
                };
                self.estimate = Some((x, m.parameters));
                self.fire();
            }
        }
    }

    /// Steps once both inputs of the awaited step are in (they arrive in either order).
    pub(super) fn fire(&mut self) {
        let (Some((t, sp)), Some(fresh)) = (self.reference, self.estimate) else {
            return;
        };
        // Jacobi: decide on the last step's x̂, and keep this one for the next.
        let (x, parameters) = match self.base.setup.schedule {
            component::Schedule::Sequential => fresh,
            component::Schedule::Jacobi => std::mem::replace(&mut self.held, fresh),
        };
        let k = self.base.expected;
        let state = State {
            x: StateVector::from_column_slice(&x),
        };
        let comp = &mut self.component;
        let due = self.base.checkpoint_due(k);
        let started = Instant::now();
        let result = catch_unwind(AssertUnwindSafe(|| {
            let snapshot = if due { comp.snapshot() } else { None };
            if let Some([mass, roll_bias]) = parameters {
                comp.adapt(&component::ParameterEstimate { mass, roll_bias });
            }
            let d = comp.control(k, t, &sp, &state);
            (d, snapshot, comp.fault())
        }));
        self.base.busy += started.elapsed();
        match result {
            Ok((d, snapshot, fault)) => {
                let record_bad = d.command.as_ref().and_then(|c| {
                    crate::protocol::first_non_finite(&c.wrench).or_else(|| {
                        crate::protocol::first_non_finite(&c.attitude_ref).map(|(i, v)| (i + 4, v))
                    })
                });
                let failed = fault.map(|why| format!("the controller failed at step {k}: {why}"));
                let bad = failed
                    .or_else(|| {
                        crate::protocol::first_non_finite(&d.thrust)
                            .map(|(i, v)| format!("non-finite value in u_{k} (thrust {i} = {v})"))
                    })
                    .or_else(|| {
                        record_bad.map(|(i, v)| {
                            format!("non-finite value in the command record of step {k} (element {i} = {v})")
                        })
                    });
                if let Some(why) = bad {
                    // JSON has no NaN: say so to the coordinator instead of sending a null.
                    let mut msg = ControlMsg::bare(&self.base.run, &self.base.nonce, Kind::Step, k, t);
                    msg.error = Some(why.clone());
                    self.base.send_step(&msg);
                    let _ = self.base.tx.send(PeerEvent::Failed(why));
                    return;
                }
                let msg = ControlMsg {
                    v: VERSION,
                    run: self.base.run.clone(),
                    nonce: self.base.nonce.clone(),
                    kind: Kind::Step,
                    k,
                    t,
                    thrust: Some(d.thrust),
                    command: d.command,
                    error: None,
                };
                self.base
                    .send_step_marked(&msg, Some((k, crate::trace::Mark::ControlSent)));
                self.base.send_checkpoint(k, snapshot);
                self.reference = None;
                self.estimate = None;
                self.base.advance();
            }
            Err(_) => {
                let _ = self
                    .base
                    .tx
                    .send(PeerEvent::Failed(format!("the controller panicked at step {k}")));
            }
        }
    }
}

//! Planned swaps (a scenario's `swap = [...]`): at the first step with t ≥ `at` the controller's
//! role goes to a standby peer (joined with `"standby": true`, its join answered only now): the old
//! controller is told to leave (`end` on `r`, which only the controller reads), the standby is
//! welcomed with a handover (the old one's checkpoint and the inputs since when both run the same
//! controller, a fresh start otherwise), the chain is probed, and step k goes out as usual.

use super::*;
use crate::handover::{Handover, HandoverRecord};

impl Lockstep<'_> {
    /// A standby's join: kept until a swap to what it runs (or refused: no swap is left, or it
    /// does not speak the run's encoding).
    pub(super) fn standby_joined(&mut self, j: Join, q: zenoh::query::Query) {
        // `pida swap`: the standby asks for its own swap (a past time: at the next step).
        let asked = j.swap_at.map(|at| {
            let imp = j.implementation.as_deref().unwrap_or(&self.setup_controller);
            (at, imp.parse::<controller::ControllerKind>())
        });
        let refuse = if self.encoding != Encoding::Json && !j.encodings.contains(&self.encoding) {
            Some(format!(
                "run `{}` sends its steps in the {} encoding, which standby `{}` does not offer",
                self.run,
                self.encoding.name(),
                j.name
            ))
        } else {
            match asked {
                Some((at, _)) if !at.is_finite() => {
                    Some(format!("standby `{}` asks for a swap at t = {at} s", j.name))
                }
                Some((_, Err(e))) => Some(format!("standby `{}`: {e}", j.name)),
                Some((at, Ok(kind))) => {
                    let i = self
                        .swaps
                        .iter()
                        .position(|(a, _)| *a > at)
                        .unwrap_or(self.swaps.len());
                    self.swaps.insert(i, (at, kind));
                    None
                }
                None if self.swaps.is_empty() => Some(format!(
                    "run `{}` has no planned swap left; refused standby `{}`",
                    self.run, j.name
                )),
                None => None,
            }
        };
        if let Some(why) = refuse {
            if let Ok(mut g) = self.joins.lock() {
                g.refused.push(why.clone());
            }
            let _ = q.reply_err(why).wait();
            return;
        }
        tracing::info!("standby {} `{}` waits for its swap", j.role, j.name);
        self.standby.push((j, q));
    }

    /// Makes the planned swaps due at step k, before its inputs go out.
    pub(super) fn planned_swaps(&mut self, k: u64, t: f64, setup: &Setup) -> Result<(), BridgeError> {
        while let Some(&(at, kind)) = self.swaps.front() {
            if t < at {
                break;
            }
            self.swaps.pop_front();
            self.swap_controller(k, t, kind, setup)?;
        }
        Ok(())
    }

    /// Waits for the next event up to `POLL`, keeping the peers alive meanwhile; handles what needs
    /// no decision here and returns the rest.
    fn wait_swap_event(
        &mut self,
        k: u64,
        t: f64,
        last_keep_alive: &mut Instant,
    ) -> Result<Option<Event>, BridgeError> {
        if last_keep_alive.elapsed() > Duration::from_millis(500) {
            *last_keep_alive = Instant::now();
            publish(
                &self.pub_r,
                &ReferenceMsg::bare(&self.run, &self.nonce, Kind::Probe, 0, 0.0),
            )?;
            publish(
                &self.pub_y,
                &MeasurementMsg::bare(&self.run, &self.nonce, Kind::Probe, 0, 0.0),
            )?;
        }
        self.check_cancel(k, t)?;
        let ev = match self.next_event(POLL, true) {
            Ok(ev) => ev,
            Err(RecvTimeoutError::Timeout) => return Ok(None),
            Err(RecvTimeoutError::Disconnected) => {
                return Err(BridgeError::Zenoh("the session's callbacks went away".into()));
            }
        };
        let (run, nonce) = (self.run.clone(), self.nonce.clone());
        match ev {
            Event::Standby(j, q) => self.standby_joined(j, q),
            Event::Joined(role, name, snapshots, imp) => self.joined(role, name, snapshots, imp),
            Event::Checkpoint(b) => self.on_checkpoint(&b, k),
            // Nothing is awaited: late copies and the keep-alives' probe answers.
            Event::Estimate(b) => {
                if let Err(r) = accept::<EstimateMsg>(&b, &run, &nonce, u64::MAX, true) {
                    self.rejected.count(&r);
                }
            }
            Event::Control(b) => {
                if let Err(r) = accept::<ControlMsg>(&b, &run, &nonce, u64::MAX, true) {
                    self.rejected.count(&r);
                }
            }
            Event::Episode(q) => {
                let _ = q.reply_err("the run is swapping a peer").wait();
            }
            Event::Matching | Event::Alive(_, true) => {}
            other @ Event::Alive(_, false) => return Ok(Some(other)),
        }
        Ok(None)
    }

    fn swap_controller(
        &mut self,
        k: u64,
        t: f64,
        kind: controller::ControllerKind,
        setup: &Setup,
    ) -> Result<(), BridgeError> {
        let role = Role::Controller;
        let started = Instant::now();
        let old = self.names.get(&role).cloned().unwrap_or_default();
        let abort = |why: String| BridgeError::Aborted {
            role,
            name: old.clone(),
            k,
            t,
            why,
        };
        let mut keep_alive = Instant::now();
        // A standby of the controller the scenario names.
        let deadline = started + self.grace.max(self.timeout);
        let chosen = loop {
            let setup_controller = &self.setup_controller;
            if let Some(i) = self
                .standby
                .iter()
                .position(|(j, _)| j.implementation.as_deref().unwrap_or(setup_controller) == kind.name())
            {
                break self.standby.remove(i);
            }
            if Instant::now() > deadline {
                return Err(abort(format!(
                    "the scenario swaps the controller to {0} at t = {t} s, but no standby (`pida peer controller \
                     --standby --controller {0}`) joined within {1:?}",
                    kind.name(),
                    self.grace.max(self.timeout)
                )));
            }
            if let Some(Event::Alive(r, false)) = self.wait_swap_event(k, t, &mut keep_alive)?
                && self.watched(&r, false).is_some()
            {
                return Err(abort(format!("the {r} left while the run waited for a standby")));
            }
        };
        let (j, q) = chosen;
        let old_imp = self
            .implementations
            .get(&role)
            .cloned()
            .unwrap_or_else(|| self.setup_controller.clone());
        let handover = match self.held.get(&role) {
            Some(h) if old_imp == kind.name() && j.snapshots => h.handover(k),
            _ => Handover::fresh(k),
        };
        // The old controller leaves (`end` on r reaches only the controller).
        publish(
            &self.pub_r,
            &ReferenceMsg::bare(&self.run, &self.nonce, Kind::End, k, t),
        )?;
        let until = Instant::now() + self.timeout;
        loop {
            if Instant::now() > until {
                let _ = q.reply_err("the old controller did not leave").wait();
                return Err(abort(format!(
                    "told to leave for the swap, it did not within {:?}",
                    self.timeout
                )));
            }
            if let Some(Event::Alive(r, false)) = self.wait_swap_event(k, t, &mut keep_alive)? {
                if r == role.name() {
                    break;
                }
                if self.watched(&r, false).is_some() {
                    return Err(abort(format!("the {r} left during the swap")));
                }
            }
        }
        if let Ok(mut g) = self.joins.lock() {
            g.by_role.insert(role, j.name.clone());
        }
        let welcome = Welcome {
            v: VERSION,
            run: self.run.clone(),
            role,
            nonce: self.nonce.clone(),
            encoding: self.encoding,
            setup: setup.clone(),
            handover: Some(handover.clone()),
        };
        q.reply(q.key_expr().clone(), encode_msg(&welcome)?)
            .wait()
            .map_err(zerr("welcoming the standby"))?;
        drop(q);
        self.joined(role, j.name.clone(), j.snapshots, j.implementation.clone());
        self.implementations.insert(role, kind.name().to_owned());
        // The new token (the old one's removal was seen: a token now is the standby's, declared
        // after its subscribers), then the chain through it.
        let until = Instant::now() + self.startup_timeout;
        loop {
            if Instant::now() > until {
                return Err(abort(format!(
                    "standby `{}` was welcomed but never became ready",
                    j.name
                )));
            }
            match self.next_event(POLL, false) {
                Ok(Event::Alive(r, true)) if r == role.name() => break,
                Ok(Event::Alive(r, false)) if self.watched(&r, false).is_some() => {
                    return Err(abort(format!("the {r} left during the swap")));
                }
                Ok(Event::Standby(j, q)) => self.standby_joined(j, q),
                Ok(Event::Joined(r, n, s, i)) => self.joined(r, n, s, i),
                Ok(Event::Checkpoint(b)) => self.on_checkpoint(&b, k),
                Ok(_) | Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(BridgeError::Zenoh("the session's callbacks went away".into()));
                }
            }
        }
        if !handover.with_state {
            // The new controller's memory starts afresh at k: nothing held continues it.
            if let Some(h) = self.held.get_mut(&role) {
                h.lost = true;
                h.checkpoint = None;
                h.inputs.clear();
            }
        }
        let mut pending = Vec::new();
        self.probe(Instant::now() + self.startup_timeout, &mut pending)?;
        for q in pending {
            let _ = q.reply_err("not in episode mode").wait();
        }
        let rec = HandoverRecord {
            role,
            k,
            t,
            old,
            new: j.name,
            with_state: handover.with_state,
            replayed: handover.inputs.len(),
            pause_s: started.elapsed().as_secs_f64(),
            resumed_unix_s: crate::handover::unix_now(),
            planned: true,
        };
        tracing::info!("{}", rec.line());
        self.handovers.push(rec);
        Ok(())
    }
}

//! A peer replaced mid-run: the plant held at the awaited step, the role posted vacant with what a
//! replacement needs ([`crate::handover`]), the replacement probed through the chain, the awaited
//! step's inputs sent again, and the run goes on.

use super::stepping::Awaited;
use super::*;
use crate::handover::{CheckpointMsg, HandoverRecord, MAX_STATE};

/// One role without its peer.
struct Vacancy {
    role: Role,
    old: String,
    /// The step the replacement answers first.
    next: u64,
    /// Posted at the join desk (a controller that answered u_k before x̂_k reached us waits for
    /// x̂_k, which its replay needs).
    posted: Option<crate::handover::Handover>,
    /// The replacement: its name and when it joined.
    joined: Option<(String, Instant)>,
    alive: bool,
}

/// How often the survivors hear a keep-alive probe while the run waits (their silence limit is the
/// per-step time-out, 5 s by default).
const KEEP_ALIVE: Duration = Duration::from_millis(500);

impl Lockstep<'_> {
    /// A checkpoint from a peer of this session, kept for its role (refusals counted).
    pub(super) fn on_checkpoint(&mut self, bytes: &[u8], awaited: u64) {
        let m: CheckpointMsg = match decode_in(bytes, &self.run, &self.nonce) {
            Ok(m) => m,
            Err(r) => return self.rejected.count(&r),
        };
        if m.state.len() > MAX_STATE / 3 * 4 + 4 {
            return self.rejected.count(&Reject::Malformed(format!(
                "a checkpoint of {} characters",
                m.state.len()
            )));
        }
        let Some(h) = self.held.get_mut(&m.role) else {
            return self.rejected.count(&Reject::Malformed(format!(
                "a checkpoint for role {} of no peer",
                m.role
            )));
        };
        if let Err(why) = h.checkpoint(m.k, m.state, awaited) {
            self.rejected.count(&Reject::Malformed(why));
        }
    }

    /// The peer of `role` died while step `aw.k` was awaited: waits up to the grace period for a
    /// replacement of it (and of any other peer that dies meanwhile), hands it over, and returns
    /// when the run can go on; else the abort, naming the role.
    pub(super) fn replace(
        &mut self,
        role: Role,
        aw: &mut Awaited,
        on_message: &mut impl FnMut(u64, Channel, &[u8]),
    ) -> Result<(), BridgeError> {
        let seen = Instant::now();
        let deadline = seen + self.grace;
        let mut vacant: Vec<Vacancy> = Vec::new();
        self.vacate(role, aw, &mut vacant);
        let mut last_keep_alive = Instant::now();
        let mut probe: Option<(u64, Instant)> = None;
        let mut probes = 0u64;
        loop {
            self.post(aw, &mut vacant);
            let ready = |v: &Vacancy| v.alive && v.joined.is_some();
            if vacant.iter().all(ready) && probe.is_none() {
                probes += 1;
                probe = Some((probes, Instant::now()));
                publish(
                    &self.pub_y,
                    &MeasurementMsg::bare(&self.run, &self.nonce, Kind::Probe, probes, 0.0),
                )?;
            }
            let now = Instant::now();
            if now > deadline {
                let v = vacant.iter().find(|v| !ready(v)).unwrap_or(&vacant[0]);
                return Err(BridgeError::Aborted {
                    role: v.role,
                    name: v.old.clone(),
                    k: aw.k,
                    t: aw.t,
                    why: match &v.joined {
                        None => format!(
                            "its liveliness token went away and no replacement joined within the grace period ({:?})",
                            self.grace
                        ),
                        Some((name, _)) => format!(
                            "its liveliness token went away; replacement `{name}` joined but the chain did not \
                             answer a probe within the grace period ({:?})",
                            self.grace
                        ),
                    },
                });
            }
            if now.duration_since(last_keep_alive) > KEEP_ALIVE {
                last_keep_alive = now;
                publish(
                    &self.pub_r,
                    &ReferenceMsg::bare(&self.run, &self.nonce, Kind::Probe, 0, 0.0),
                )?;
                if probe.is_none() {
                    publish(
                        &self.pub_y,
                        &MeasurementMsg::bare(&self.run, &self.nonce, Kind::Probe, 0, 0.0),
                    )?;
                }
            }
            // A probe not back within 100 ms is sent again (the estimator may not know the new
            // controller yet).
            if probe.is_some_and(|(_, at)| at.elapsed() > Duration::from_millis(100)) {
                probe = None;
            }
            // A replacement that joined but never became ready (its restore failed, it died):
            // the role is posted again.
            for v in vacant.iter_mut() {
                if let Some((name, at)) = &v.joined
                    && !v.alive
                    && at.elapsed() > self.timeout
                {
                    tracing::warn!(
                        "replacement `{name}` for the {} never became ready: role posted again",
                        v.role
                    );
                    if let Ok(mut g) = self.joins.lock() {
                        g.refused.push(format!(
                            "replacement `{name}` for the {} joined but never became ready within {:?}",
                            v.role, self.timeout
                        ));
                    }
                    v.joined = None;
                    v.alive = false;
                    v.posted = None;
                }
            }
            self.check_cancel(aw.k, aw.t)?;
            let ev = match self.next_event(POLL, true) {
                Ok(ev) => ev,
                Err(RecvTimeoutError::Timeout) => continue,
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(BridgeError::Zenoh("the session's callbacks went away".into()));
                }
            };
            // A probe answer through the whole chain: every route is there again.
            if let Event::Control(b) = &ev
                && let Ok(m) = decode_in::<ControlMsg>(b, &self.run, &self.nonce)
                && m.kind == Kind::Probe
            {
                if probe.is_some_and(|(n, _)| n == m.k)
                    && vacant.iter().all(|v| v.alive && v.joined.is_some())
                {
                    break;
                }
                continue;
            }
            match self.take(ev, aw, on_message)? {
                None => {}
                Some(Event::Alive(r, up)) => {
                    let Some(r) = self.watched(&r, false) else {
                        continue;
                    };
                    if let Some(v) = vacant.iter_mut().find(|v| v.role == r) {
                        if up {
                            v.alive = true;
                        } else if v.joined.is_some() {
                            // The replacement died too: post the role again.
                            v.alive = false;
                            v.joined = None;
                            v.posted = None;
                        }
                    } else if !up {
                        self.vacate(r, aw, &mut vacant);
                    }
                }
                Some(Event::Episode(q)) => {
                    let _ = q.reply_err("the run is waiting for a replacement peer").wait();
                }
                Some(_) => {}
            }
            // Joins are seen through `take` (names); match them to the vacancies.
            for v in vacant
                .iter_mut()
                .filter(|v| v.joined.is_none() && v.posted.is_some())
            {
                let taken = self
                    .joins
                    .lock()
                    .ok()
                    .and_then(|g| (!g.vacant.contains_key(&v.role)).then(|| g.by_role.get(&v.role).cloned()))
                    .flatten();
                if let Some(name) = taken {
                    v.joined = Some((name, Instant::now()));
                }
            }
        }
        self.resume(aw, vacant, seen)
    }

    /// The replacements are in: sends the awaited step again to those that answer it and records
    /// each handover (`seen`: when the first peer was found dead).
    fn resume(&mut self, aw: &Awaited, vacant: Vec<Vacancy>, seen: Instant) -> Result<(), BridgeError> {
        // The awaited step again, for the replacements that answer it (their handover's `next`):
        // decided by what had arrived when the role was posted, not by what came since (the dead
        // peer's last answer may have been queued behind its departure; sent again, it is
        // recomputed to the same bits and its copy refused as stale).
        let (k, t) = (aw.k, aw.t);
        let answers_k = |v: &Vacancy| v.posted.as_ref().is_some_and(|h| h.next == k);
        for v in &vacant {
            match v.role {
                Role::Estimator if answers_k(v) => {
                    let y = self.encode_step(&MeasurementMsg {
                        v: VERSION,
                        run: self.run.clone(),
                        nonce: self.nonce.clone(),
                        kind: Kind::Step,
                        k,
                        t,
                        measurement: Some(aw.measurement),
                        applied_thrust: Some(aw.applied),
                    })?;
                    put(&self.pub_y, y)?;
                }
                Role::Controller if answers_k(v) => {
                    let r = self.encode_step(&ReferenceMsg {
                        v: VERSION,
                        run: self.run.clone(),
                        nonce: self.nonce.clone(),
                        kind: Kind::Step,
                        k,
                        t,
                        setpoint: Some(aw.setpoint),
                    })?;
                    put(&self.pub_r, r)?;
                    if let Some(x) = &aw.x_bytes {
                        // Only to other sessions: ours would take it as a duplicate x̂.
                        let p = self
                            .session
                            .declare_publisher(self.keys.estimate.clone())
                            .congestion_control(CongestionControl::Block)
                            .express(true)
                            .allowed_destination(zenoh::sample::Locality::Remote)
                            .wait()
                            .map_err(zerr("declaring the x̂ re-sender"))?;
                        p.put(x.clone()).wait().map_err(zerr("re-sending x̂"))?;
                    }
                }
                _ => {}
            }
        }
        let pause = seen.elapsed().as_secs_f64();
        for v in vacant {
            let h = v
                .posted
                .unwrap_or_else(|| crate::handover::Handover::fresh(v.next));
            let rec = HandoverRecord {
                role: v.role,
                k: h.next,
                t: h.next as f64 * self.period(aw),
                old: v.old,
                new: v.joined.map(|(n, _)| n).unwrap_or_default(),
                with_state: h.with_state,
                replayed: h.inputs.len(),
                pause_s: pause,
                resumed_unix_s: crate::handover::unix_now(),
                planned: false,
            };
            tracing::info!("{}", rec.line());
            self.handovers.push(rec);
        }
        Ok(())
    }

    /// The control period, from the awaited step (t_k = k·h).
    fn period(&self, aw: &Awaited) -> f64 {
        if aw.k == 0 { 0.0 } else { aw.t / aw.k as f64 }
    }

    /// Marks `role` vacant (its peer died while step `aw.k` was awaited).
    fn vacate(&mut self, role: Role, aw: &Awaited, vacant: &mut Vec<Vacancy>) {
        let answered = match role {
            Role::Estimator => aw.estimate.is_some(),
            _ => aw.control.is_some(),
        };
        let old = self.names.get(&role).cloned().unwrap_or_default();
        tracing::warn!(
            "the {role} `{old}` left at step {}: holding the plant up to {:?} for a replacement",
            aw.k,
            self.grace
        );
        vacant.push(Vacancy {
            role,
            old,
            next: aw.k + u64::from(answered),
            posted: None,
            joined: None,
            alive: false,
        });
    }

    /// Posts each vacancy whose handover is complete at the join desk.
    fn post(&mut self, aw: &Awaited, vacant: &mut [Vacancy]) {
        for v in vacant.iter_mut().filter(|v| v.posted.is_none()) {
            // A controller that answered step k replays x̂_k: wait until it is in.
            if v.role == Role::Controller && v.next > aw.k && aw.estimate.is_none() {
                continue;
            }
            let h = self.held.get(&v.role).map_or_else(
                || crate::handover::Handover::fresh(v.next),
                |h| h.handover(v.next),
            );
            // One lock: no join can slip in between with the role free and no handover posted.
            if let Ok(mut g) = self.joins.lock() {
                g.by_role.remove(&v.role);
                g.vacant.insert(v.role, h.clone());
            }
            v.posted = Some(h);
        }
    }
}

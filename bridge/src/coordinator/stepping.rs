//! The run's phases once the peers are there: the probe through the chain, a reset's acknowledgement,
//! and the steps 0..=N of one episode (the only one outside episode mode).

use super::*;
use crate::protocol::Channel;

/// The step being completed: what was sent for it and what came back so far.
pub(super) struct Awaited {
    pub(super) k: u64,
    pub(super) t: f64,
    pub(super) setpoint: controller::Setpoint,
    pub(super) measurement: Measurement,
    pub(super) applied: [f64; 4],
    pub(super) estimate: Option<[f64; 12]>,
    pub(super) parameters: Option<[f64; 2]>,
    /// σ of x̂_k and the estimator's health, when it states them.
    pub(super) sigma: Option<[f64; 12]>,
    pub(super) health: Option<component::Health>,
    pub(super) control: Option<ControlMsg>,
    /// x̂_k as it came (re-sent to a controller that replaces a dead one).
    pub(super) x_bytes: Option<Vec<u8>>,
    /// A dead peer may be replaced (not in episode mode, a grace period set): inputs are kept.
    pub(super) continuable: bool,
}

impl Awaited {
    /// The estimator's inputs of this step, as a replacement replays them.
    pub(super) fn estimator_input(&self) -> crate::handover::ReplayInput {
        crate::handover::ReplayInput {
            k: self.k,
            t: self.t,
            measurement: Some(self.measurement),
            applied_thrust: Some(self.applied),
            setpoint: None,
            estimate: None,
            parameters: None,
        }
    }

    /// The controller's inputs of this step (once x̂_k is in).
    pub(super) fn controller_input(&self) -> Option<crate::handover::ReplayInput> {
        Some(crate::handover::ReplayInput {
            k: self.k,
            t: self.t,
            measurement: None,
            applied_thrust: None,
            setpoint: Some(self.setpoint),
            estimate: Some(self.estimate?),
            parameters: self.parameters,
        })
    }
}

impl Lockstep<'_> {
    /// Keeps a role's input for a replacement.
    pub(super) fn hold(&mut self, role: Role, input: crate::handover::ReplayInput) {
        if let Some(h) = self.held.get_mut(&role) {
            h.push(input);
        }
    }

    /// Handles what completes step `aw.k` (x̂, u), a checkpoint or a join; returns any other event.
    pub(super) fn take(
        &mut self,
        ev: Event,
        aw: &mut Awaited,
        on_message: &mut impl FnMut(u64, Channel, &[u8]),
    ) -> Result<Option<Event>, BridgeError> {
        let (k, t) = (aw.k, aw.t);
        match ev {
            Event::Estimate(b) => {
                match accept::<EstimateMsg>(&b, &self.run, &self.nonce, k, aw.estimate.is_some()) {
                    Ok(Accepted::Step(m)) => {
                        on_message(k, Channel::Estimate, &b);
                        aw.estimate = m.estimate;
                        aw.parameters = m.parameters;
                        aw.sigma = m.sigma;
                        aw.health = m.health;
                        if aw.continuable {
                            if let Some(i) = aw.controller_input() {
                                self.hold(Role::Controller, i);
                            }
                            aw.x_bytes = Some(b);
                        }
                    }
                    Ok(Accepted::Ignored) => {}
                    Ok(Accepted::Failed(why)) => return Err(self.failed(Role::Estimator, k, t, why)),
                    Err(r) => self.rejected.count(&r),
                }
            }
            Event::Control(b) => {
                match accept::<ControlMsg>(&b, &self.run, &self.nonce, k, aw.control.is_some()) {
                    Ok(Accepted::Step(m)) => {
                        crate::trace::control_taken(k);
                        on_message(k, Channel::Control, &b);
                        aw.control = Some(m);
                    }
                    Ok(Accepted::Ignored) => {}
                    Ok(Accepted::Failed(why)) => return Err(self.failed(Role::Controller, k, t, why)),
                    Err(r) => self.rejected.count(&r),
                }
            }
            Event::Checkpoint(b) => {
                if aw.continuable {
                    self.on_checkpoint(&b, k);
                }
            }
            Event::Joined(role, name, snapshots, imp) => self.joined(role, name, snapshots, imp),
            Event::Standby(j, q) => self.standby_joined(j, q),
            other => return Ok(Some(other)),
        }
        Ok(None)
    }

    /// A step message in the run's encoding.
    pub(super) fn encode_step<T: serde::Serialize + crate::binary::Binary>(
        &self,
        msg: &T,
    ) -> Result<Vec<u8>, BridgeError> {
        crate::protocol::encode_step(msg, self.encoding).map_err(BridgeError::Encode)
    }

    /// An error if the owner asked the run to stop, at step `k`.
    pub(super) fn check_cancel(&self, k: u64, t: f64) -> Result<(), BridgeError> {
        if self.cancel.load(std::sync::atomic::Ordering::Acquire) {
            Err(BridgeError::Interrupted { k, t })
        } else {
            Ok(())
        }
    }

    /// Probes the chain until one probe comes back through the controller: matching status says our
    /// own publishers are matched, but not that the estimator already knows the controller.
    pub(super) fn probe(
        &mut self,
        deadline: Instant,
        pending: &mut Vec<zenoh::query::Query>,
    ) -> Result<(), BridgeError> {
        let run = self.run.clone();
        let mut n = 0u64;
        loop {
            if Instant::now() > deadline {
                return Err(BridgeError::Startup(format!(
                    "run `{run}`: both peers joined, but no probe came back through estimator and controller \
                     within {:?}: the estimator's x̂ never reached the controller. Peers talk to each other \
                     directly: each needs a listen endpoint the others can reach (--listen){}",
                    self.startup_timeout,
                    crate::net::refusals_since_start()
                )));
            }
            self.check_cancel(0, 0.0)?;
            n += 1;
            publish(
                &self.pub_y,
                &MeasurementMsg::bare(&run, &self.nonce, Kind::Probe, n, 0.0),
            )?;
            let until = Instant::now() + Duration::from_millis(100);
            while let Some(left) = until.checked_duration_since(Instant::now()) {
                match self.next_event(left, false) {
                    Ok(Event::Control(b)) => {
                        if let Ok(m) = decode_in::<ControlMsg>(&b, &run, &self.nonce)
                            && m.kind == Kind::Probe
                            && m.k == n
                        {
                            return Ok(());
                        }
                    }
                    Ok(Event::Alive(role, false)) if REQUIRED.iter().any(|r| r.name() == role) => {
                        return Err(BridgeError::Startup(format!("the {role} left before step 0")));
                    }
                    Ok(Event::Episode(q)) => pending.push(q),
                    Ok(Event::Joined(role, name, snapshots, imp)) => self.joined(role, name, snapshots, imp),
                    Ok(Event::Standby(j, q)) => self.standby_joined(j, q),
                    // x̂ probe answers (the controller passes them on as u), and events that change nothing here.
                    Ok(Event::Estimate(_) | Event::Alive(..) | Event::Matching | Event::Checkpoint(_)) => {}
                    Err(_) => break,
                }
            }
        }
    }

    /// Waits for the controller's acknowledgement of a reset.
    pub(super) fn reset_ack(
        &mut self,
        deadline: Instant,
        pending: &mut Vec<zenoh::query::Query>,
    ) -> Result<(), BridgeError> {
        let run = self.run.clone();
        loop {
            self.check_cancel(0, 0.0)?;
            let left = deadline.saturating_duration_since(Instant::now());
            match self.next_event(left.min(POLL), false) {
                Err(RecvTimeoutError::Timeout) if !left.is_zero() => {}
                Ok(Event::Control(b)) => match decode_in::<ControlMsg>(&b, &run, &self.nonce) {
                    Ok(m) if m.kind == Kind::Reset => return Ok(()),
                    Ok(m) if m.kind == Kind::Probe => {}
                    Ok(m) => self.rejected.count(&Reject::Stale {
                        got: m.k,
                        expected: 0,
                    }),
                    Err(r) => self.rejected.count(&r),
                },
                Ok(Event::Alive(role, false)) if REQUIRED.iter().any(|r| r.name() == role) => {
                    return Err(BridgeError::Startup(format!("the {role} left at a reset")));
                }
                Ok(Event::Episode(q)) => pending.push(q),
                Ok(Event::Joined(role, name, snapshots, imp)) => self.joined(role, name, snapshots, imp),
                Ok(Event::Standby(j, q)) => self.standby_joined(j, q),
                // The estimator's answer to the reset is its next probe answer; copies are harmless.
                Ok(Event::Estimate(_) | Event::Alive(..) | Event::Matching | Event::Checkpoint(_)) => {}
                Err(_) => {
                    return Err(BridgeError::Aborted {
                        role: Role::Controller,
                        name: self.names.get(&Role::Controller).cloned().unwrap_or_default(),
                        k: 0,
                        t: 0.0,
                        why: format!(
                            "no acknowledgement of the reset within {:?} (a controller for episode mode answers                              `reset` on r with `reset` on u)",
                            self.timeout
                        ),
                    });
                }
            }
        }
    }

    /// Steps 0..=N of one episode (the only one outside episode mode).
    pub(super) fn steps(
        &mut self,
        hosted: &mut PlantPort<'_>,
        setup: &Setup,
        episode: Option<u64>,
        on_sample: &mut impl FnMut(&Sample),
        on_message: &mut impl FnMut(u64, Channel, &[u8]),
    ) -> Result<(u64, Outcome), BridgeError> {
        let h = setup.period;
        let n_steps = setup.steps;
        let mut samples = 0u64;
        let jacobi = !setup.schedule.is_sequential();
        // Jacobi: what acts at step k is what the components answered at k − 1 (held here; the
        // controller peer holds its x̂ itself), and the plant steps on a clock of whole nanoseconds,
        // as sim's Jacobi episode and libcosim do.
        let mut held = jacobi.then(|| Held::start(setup));
        let ns = (h * 1e9).round().max(1.0) as u64;
        let at = |k: u64| (k * ns) as f64 / 1e9;
        for k in 0..=n_steps {
            let t = k as f64 * h;
            self.check_cancel(k, t)?;
            if episode.is_none() {
                self.planned_swaps(k, t, setup)?;
            }
            let out = hosted.read()?;
            let setpoint = setup.scenario.reference.setpoint(t, &setup.scenario.initial);
            self.send_inputs(k, t, setpoint, &out, on_message)?;
            let mut aw = Awaited {
                k,
                t,
                setpoint,
                measurement: out.measurement,
                applied: out.applied,
                estimate: None,
                parameters: None,
                sigma: None,
                health: None,
                control: None,
                x_bytes: None,
                // A replacement is handed the inputs since its checkpoint, not the Jacobi hold.
                continuable: episode.is_none() && !self.grace.is_zero() && !jacobi,
            };
            if aw.continuable {
                self.hold(Role::Estimator, aw.estimator_input());
            }
            self.await_answers(&mut aw, episode, on_message)?;
            let (Some(estimate), Some(control)) = (aw.estimate, aw.control.take()) else {
                unreachable!("await_answers returns only with both")
            };
            let fresh = Held {
                estimate,
                parameters: aw.parameters,
                sigma: aw.sigma,
                health: aw.health,
                thrust: control.thrust.unwrap_or(out.applied),
                command: control.command,
            };
            let acting = match held.as_mut() {
                Some(last) => std::mem::replace(last, fresh),
                None => fresh,
            };
            let thrust = acting.thrust;
            let sample = Sample {
                k,
                t,
                setpoint,
                truth: out.truth,
                measurement: out.measurement,
                estimate: State {
                    x: StateVector::from_column_slice(&acting.estimate),
                },
                parameters: acting
                    .parameters
                    .map(|[mass, roll_bias]| component::ParameterEstimate { mass, roll_bias }),
                sigma: acting.sigma,
                health: acting.health,
                command: acting.command,
                thrust,
                disturbance: out.disturbance,
            };
            on_sample(&sample);
            samples += 1;
            // In episode mode always: the tuner scores from it, and must not miss the first records.
            if self.telemetry
                && (episode.is_some() || self.observed.load(std::sync::atomic::Ordering::Acquire))
            {
                self.telemetry_step(&sample, episode)?;
            }
            if k == n_steps {
                break;
            }
            let (t_step, h_step) = if jacobi {
                (at(k), at(k + 1) - at(k))
            } else {
                (t, h)
            };
            if let Some(reason) = hosted.step(thrust, t_step, h_step)? {
                return Ok((samples, Outcome::Stopped { t, reason }));
            }
        }
        Ok((samples, Outcome::Completed))
    }

    /// r_k and y_k (with the thrusts applied over the last period) to the peers, and to the record.
    fn send_inputs(
        &mut self,
        k: u64,
        t: f64,
        setpoint: controller::Setpoint,
        out: &Outputs,
        on_message: &mut impl FnMut(u64, Channel, &[u8]),
    ) -> Result<(), BridgeError> {
        let mut r = ReferenceMsg::bare(&self.run, &self.nonce, Kind::Step, k, t);
        r.setpoint = Some(setpoint);
        let mut y = MeasurementMsg::bare(&self.run, &self.nonce, Kind::Step, k, t);
        y.measurement = Some(out.measurement);
        y.applied_thrust = Some(out.applied);
        let (r_bytes, y_bytes) = (self.encode_step(&r)?, self.encode_step(&y)?);
        on_message(k, Channel::Reference, &r_bytes);
        on_message(k, Channel::Measurement, &y_bytes);
        // y first: it starts the chain (y → estimator → x̂ → controller), and r is needed only
        // when x̂ reaches the controller, which takes it in either order. In the low-latency
        // transport a put is a write on the socket in this thread, so r second takes its write off
        // the step's critical path.
        crate::trace::mark(k, crate::trace::Mark::YSent);
        put(&self.pub_y, y_bytes)?;
        put(&self.pub_r, r_bytes)
    }

    /// Waits for x̂_k and u_k, replacing a peer that dies when the run allows it (`continuable`),
    /// aborting (naming the peer) when one is silent past the time-out or dies otherwise.
    fn await_answers(
        &mut self,
        aw: &mut Awaited,
        episode: Option<u64>,
        on_message: &mut impl FnMut(u64, Channel, &[u8]),
    ) -> Result<(), BridgeError> {
        let (k, t) = (aw.k, aw.t);
        let mut deadline = Instant::now() + self.timeout;
        while aw.estimate.is_none() || aw.control.is_none() {
            let left = deadline.saturating_duration_since(Instant::now());
            // Woken by u; by x̂ only once u is in (one wake-up per step).
            let ev = match self.next_event(left.min(POLL), aw.estimate.is_none() && aw.control.is_some()) {
                Ok(ev) => ev,
                Err(RecvTimeoutError::Timeout) if !left.is_zero() => {
                    self.check_cancel(k, t)?;
                    continue;
                }
                Err(_) => {
                    let (role, what) = if aw.estimate.is_none() {
                        (Role::Estimator, "x̂")
                    } else {
                        (Role::Controller, "u")
                    };
                    return Err(self.failed(role, k, t, format!("no {what} within {:?}", self.timeout)));
                }
            };
            match self.take(ev, aw, on_message)? {
                None => {}
                Some(Event::Alive(role, false)) => {
                    if let Some(r) = self.watched(&role, episode.is_some()) {
                        if !aw.continuable {
                            return Err(self.failed(
                                r,
                                k,
                                t,
                                "its liveliness token went away (the peer died or disconnected)".into(),
                            ));
                        }
                        self.replace(r, aw, on_message)?;
                        deadline = Instant::now() + self.timeout;
                    }
                }
                Some(Event::Episode(q)) => {
                    let _ = q
                        .reply_err(format!("episode running (step {k}): ask again when it ends"))
                        .wait();
                }
                Some(_) => {}
            }
        }
        Ok(())
    }

    /// The telemetry record of a step, for observers (and the tuner in episode mode).
    fn telemetry_step(&self, sample: &Sample, episode: Option<u64>) -> Result<(), BridgeError> {
        let mut m = TelemetryMsg::bare(&self.run, &self.nonce, Kind::Step, sample.k, sample.t);
        m.truth = Some(arr12(&sample.truth));
        m.setpoint = Some(sample.setpoint);
        m.estimate = Some(arr12(&sample.estimate));
        m.thrust = Some(sample.thrust);
        m.disturbance = Some(sample.disturbance);
        m.saturated = sample.command.map(|c| c.saturated);
        m.episode = episode;
        m.measurement = Some(sample.measurement);
        m.command = sample.command;
        m.sigma = sample.sigma;
        m.health = sample.health;
        publish(&self.pub_tel, &m)
    }

    /// The abort when the peer of `role` says (or shows) it cannot answer step k.
    pub(super) fn failed(&self, role: Role, k: u64, t: f64, why: String) -> BridgeError {
        BridgeError::Aborted {
            role,
            name: self.names.get(&role).cloned().unwrap_or_default(),
            k,
            t,
            why,
        }
    }

    /// The role whose departure aborts the run: the estimator and controller always, the tuner in
    /// episode mode.
    pub(super) fn watched(&self, role: &str, episodes: bool) -> Option<Role> {
        REQUIRED
            .iter()
            .copied()
            .chain(episodes.then_some(Role::Tuner))
            .find(|r| r.name() == role)
    }

    /// The telemetry record that closes an episode (or the run).
    pub(super) fn telemetry_end(
        &self,
        k: u64,
        t: f64,
        status: String,
        episode: Option<u64>,
    ) -> Result<(), BridgeError> {
        publish(
            &self.pub_tel,
            &TelemetryMsg {
                v: VERSION,
                run: self.run.clone(),
                nonce: self.nonce.clone(),
                kind: Kind::End,
                k,
                t,
                truth: None,
                setpoint: None,
                estimate: None,
                thrust: None,
                disturbance: None,
                status: Some(status),
                saturated: None,
                episode,
                measurement: None,
                command: None,
                sigma: None,
                health: None,
            },
        )
    }
}

/// What the components answered at one step: under the Jacobi schedule, what acts at the next.
struct Held {
    estimate: [f64; 12],
    parameters: Option<[f64; 2]>,
    sigma: Option<[f64; 12]>,
    health: Option<component::Health>,
    thrust: [f64; 4],
    command: Option<component::CommandRecord>,
}

impl Held {
    /// Before step 0: the believed x₀ and the hover trim of the controller's model (what
    /// `sim::Episode::with_schedule` starts a Jacobi run from).
    fn start(setup: &Setup) -> Self {
        let mut estimate = [0.0; 12];
        estimate.copy_from_slice(setup.scenario.believed_initial_state().x.as_slice());
        Self {
            estimate,
            parameters: None,
            sigma: None,
            health: None,
            thrust: plant::hover_trim(&setup.scenario.model_params()),
            command: None,
        }
    }
}

//! The coordinator: hosts an FMI 2.0 CS FMU, owns simulation time, and drives the estimator and the
//! controller peers in lockstep.
//!
//! Topology (chosen by measurement, see `pida bench lockstep`): a chain. Per step k the coordinator
//! publishes r_k (to the controller) and y_k (to the estimator); the estimator publishes x̂_k, which
//! the controller and the coordinator both take; the controller publishes u_k. The sequential path is
//! three one-way hops (y → x̂ → u), against four for a hub where the coordinator relays x̂.

use std::collections::HashMap;
use std::path::Path;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use fmu::host::{Fmu, Instance};
use plant::{Measurement, State, StateVector};
use sim::Sample;
use zenoh::Session;
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use crate::mapping::Mapping;
use crate::protocol::{
    ControlMsg, EpisodeOp, EpisodeReply, EpisodeRequest, EstimateMsg, Join, Keys, Kind, MeasurementMsg,
    ReferenceMsg, Reject, Rejected, Role, Setup, TelemetryMsg, VERSION, Welcome, check_run_id, decode_in,
    encode, new_nonce,
};
use crate::replies::{Accepted, accept};
use crate::{BridgeError, zerr};

/// Time-outs and identity of a run.
#[derive(Debug, Clone)]
pub struct CoordinatorOptions {
    /// Run id: every key lies under `pida/<run>/`.
    pub run: String,
    /// Longest wait for any reply during the run.
    pub timeout: Duration,
    /// Longest wait for the peers to join before step 0.
    pub startup_timeout: Duration,
    /// Publish a telemetry record per step.
    pub telemetry: bool,
    /// Episode mode: after the start-up, run an episode per request on `pida/<run>/episode`
    /// (FMU state restored, peers reset) until asked to finish; see `docs/protocol.md`.
    pub episodes: bool,
    /// Set by the owner (e.g. on Ctrl-C) to stop the run at the next step or within 50 ms of a wait:
    /// [`BridgeError::Interrupted`], the FMU terminated as on every path.
    pub cancel: Arc<std::sync::atomic::AtomicBool>,
}

impl CoordinatorOptions {
    /// Run `run` with the default time-outs (5 s per reply, 30 s to start).
    pub fn new(run: &str) -> Self {
        Self {
            run: run.to_owned(),
            timeout: Duration::from_secs(5),
            startup_timeout: Duration::from_secs(30),
            telemetry: true,
            episodes: false,
            cancel: Arc::new(std::sync::atomic::AtomicBool::new(false)),
        }
    }
}

/// How a run that did not fail ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunOutcome {
    /// Every step ran.
    Completed,
    /// The FMU refused a step (fmi2Discard); what ran before is kept.
    Stopped {
        /// Time of the refused step, s.
        t: f64,
        /// What the FMU logged.
        reason: String,
    },
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct Report {
    /// The run id.
    pub run: String,
    /// Samples handed to the caller (steps 0..=N when completed).
    pub samples: u64,
    /// How it ended (in episode mode: how the last episode ended).
    pub outcome: RunOutcome,
    /// Episodes run (episode mode; 0 otherwise).
    pub episodes: u64,
    /// Messages refused, by reason.
    pub rejected: Rejected,
    /// The peers that took part: role and name.
    pub peers: Vec<(Role, String)>,
    /// Joins refused (second peer for a role, wrong version, malformed).
    pub refused_joins: Vec<String>,
    /// The hosted FMU's GUID.
    pub guid: String,
    /// Wall time of the stepping (after every peer was ready).
    pub wall: Duration,
}

enum Event {
    Estimate(Vec<u8>),
    Control(Vec<u8>),
    Alive(String, bool),
    Joined(Role, String),
    Matching,
    Episode(zenoh::query::Query),
}

/// The FMU and the value references of the mapped signals.
struct Hosted<'a> {
    inst: Instance<'a>,
    thrust: Vec<u32>,
    /// measurement (10), then truth (12 or 0), applied (4 or 0), disturbance (1 or 0).
    reals: Vec<u32>,
    values: Vec<f64>,
    valid: Vec<u32>,
    n_truth: usize,
    n_applied: usize,
    has_disturbance: bool,
    last_thrust: [f64; 4],
    /// Episode mode: the state right after initialisation, restored before every episode.
    initial: Option<fmu::host::FmuState>,
}

/// Reads of one step.
struct Outputs {
    measurement: Measurement,
    truth: State,
    applied: [f64; 4],
    disturbance: f64,
}

impl<'a> Hosted<'a> {
    fn start(
        fmu: &'a Fmu,
        m: &Mapping,
        setup: &Setup,
        run: &str,
        episodes: bool,
    ) -> Result<Self, BridgeError> {
        let vr = |n: &str| fmu.vr(n).map_err(|e| BridgeError::Fmu(format!("mapping: {e}")));
        let vrs = |ns: &[String]| ns.iter().map(|n| vr(n)).collect::<Result<Vec<_>, _>>();
        let thrust = vrs(&m.thrust)?;
        let mut reals = vrs(&m.measurement)?;
        reals.extend(vrs(&m.truth)?);
        reals.extend(vrs(&m.applied_thrust)?);
        if let Some(d) = &m.disturbance {
            reals.push(vr(d)?);
        }
        let valid = vrs(&m.valid)?;
        let seed = match &m.seed {
            Some(name) => Some((
                vr(name)?,
                i32::try_from(setup.seed).map_err(|_| {
                    BridgeError::Config(format!(
                        "seed {} does not fit the FMU's Integer seed `{name}` (at most {})",
                        setup.seed,
                        i32::MAX
                    ))
                })?,
            )),
            None => None,
        };
        // Every plant parameter, by name, from the scenario's effective parameters.
        let mut reals_in: Vec<(u32, f64)> = Vec::new();
        let mut bools_in: Vec<(u32, bool)> = Vec::new();
        if let Some(prefix) = &m.parameter_prefix {
            let v = serde_json::to_value(&setup.params).map_err(|e| BridgeError::Config(e.to_string()))?;
            for (field, value) in v.as_object().into_iter().flatten() {
                let r = vr(&format!("{prefix}{field}"))?;
                match value {
                    serde_json::Value::Bool(b) => bools_in.push((r, *b)),
                    serde_json::Value::Number(n) => {
                        let x = n
                            .as_f64()
                            .ok_or_else(|| BridgeError::Config(format!("parameter {field}")))?;
                        reals_in.push((r, x));
                    }
                    other => {
                        return Err(BridgeError::Config(format!(
                            "plant parameter {field} = {other} has no FMI type"
                        )));
                    }
                }
            }
        }
        if !m.initial.is_empty() {
            let s = setup.scenario.initial_state();
            let x = &s.x;
            let values = [
                x[0], x[1], -x[2], x[6], x[7], x[8], x[3], x[4], x[5], x[9], x[10], x[11],
            ];
            for (name, v) in m.initial.iter().zip(values) {
                reals_in.push((vr(name)?, v));
            }
        }
        if let Some(name) = &m.disturbance_enabled {
            bools_in.push((vr(name)?, setup.scenario.environment.roll_disturbance));
        }
        let mut inst = fmu
            .instantiate(run)
            .map_err(|e| BridgeError::Fmu(format!("instantiating: {e}")))?;
        let stop = setup.steps as f64 * setup.period;
        inst.initialize(0.0, Some(stop), |i| {
            if let Some((r, s)) = seed {
                i.set_integer(&[r], &[s])?;
            }
            for (r, v) in &reals_in {
                i.set_real(&[*r], &[*v])?;
            }
            for (r, b) in &bools_in {
                i.set_boolean(&[*r], &[*b])?;
            }
            Ok(())
        })
        .map_err(|e| BridgeError::Fmu(format!("initialising: {e}")))?;
        let initial = if episodes {
            Some(
                inst.get_state()
                    .map_err(|e| BridgeError::Fmu(format!("saving the initial state (episode mode): {e}")))?,
            )
        } else {
            None
        };
        let n = reals.len();
        Ok(Self {
            inst,
            thrust,
            values: vec![0.0; n],
            reals,
            valid,
            n_truth: m.truth.len(),
            n_applied: m.applied_thrust.len(),
            has_disturbance: m.disturbance.is_some(),
            last_thrust: [0.0; 4],
            initial,
        })
    }

    /// Back to the state right after initialisation (fmi2SetFMUstate, not a new instance).
    fn restore(&mut self) -> Result<(), BridgeError> {
        let Some(s) = &self.initial else {
            return Err(BridgeError::Config("restore outside episode mode".into()));
        };
        self.inst
            .set_state(s)
            .map_err(|e| BridgeError::Fmu(format!("restoring the initial state: {e}")))?;
        self.last_thrust = [0.0; 4];
        Ok(())
    }

    fn read(&mut self) -> Result<Outputs, BridgeError> {
        self.inst
            .get_real(&self.reals, &mut self.values)
            .map_err(|e| BridgeError::Fmu(e.to_string()))?;
        let valid = if self.valid.is_empty() {
            vec![true; 4]
        } else {
            self.inst
                .get_boolean(&self.valid)
                .map_err(|e| BridgeError::Fmu(e.to_string()))?
        };
        let v = &self.values;
        let three = |i: usize| [v[i], v[i + 1], v[i + 2]];
        let measurement = Measurement {
            attitude: valid[0].then(|| three(0)),
            rates: valid[1].then(|| three(3)),
            altitude: valid[2].then_some(v[6]),
            position: valid[3].then(|| three(7)),
        };
        let mut at = 10;
        let truth = if self.n_truth == 12 {
            State {
                x: StateVector::from_column_slice(&v[at..at + 12]),
            }
        } else {
            State {
                x: StateVector::repeat(f64::NAN),
            }
        };
        at += self.n_truth;
        let applied = if self.n_applied == 4 {
            [v[at], v[at + 1], v[at + 2], v[at + 3]]
        } else {
            self.last_thrust
        };
        at += self.n_applied;
        let disturbance = if self.has_disturbance { v[at] } else { 0.0 };
        Ok(Outputs {
            measurement,
            truth,
            applied,
            disturbance,
        })
    }

    /// Applies u_k and advances; `Ok(Some(reason))` when the FMU discarded the step.
    fn step(&mut self, thrust: [f64; 4], t: f64, h: f64) -> Result<Option<String>, BridgeError> {
        let discard = |inst: &Instance<'_>, what: &str| {
            inst.log_lines()
                .last()
                .cloned()
                .unwrap_or_else(|| format!("{what} returned fmi2Discard"))
        };
        let s = self
            .inst
            .set_real(&self.thrust, &thrust)
            .map_err(|e| BridgeError::Fmu(e.to_string()))?;
        if s != fmu::sys::fmi2OK {
            return Ok(Some(discard(&self.inst, "fmi2SetReal")));
        }
        self.last_thrust = thrust;
        let s = self
            .inst
            .do_step(t, h)
            .map_err(|e| BridgeError::Fmu(e.to_string()))?;
        if s != fmu::sys::fmi2OK {
            return Ok(Some(discard(&self.inst, "fmi2DoStep")));
        }
        Ok(None)
    }
}

/// Joins seen so far, shared with the join queryable's callback.
#[derive(Default)]
struct Joins {
    by_role: HashMap<Role, String>,
    refused: Vec<String>,
}

fn answer_join(
    bytes: &[u8],
    run: &str,
    nonce: &str,
    joins: &Mutex<Joins>,
    setup: &Setup,
) -> Result<(Welcome, Role, String), String> {
    #[derive(serde::Deserialize)]
    struct V {
        v: u32,
    }
    let v: V = serde_json::from_slice(bytes).map_err(|e| format!("malformed join: {e}"))?;
    if v.v != VERSION {
        return Err(format!(
            "protocol version mismatch: the peer speaks version {}, this coordinator speaks version {VERSION}",
            v.v
        ));
    }
    let j: Join = serde_json::from_slice(bytes).map_err(|e| format!("malformed join: {e}"))?;
    if j.run != run {
        return Err(format!("join for run `{}` on run `{run}`", j.run));
    }
    if j.role == Role::Bridge {
        return Err("a peer cannot join as the bridge".into());
    }
    let mut g = joins
        .lock()
        .map_err(|_| "coordinator state poisoned".to_owned())?;
    if let Some(first) = g.by_role.get(&j.role) {
        return Err(format!(
            "run `{run}` already has a {} (`{first}`); refused `{}`",
            j.role, j.name
        ));
    }
    g.by_role.insert(j.role, j.name.clone());
    Ok((
        Welcome {
            v: VERSION,
            run: run.to_owned(),
            role: j.role,
            nonce: nonce.to_owned(),
            setup: setup.clone(),
        },
        j.role,
        j.name,
    ))
}

/// Runs one lockstep episode: `setup` on the FMU at `fmu_path` (mapped by `mapping`), peers found
/// over `session`. Every sample (steps 0..=N) goes to `on_sample` as soon as it is complete, so a
/// run that fails still leaves the caller what was recorded. The FMU is terminated and freed on
/// every path.
pub fn coordinate(
    session: &Session,
    fmu_path: &Path,
    mapping: &Mapping,
    setup: &Setup,
    opts: &CoordinatorOptions,
    on_sample: impl FnMut(&Sample),
) -> Result<Report, BridgeError> {
    coordinate_recorded(session, fmu_path, mapping, setup, opts, on_sample, |_, _, _| {})
}

/// As [`coordinate`], also handing every step message (sent, or received and accepted) to
/// `on_message` as (k, key suffix `r` | `y` | `xhat` | `u`, bytes as on the wire): what
/// [`crate::record`] writes.
pub fn coordinate_recorded(
    session: &Session,
    fmu_path: &Path,
    mapping: &Mapping,
    setup: &Setup,
    opts: &CoordinatorOptions,
    mut on_sample: impl FnMut(&Sample),
    mut on_message: impl FnMut(u64, &str, &[u8]),
) -> Result<Report, BridgeError> {
    check_run_id(&opts.run).map_err(BridgeError::Config)?;
    setup.validate().map_err(BridgeError::Config)?;
    mapping.check()?;
    let fmu = Fmu::open(fmu_path).map_err(|e| BridgeError::Fmu(e.to_string()))?;
    let guid = fmu.guid.clone();
    let mut hosted = Hosted::start(&fmu, mapping, setup, &opts.run, opts.episodes)?;
    let result = drive(session, &mut hosted, setup, opts, &mut on_sample, &mut on_message);
    if let Some(s) = hosted.initial.take() {
        let _ = hosted.inst.free_state(s);
    }
    // Terminate cleanly whatever happened; dropping the instance frees it.
    let terminated = hosted.inst.terminate();
    let mut report = result?;
    terminated.map_err(|e| BridgeError::Fmu(format!("fmi2Terminate: {e}")))?;
    report.guid = guid;
    Ok(report)
}

/// What the coordinator holds while it steps: its publishers, the event channel and the
/// bookkeeping of the peers.
struct Link<'s> {
    run: String,
    /// This session's nonce: handed out in every welcome, carried by every message of the run.
    nonce: String,
    keys: Keys,
    pub_r: zenoh::pubsub::Publisher<'s>,
    pub_y: zenoh::pubsub::Publisher<'s>,
    pub_tel: zenoh::pubsub::Publisher<'s>,
    rx: Receiver<Event>,
    /// Someone subscribes to the telemetry.
    observed: Arc<std::sync::atomic::AtomicBool>,
    names: HashMap<Role, String>,
    rejected: Rejected,
    timeout: Duration,
    startup_timeout: Duration,
    telemetry: bool,
    cancel: Arc<std::sync::atomic::AtomicBool>,
}

const REQUIRED: [Role; 2] = [Role::Estimator, Role::Controller];

/// The longest a coordinator wait goes without looking at its cancel flag.
const POLL: Duration = Duration::from_millis(50);

impl Link<'_> {
    /// An error if the owner asked the run to stop, at step `k`.
    fn check_cancel(&self, k: u64, t: f64) -> Result<(), BridgeError> {
        if self.cancel.load(std::sync::atomic::Ordering::Acquire) {
            Err(BridgeError::Interrupted { k, t })
        } else {
            Ok(())
        }
    }

    /// Probes the chain until one probe comes back through the controller: matching status says our
    /// own publishers are matched, but not that the estimator already knows the controller.
    fn probe(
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
                match self.rx.recv_timeout(left) {
                    Ok(Event::Control(b)) => {
                        if let Ok(m) = decode_in::<ControlMsg>(&b, &run, &self.nonce) {
                            if m.kind == Kind::Probe && m.k == n {
                                return Ok(());
                            }
                        }
                    }
                    Ok(Event::Alive(role, false)) if REQUIRED.iter().any(|r| r.name() == role) => {
                        return Err(BridgeError::Startup(format!("the {role} left before step 0")));
                    }
                    Ok(Event::Episode(q)) => pending.push(q),
                    Ok(_) => {}
                    Err(_) => break,
                }
            }
        }
    }

    /// Waits for the controller's acknowledgement of a reset.
    fn reset_ack(
        &mut self,
        deadline: Instant,
        pending: &mut Vec<zenoh::query::Query>,
    ) -> Result<(), BridgeError> {
        let run = self.run.clone();
        loop {
            self.check_cancel(0, 0.0)?;
            let left = deadline.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(left.min(POLL)) {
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
                Ok(_) => {}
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
    fn steps(
        &mut self,
        hosted: &mut Hosted<'_>,
        setup: &Setup,
        episode: Option<u64>,
        on_sample: &mut impl FnMut(&Sample),
        on_message: &mut impl FnMut(u64, &str, &[u8]),
    ) -> Result<(u64, RunOutcome), BridgeError> {
        let (run, nonce) = (self.run.clone(), self.nonce.clone());
        let (run, nonce) = (run.as_str(), nonce.as_str());
        let h = setup.period;
        let n_steps = setup.steps;
        let mut samples = 0u64;
        for k in 0..=n_steps {
            let t = k as f64 * h;
            self.check_cancel(k, t)?;
            let out = hosted.read()?;
            let setpoint = setup.scenario.reference.setpoint(t, &setup.scenario.initial);
            let r_bytes = encode_msg(&ReferenceMsg {
                v: VERSION,
                run: run.to_owned(),
                nonce: nonce.to_owned(),
                kind: Kind::Step,
                k,
                t,
                setpoint: Some(setpoint),
            })?;
            let y_bytes = encode_msg(&MeasurementMsg {
                v: VERSION,
                run: run.to_owned(),
                nonce: nonce.to_owned(),
                kind: Kind::Step,
                k,
                t,
                measurement: Some(out.measurement),
                applied_thrust: Some(out.applied),
            })?;
            on_message(k, "r", &r_bytes);
            on_message(k, "y", &y_bytes);
            put(&self.pub_r, r_bytes)?;
            put(&self.pub_y, y_bytes)?;
            let mut estimate: Option<[f64; 12]> = None;
            let mut control: Option<ControlMsg> = None;
            let deadline = Instant::now() + self.timeout;
            while estimate.is_none() || control.is_none() {
                let left = deadline.saturating_duration_since(Instant::now());
                let ev = match self.rx.recv_timeout(left.min(POLL)) {
                    Ok(ev) => ev,
                    Err(RecvTimeoutError::Timeout) if !left.is_zero() => {
                        self.check_cancel(k, t)?;
                        continue;
                    }
                    Err(_) => {
                        let (role, what) = if estimate.is_none() {
                            (Role::Estimator, "x̂")
                        } else {
                            (Role::Controller, "u")
                        };
                        return Err(BridgeError::Aborted {
                            role,
                            name: self.names.get(&role).cloned().unwrap_or_default(),
                            k,
                            t,
                            why: format!("no {what} within {:?}", self.timeout),
                        });
                    }
                };
                match ev {
                    Event::Estimate(b) => {
                        match accept::<EstimateMsg>(&b, run, nonce, k, estimate.is_some()) {
                            Ok(Accepted::Step(m)) => {
                                on_message(k, "xhat", &b);
                                estimate = m.estimate;
                            }
                            Ok(Accepted::Ignored) => {}
                            Ok(Accepted::Failed(why)) => return Err(self.failed(Role::Estimator, k, t, why)),
                            Err(r) => self.rejected.count(&r),
                        }
                    }
                    Event::Control(b) => match accept::<ControlMsg>(&b, run, nonce, k, control.is_some()) {
                        Ok(Accepted::Step(m)) => {
                            on_message(k, "u", &b);
                            control = Some(m);
                        }
                        Ok(Accepted::Ignored) => {}
                        Ok(Accepted::Failed(why)) => return Err(self.failed(Role::Controller, k, t, why)),
                        Err(r) => self.rejected.count(&r),
                    },
                    Event::Alive(role, false) => {
                        if let Some(r) = self.watched(&role, episode.is_some()) {
                            return Err(BridgeError::Aborted {
                                role: r,
                                name: self.names.get(&r).cloned().unwrap_or_default(),
                                k,
                                t,
                                why: "its liveliness token went away (the peer died or disconnected)".into(),
                            });
                        }
                    }
                    Event::Episode(q) => {
                        let _ = q
                            .reply_err(format!("episode running (step {k}): ask again when it ends"))
                            .wait();
                    }
                    Event::Joined(..) | Event::Alive(..) | Event::Matching => {}
                }
            }
            let (Some(estimate), Some(control)) = (estimate, control) else {
                unreachable!("the loop above exits only with both")
            };
            let thrust = control.thrust.unwrap_or(out.applied);
            let saturated = control.command.map(|c| c.saturated);
            let sample = Sample {
                k,
                t,
                setpoint,
                truth: out.truth,
                measurement: out.measurement,
                estimate: State {
                    x: StateVector::from_column_slice(&estimate),
                },
                command: control.command,
                thrust,
                disturbance: out.disturbance,
            };
            on_sample(&sample);
            samples += 1;
            // In episode mode always: the tuner scores from it, and must not miss the first records.
            if self.telemetry
                && (episode.is_some() || self.observed.load(std::sync::atomic::Ordering::Acquire))
            {
                publish(
                    &self.pub_tel,
                    &TelemetryMsg {
                        v: VERSION,
                        run: run.to_owned(),
                        nonce: nonce.to_owned(),
                        kind: Kind::Step,
                        k,
                        t,
                        truth: Some(arr12(&out.truth)),
                        setpoint: Some(setpoint),
                        estimate: Some(estimate),
                        thrust: Some(thrust),
                        disturbance: Some(out.disturbance),
                        status: None,
                        saturated,
                        episode,
                    },
                )?;
            }
            if k == n_steps {
                break;
            }
            if let Some(reason) = hosted.step(thrust, t, h)? {
                return Ok((samples, RunOutcome::Stopped { t, reason }));
            }
        }
        Ok((samples, RunOutcome::Completed))
    }

    /// The abort when the peer of `role` says (or shows) it cannot answer step k.
    fn failed(&self, role: Role, k: u64, t: f64, why: String) -> BridgeError {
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
    fn watched(&self, role: &str, episodes: bool) -> Option<Role> {
        REQUIRED
            .iter()
            .copied()
            .chain(episodes.then_some(Role::Tuner))
            .find(|r| r.name() == role)
    }

    /// The telemetry record that closes an episode (or the run).
    fn telemetry_end(&self, k: u64, t: f64, status: String, episode: Option<u64>) -> Result<(), BridgeError> {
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
            },
        )
    }
}

fn status_of(outcome: &RunOutcome) -> String {
    match outcome {
        RunOutcome::Completed => "completed".to_owned(),
        RunOutcome::Stopped { t, reason } => format!("stopped at t = {t} s: {reason}"),
    }
}

fn drive(
    session: &Session,
    hosted: &mut Hosted<'_>,
    setup: &Setup,
    opts: &CoordinatorOptions,
    on_sample: &mut impl FnMut(&Sample),
    on_message: &mut impl FnMut(u64, &str, &[u8]),
) -> Result<Report, BridgeError> {
    let run = opts.run.as_str();
    let nonce = new_nonce();
    let nonce = nonce.as_str();
    let keys = Keys::new(run);
    let (tx, rx): (Sender<Event>, Receiver<Event>) = channel();

    // Subscribers first, so the peers' outputs are matched as soon as they declare them.
    let t = tx.clone();
    let _sub_x = session
        .declare_subscriber(&keys.estimate)
        .callback(move |s| {
            let _ = t.send(Event::Estimate(s.payload().to_bytes().into_owned()));
        })
        .wait()
        .map_err(zerr("subscribing to x̂"))?;
    let t = tx.clone();
    let _sub_u = session
        .declare_subscriber(&keys.control)
        .callback(move |s| {
            let _ = t.send(Event::Control(s.payload().to_bytes().into_owned()));
        })
        .wait()
        .map_err(zerr("subscribing to u"))?;
    let t = tx.clone();
    let _alive = session
        .liveliness()
        .declare_subscriber(&keys.alive_all)
        .history(true)
        .callback(move |s| {
            let role = s.key_expr().as_str().rsplit('/').next().unwrap_or("").to_owned();
            let _ = t.send(Event::Alive(role, s.kind() == SampleKind::Put));
        })
        .wait()
        .map_err(zerr("watching liveliness"))?;
    let block = |key: &str| {
        session
            .declare_publisher(key.to_owned())
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(zerr("declaring a publisher"))
    };
    let mut link = Link {
        run: run.to_owned(),
        nonce: nonce.to_owned(),
        keys: keys.clone(),
        pub_r: block(&keys.reference)?,
        pub_y: block(&keys.measurement)?,
        pub_tel: block(&keys.telemetry)?,
        rx,
        observed: Arc::new(std::sync::atomic::AtomicBool::new(false)),
        names: HashMap::new(),
        rejected: Rejected::default(),
        timeout: opts.timeout,
        startup_timeout: opts.startup_timeout,
        telemetry: opts.telemetry,
        cancel: opts.cancel.clone(),
    };
    let mut listeners = Vec::new();
    for p in [&link.pub_r, &link.pub_y] {
        let t = tx.clone();
        listeners.push(
            p.matching_listener()
                .callback(move |_| {
                    let _ = t.send(Event::Matching);
                })
                .wait()
                .map_err(zerr("matching listener"))?,
        );
    }
    // Telemetry is encoded only while someone listens: at 1 kHz the encoding is a fifth of a step.
    let o = link.observed.clone();
    let _tel_listener = link
        .pub_tel
        .matching_listener()
        .callback(move |m| o.store(m.matching(), std::sync::atomic::Ordering::Release))
        .wait()
        .map_err(zerr("telemetry matching listener"))?;
    let _episodes = if opts.episodes {
        let t = tx.clone();
        Some(
            session
                .declare_queryable(&keys.episode)
                .callback(move |q| {
                    let _ = t.send(Event::Episode(q));
                })
                .wait()
                .map_err(zerr("declaring the episode queryable"))?,
        )
    } else {
        None
    };
    let _token = session
        .liveliness()
        .declare_token(keys.alive(Role::Bridge))
        .wait()
        .map_err(zerr("declaring the bridge's liveliness token"))?;
    let joins = Arc::new(Mutex::new(Joins::default()));
    let (j2, s2, r2, t2, n2) = (
        joins.clone(),
        setup.clone(),
        run.to_owned(),
        tx.clone(),
        nonce.to_owned(),
    );
    let _queryable = session
        .declare_queryable(&keys.join)
        .callback(move |q| {
            let bytes = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            match answer_join(&bytes, &r2, &n2, &j2, &s2) {
                Ok((w, role, name)) => {
                    let body = encode(&w).unwrap_or_default();
                    let _ = q.reply(q.key_expr().clone(), body).wait();
                    let _ = t2.send(Event::Joined(role, name));
                }
                Err(why) => {
                    if let Ok(mut g) = j2.lock() {
                        g.refused.push(why.clone());
                    }
                    let _ = q.reply_err(why).wait();
                }
            }
        })
        .wait()
        .map_err(zerr("declaring the join queryable"))?;
    drop(tx);

    // Wait for both peers: joined, alive, and matched by our publishers.
    let mut alive: HashMap<String, bool> = HashMap::new();
    let mut pending: Vec<zenoh::query::Query> = Vec::new();
    let deadline = Instant::now() + opts.startup_timeout;
    let matched =
        |p: &zenoh::pubsub::Publisher<'_>| p.matching_status().wait().map(|m| m.matching()).unwrap_or(false);
    loop {
        link.check_cancel(0, 0.0)?;
        let ready = REQUIRED
            .iter()
            .all(|r| link.names.contains_key(r) && alive.get(r.name()).copied().unwrap_or(false));
        if ready && matched(&link.pub_r) && matched(&link.pub_y) {
            break;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        match link.rx.recv_timeout(left.min(Duration::from_millis(50))) {
            Ok(Event::Joined(role, name)) => {
                link.names.insert(role, name);
            }
            Ok(Event::Alive(role, up)) => {
                alive.insert(role, up);
            }
            Ok(Event::Episode(q)) => pending.push(q),
            Ok(_) => {}
            Err(RecvTimeoutError::Timeout) if left.is_zero() => {
                let missing: Vec<String> = REQUIRED
                    .iter()
                    .filter(|r| {
                        !(link.names.contains_key(r) && alive.get(r.name()).copied().unwrap_or(false))
                    })
                    .map(|r| r.name().to_owned())
                    .collect();
                let unmatched: Vec<&str> = [(&link.pub_r, &keys.reference), (&link.pub_y, &keys.measurement)]
                    .into_iter()
                    .filter(|(p, _)| !matched(p))
                    .map(|(_, k)| k.as_str())
                    .collect();
                let what = if missing.is_empty() {
                    format!(
                        "the peers joined, but nobody subscribed to {}",
                        unmatched.join(" and ")
                    )
                } else {
                    format!("no {} ready (joined and alive)", missing.join(" and no "))
                };
                return Err(BridgeError::Startup(format!(
                    "run `{run}`: {what} within {:?}{}",
                    opts.startup_timeout,
                    crate::net::refusals_since_start()
                )));
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                return Err(BridgeError::Zenoh("the session's callbacks went away".into()));
            }
        }
    }
    link.probe(deadline, &mut pending)?;

    let started = Instant::now();
    let (samples, outcome, episodes, last_h) = if opts.episodes {
        serve_episodes(&mut link, hosted, setup, opts, pending, on_sample, on_message)?
    } else {
        let (samples, outcome) = link.steps(hosted, setup, None, on_sample, on_message)?;
        (samples, outcome, 0, setup.period)
    };
    let wall = started.elapsed();
    let status = if opts.episodes {
        format!("finished after {episodes} episodes")
    } else {
        status_of(&outcome)
    };
    let end_k = samples.saturating_sub(1);
    let end_t = if opts.episodes { 0.0 } else { end_k as f64 * last_h };
    publish(
        &link.pub_r,
        &ReferenceMsg::bare(run, nonce, Kind::End, end_k, end_t),
    )?;
    publish(
        &link.pub_y,
        &MeasurementMsg::bare(run, nonce, Kind::End, end_k, end_t),
    )?;
    let _ = link.telemetry_end(end_k, end_t, status, None);
    // Leave last: wait (briefly) for the peers to drop their tokens, so none of them sees the
    // coordinator vanish before it has read `end`.
    let mut gone: Vec<Role> = Vec::new();
    let until = Instant::now() + opts.timeout.min(Duration::from_secs(2));
    while gone.len() < REQUIRED.len() {
        let left = until.saturating_duration_since(Instant::now());
        match link.rx.recv_timeout(left) {
            Ok(Event::Alive(role, false)) => {
                if let Some(r) = REQUIRED.iter().find(|r| r.name() == role) {
                    if !gone.contains(r) {
                        gone.push(*r);
                    }
                }
            }
            Ok(Event::Estimate(b)) => {
                if let Err(r) = accept::<EstimateMsg>(&b, run, nonce, u64::MAX, true) {
                    link.rejected.count(&r);
                }
            }
            Ok(Event::Control(b)) => {
                if let Err(r) = accept::<ControlMsg>(&b, run, nonce, u64::MAX, true) {
                    link.rejected.count(&r);
                }
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }
    // Late duplicates that arrived after the last step are refusals too.
    while let Ok(ev) = link.rx.try_recv() {
        let r = match ev {
            Event::Estimate(b) => accept::<EstimateMsg>(&b, run, nonce, u64::MAX, true).err(),
            Event::Control(b) => accept::<ControlMsg>(&b, run, nonce, u64::MAX, true).err(),
            _ => None,
        };
        if let Some(r) = r {
            link.rejected.count(&r);
        }
    }
    let refused_joins = joins.lock().map(|g| g.refused.clone()).unwrap_or_default();
    let mut peers: Vec<(Role, String)> = link.names.into_iter().collect();
    peers.sort_by_key(|(r, _)| r.name());
    Ok(Report {
        run: run.to_owned(),
        samples,
        outcome,
        episodes,
        rejected: link.rejected,
        peers,
        refused_joins,
        guid: String::new(),
        wall,
    })
}

/// Episode mode: waits for `episode` queries and answers each with a whole episode (FMU restored to
/// its initial state, peers reset, steps 0..=N, telemetry tagged with the episode), until a `finish`
/// query, the tuner leaving, or no query for the start-up time-out. Returns (samples of all
/// episodes, the last outcome, episodes run, h).
#[allow(clippy::too_many_arguments)]
fn serve_episodes(
    link: &mut Link<'_>,
    hosted: &mut Hosted<'_>,
    setup: &Setup,
    opts: &CoordinatorOptions,
    mut pending: Vec<zenoh::query::Query>,
    on_sample: &mut impl FnMut(&Sample),
    on_message: &mut impl FnMut(u64, &str, &[u8]),
) -> Result<(u64, RunOutcome, u64, f64), BridgeError> {
    let (run, nonce) = (link.run.clone(), link.nonce.clone());
    let (mut samples, mut outcome, mut episodes) = (0u64, RunOutcome::Completed, 0u64);
    pending.reverse();
    let mut idle_since = Instant::now();
    loop {
        link.check_cancel(0, 0.0)?;
        let q = match pending.pop() {
            Some(q) => q,
            None => match link.rx.recv_timeout(Duration::from_millis(100)) {
                Ok(Event::Episode(q)) => q,
                Ok(Event::Alive(role, false)) => {
                    if let Some(r) = link.watched(&role, true) {
                        return Err(BridgeError::Aborted {
                            role: r,
                            name: link.names.get(&r).cloned().unwrap_or_default(),
                            k: 0,
                            t: 0.0,
                            why: format!(
                                "its liveliness token went away between episodes (after {episodes} episodes)"
                            ),
                        });
                    }
                    continue;
                }
                Ok(Event::Joined(role, name)) => {
                    link.names.insert(role, name);
                    continue;
                }
                Ok(Event::Estimate(b)) | Ok(Event::Control(b)) => {
                    // Probe copies are harmless; anything else between episodes is refused.
                    let kind = serde_json::from_slice::<serde_json::Value>(&b)
                        .ok()
                        .and_then(|v| v.get("kind").and_then(|k| k.as_str()).map(str::to_owned));
                    if kind.as_deref() != Some("probe") {
                        link.rejected
                            .count(&Reject::Malformed("a step message between episodes".into()));
                    }
                    continue;
                }
                Ok(_) | Err(RecvTimeoutError::Timeout) => {
                    if idle_since.elapsed() > opts.startup_timeout {
                        return Err(BridgeError::Startup(format!(
                            "run `{run}`: no episode request on {} for {:?} (after {episodes} episodes)",
                            link.keys.episode, opts.startup_timeout
                        )));
                    }
                    continue;
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(BridgeError::Zenoh("the session's callbacks went away".into()));
                }
            },
        };
        let bytes = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let req: EpisodeRequest = match decode_in(&bytes, &run, &nonce) {
            Ok(r) => r,
            Err(e) => {
                let _ = q.reply_err(format!("refused episode request: {e}")).wait();
                continue;
            }
        };
        let reply = |q: &zenoh::query::Query, samples: u64, status: String| -> Result<(), BridgeError> {
            let body = encode_msg(&EpisodeReply {
                v: VERSION,
                run: run.clone(),
                episode: req.episode,
                samples,
                status,
            })?;
            q.reply(q.key_expr().clone(), body)
                .wait()
                .map_err(zerr("answering an episode request"))
        };
        if req.op == EpisodeOp::Finish {
            reply(&q, 0, format!("finished after {episodes} episodes"))?;
            return Ok((samples, outcome, episodes, setup.period));
        }
        let mut episode = || -> Result<(u64, RunOutcome), BridgeError> {
            hosted.restore()?;
            publish(
                &link.pub_r,
                &ReferenceMsg::bare(&run, &nonce, Kind::Reset, 0, 0.0),
            )?;
            publish(
                &link.pub_y,
                &MeasurementMsg::bare(&run, &nonce, Kind::Reset, 0, 0.0),
            )?;
            // The controller acknowledges its reset on `u`; the probe through the chain comes back
            // only after the estimator took its reset (same key, same order).
            link.reset_ack(Instant::now() + opts.timeout, &mut pending)?;
            link.probe(Instant::now() + opts.timeout, &mut pending)?;
            let (n, o) = link.steps(hosted, setup, Some(req.episode), on_sample, on_message)?;
            let last = n.saturating_sub(1);
            link.telemetry_end(last, last as f64 * setup.period, status_of(&o), Some(req.episode))?;
            Ok((n, o))
        };
        let (n, o) = match episode() {
            Ok(r) => r,
            Err(e) => {
                // The tuner waits on this query: tell it why before leaving.
                let _ = q.reply_err(format!("episode {}: {e}", req.episode)).wait();
                return Err(e);
            }
        };
        reply(&q, n, status_of(&o))?;
        samples += n;
        outcome = o;
        episodes += 1;
        idle_since = Instant::now();
    }
}

fn encode_msg<T: serde::Serialize>(msg: &T) -> Result<Vec<u8>, BridgeError> {
    encode(msg).map_err(|e| BridgeError::Encode(e.to_string()))
}

fn put(p: &zenoh::pubsub::Publisher<'_>, bytes: Vec<u8>) -> Result<(), BridgeError> {
    p.put(bytes).wait().map_err(zerr("publishing"))
}

fn publish<T: serde::Serialize>(p: &zenoh::pubsub::Publisher<'_>, msg: &T) -> Result<(), BridgeError> {
    put(p, encode_msg(msg)?)
}

fn arr12(s: &State) -> [f64; 12] {
    let mut a = [0.0; 12];
    a.copy_from_slice(s.x.as_slice());
    a
}

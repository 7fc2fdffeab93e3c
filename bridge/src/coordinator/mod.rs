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

use component::Sample;
use fmu_host::{Fmu, Instance};
use plant::{Measurement, State, StateVector};
use zenoh::Session;
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use crate::mapping::Mapping;
use crate::protocol::Channel;
use crate::protocol::{
    ControlMsg, Encoding, EpisodeOp, EpisodeReply, EpisodeRequest, EstimateMsg, Join, Keys, Kind,
    MeasurementMsg, ReferenceMsg, Reject, Rejected, Role, Setup, TelemetryMsg, VERSION, Welcome,
    check_run_id, decode_in, encode, new_nonce,
};
use crate::replies::{Accepted, accept};
use crate::{BridgeError, zerr};

mod episodes;
pub(crate) mod joins;
mod plant_port;
mod replacement;
mod stepping;
mod swap;

use episodes::serve_episodes;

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
    /// The encoding of the step messages: JSON (the default, which every peer speaks) or binary,
    /// which then every peer must offer at its join (a peer that does not is refused, saying so).
    pub encoding: Encoding,
    /// How long a run waits for a replacement when a peer's liveliness token goes mid-run, the
    /// plant held at the awaited step (zero: abort at once). Not in episode mode.
    pub grace: Duration,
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
            encoding: Encoding::Json,
            grace: Duration::from_secs(10),
        }
    }
}

// How a run ended is `component::Outcome`, the one type of every transport (the coordinator never
// returns `Aborted`: it returns the error).
pub use component::Outcome;

/// What a run did.
#[derive(Debug, Clone)]
pub struct Report {
    /// The run id.
    pub run: String,
    /// Samples handed to the caller (steps 0..=N when completed).
    pub samples: u64,
    /// How it ended (in episode mode: how the last episode ended).
    pub outcome: Outcome,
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
    /// The FMI version of the FMU the coordinator loaded (2 or 3), from its modelDescription.xml.
    pub fmi_version: u32,
    /// Wall time of the stepping (after every peer was ready).
    pub wall: Duration,
    /// Peers replaced mid-run, in order.
    pub handovers: Vec<crate::handover::HandoverRecord>,
}

enum Event {
    Estimate(Vec<u8>),
    Control(Vec<u8>),
    Alive(String, bool),
    /// A join accepted: role, peer name, whether it offered snapshots, its implementation.
    Joined(Role, String, bool, Option<String>),
    /// A standby's join, answered at its swap.
    Standby(Join, zenoh::query::Query),
    Checkpoint(Vec<u8>),
    Matching,
    Episode(zenoh::query::Query),
}

/// x̂ as it arrives, queued without waking the stepping thread unless that thread waits for x̂ alone
/// (it has u_k already). Why: across processes x̂ and u arrive on different zenoh threads, and a
/// wake-up per message was two thread switches per step where one suffices (the stepping thread
/// needs both before it can go on); on one core that was a measurable part of a step. Read only
/// through [`Lockstep::next_event`], which returns a queued x̂ before anything from the channel.
#[derive(Default)]
struct Estimates {
    /// The queue, and whether the stepping thread blocks waiting for x̂ (then x̂ goes through the
    /// channel to wake it). One lock for both, so that no x̂ is queued unseen while it blocks.
    inner: Mutex<(std::collections::VecDeque<Vec<u8>>, bool)>,
}

impl Estimates {
    fn lock(&self) -> std::sync::MutexGuard<'_, (std::collections::VecDeque<Vec<u8>>, bool)> {
        // Nothing can panic while the lock is held, so a poisoned lock still holds a sound queue.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// From the x̂ subscriber's callback.
    fn arrive(&self, bytes: Vec<u8>, wake: &Sender<Event>) {
        let mut g = self.lock();
        if g.1 {
            let _ = wake.send(Event::Estimate(bytes));
        } else {
            g.0.push_back(bytes);
        }
    }
}

impl Lockstep<'_> {
    /// The next event: a queued x̂ first, else whatever the channel brings within `timeout`; an x̂
    /// arriving meanwhile ends the wait only if `wake_on_estimate` (else it is queued, and read at
    /// the next call).
    fn next_event(&self, timeout: Duration, wake_on_estimate: bool) -> Result<Event, RecvTimeoutError> {
        {
            let mut g = self.estimates.lock();
            if let Some(b) = g.0.pop_front() {
                return Ok(Event::Estimate(b));
            }
            g.1 = wake_on_estimate;
        }
        let r = self.rx.recv_timeout(timeout);
        self.estimates.lock().1 = false;
        r
    }
}

/// The FMU and the value references of the mapped signals.
struct PlantPort<'a> {
    inst: Instance<'a>,
    thrust: Vec<u32>,
    /// measurement (10), then truth (12 or 0), applied (4 or 0), disturbance (1 or 0).
    reals: Vec<u32>,
    values: Vec<f64>,
    /// The four validity flags (attitude, rates, altitude, position); none: every sample is valid.
    valid: Option<[u32; 4]>,
    n_truth: usize,
    n_applied: usize,
    has_disturbance: bool,
    /// Whether the mapping names the sample stamp output (read after the disturbance).
    has_taken: bool,
    last_thrust: [f64; 4],
    /// Episode mode: the state right after initialisation, restored before every episode.
    initial: Option<fmu_host::FmuState>,
}

/// Reads of one step.
struct Outputs {
    measurement: Measurement,
    truth: State,
    applied: [f64; 4],
    disturbance: f64,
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
/// `on_message` as (k, channel, bytes as on the wire): what
/// [`crate::record`] writes.
pub fn coordinate_recorded(
    session: &Session,
    fmu_path: &Path,
    mapping: &Mapping,
    setup: &Setup,
    opts: &CoordinatorOptions,
    mut on_sample: impl FnMut(&Sample),
    mut on_message: impl FnMut(u64, Channel, &[u8]),
) -> Result<Report, BridgeError> {
    check_run_id(&opts.run).map_err(BridgeError::Config)?;
    setup.validate().map_err(BridgeError::Config)?;
    mapping.check()?;
    let fmu = Fmu::open(fmu_path).map_err(|e| BridgeError::fmu("", e))?;
    let (guid, fmi_version) = (fmu.guid.clone(), fmu.fmi_version());
    let mut hosted = PlantPort::start(&fmu, mapping, setup, &opts.run, opts.episodes)?;
    let result = drive(session, &mut hosted, setup, opts, &mut on_sample, &mut on_message);
    if let Some(s) = hosted.initial.take() {
        let _ = hosted.inst.free_state(s);
    }
    // Terminate cleanly whatever happened; dropping the instance frees it.
    let terminated = hosted.inst.terminate();
    let mut report = result?;
    terminated.map_err(|e| BridgeError::fmu("fmi2Terminate", e))?;
    report.guid = guid;
    report.fmi_version = fmi_version;
    Ok(report)
}

/// What the coordinator holds while it steps: its publishers, the event channel and the
/// bookkeeping of the peers.
struct Lockstep<'s> {
    run: String,
    /// This session's nonce: handed out in every welcome, carried by every message of the run.
    nonce: String,
    keys: Keys,
    pub_r: zenoh::pubsub::Publisher<'s>,
    pub_y: zenoh::pubsub::Publisher<'s>,
    pub_tel: zenoh::pubsub::Publisher<'s>,
    rx: Receiver<Event>,
    /// x̂ as it arrives, queued beside `rx` (see [`Estimates`]).
    estimates: Arc<Estimates>,
    /// Someone subscribes to the telemetry.
    observed: Arc<std::sync::atomic::AtomicBool>,
    names: HashMap<Role, String>,
    rejected: Rejected,
    timeout: Duration,
    startup_timeout: Duration,
    telemetry: bool,
    cancel: Arc<std::sync::atomic::AtomicBool>,
    /// The encoding of the step messages on r and y.
    encoding: Encoding,
    /// See [`CoordinatorOptions::grace`].
    grace: Duration,
    /// Per role, what a replacement needs (see [`crate::handover`]).
    held: HashMap<Role, crate::handover::Held>,
    /// The joins, shared with the join desk (vacancies are posted there).
    joins: Arc<Mutex<joins::Joins>>,
    handovers: Vec<crate::handover::HandoverRecord>,
    session: &'s Session,
    /// What each role's peer runs (its join's `implementation`, else the setup's controller).
    implementations: HashMap<Role, String>,
    /// The setup's controller (`pida`, `cascade`, `se3`).
    setup_controller: String,
    /// The standbys waiting for planned swaps, in the order they joined: each join and the query
    /// to answer at its swap.
    standby: Vec<(Join, zenoh::query::Query)>,
    /// The scenario's planned swaps not made yet: (time, controller).
    swaps: std::collections::VecDeque<(f64, controller::ControllerKind)>,
}

impl Lockstep<'_> {
    /// A join accepted.
    fn joined(&mut self, role: Role, name: String, snapshots: bool, implementation: Option<String>) {
        let replacing = self.names.insert(role, name).is_some();
        if !replacing {
            // A replacement of a dead peer restores its memory, so it runs the same implementation
            // or is refused; a planned swap records what took over itself.
            let imp = implementation.unwrap_or_else(|| self.setup_controller.clone());
            self.implementations.insert(role, imp);
        }
        let h = self.held.entry(role).or_default();
        if !replacing {
            *h = crate::handover::Held {
                snapshots,
                ..Default::default()
            };
        } else if !(snapshots && h.snapshots && !h.lost) {
            // A replacement restores the held checkpoint and replays the held inputs, so both stay
            // valid for it; one that started without state (or takes no snapshots) has none to
            // hand on.
            h.snapshots = snapshots;
            h.lost = true;
            h.checkpoint = None;
            h.inputs.clear();
        }
    }
}

const REQUIRED: [Role; 2] = [Role::Estimator, Role::Controller];

/// The longest a coordinator wait goes without looking at its cancel flag.
const POLL: Duration = Duration::from_millis(50);

fn drive(
    session: &Session,
    hosted: &mut PlantPort<'_>,
    setup: &Setup,
    opts: &CoordinatorOptions,
    on_sample: &mut impl FnMut(&Sample),
    on_message: &mut impl FnMut(u64, Channel, &[u8]),
) -> Result<Report, BridgeError> {
    let run = opts.run.as_str();
    let nonce = new_nonce();
    let nonce = nonce.as_str();
    let keys = Keys::new(run);
    let (tx, rx): (Sender<Event>, Receiver<Event>) = channel();

    // Subscribers first, so the peers' outputs are matched as soon as they declare them.
    let (t, estimates) = (tx.clone(), Arc::new(Estimates::default()));
    let e = estimates.clone();
    let _sub_x = session
        .declare_subscriber(&keys.estimate)
        .callback(move |s| e.arrive(s.payload().to_bytes().into_owned(), &t))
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
    let _sub_checkpoint = session
        .declare_subscriber(&keys.checkpoint)
        .callback(move |s| {
            let _ = t.send(Event::Checkpoint(s.payload().to_bytes().into_owned()));
        })
        .wait()
        .map_err(zerr("subscribing to checkpoints"))?;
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
    let joins = Arc::new(Mutex::new(joins::Joins::default()));
    let mut link = Lockstep {
        run: run.to_owned(),
        nonce: nonce.to_owned(),
        keys: keys.clone(),
        pub_r: block(&keys.reference)?,
        pub_y: block(&keys.measurement)?,
        pub_tel: block(&keys.telemetry)?,
        rx,
        estimates,
        observed: Arc::new(std::sync::atomic::AtomicBool::new(false)),
        names: HashMap::new(),
        rejected: Rejected::default(),
        timeout: opts.timeout,
        startup_timeout: opts.startup_timeout,
        telemetry: opts.telemetry,
        cancel: opts.cancel.clone(),
        encoding: opts.encoding,
        grace: opts.grace,
        held: HashMap::new(),
        joins: joins.clone(),
        handovers: Vec::new(),
        session,
        implementations: HashMap::new(),
        setup_controller: setup.gains.kind().name().to_owned(),
        standby: Vec::new(),
        swaps: setup.scenario.swap.iter().map(|s| (s.at, s.controller)).collect(),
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
    let t = tx.clone();
    let _queryable = joins::JoinDesk {
        joins: joins.clone(),
        setup: setup.clone(),
        run: run.to_owned(),
        nonce: nonce.to_owned(),
        serves: vec![Role::Estimator, Role::Controller, Role::Tuner],
        encoding: opts.encoding,
        on_join: Box::new(move |role, name, snapshots, imp| {
            let _ = t.send(Event::Joined(role, name, snapshots, imp));
        }),
        on_standby: if opts.episodes {
            None
        } else {
            let t = tx.clone();
            Some(Box::new(move |j, q| {
                let _ = t.send(Event::Standby(j, q));
            }))
        },
    }
    .declare(session, &keys)?;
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
        match link.next_event(left.min(Duration::from_millis(50)), false) {
            Ok(Event::Joined(role, name, snapshots, imp)) => link.joined(role, name, snapshots, imp),
            Ok(Event::Alive(role, up)) => {
                alive.insert(role, up);
            }
            Ok(Event::Episode(q)) => pending.push(q),
            Ok(Event::Standby(j, q)) => link.standby_joined(j, q),
            // Nothing was sent yet: an x̂, u or checkpoint now is a leftover or a stranger's.
            Ok(Event::Estimate(_) | Event::Control(_) | Event::Checkpoint(_)) => {}
            // Matching is re-read at the top of the loop.
            Ok(Event::Matching) => {}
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
        match serve_episodes(&mut link, hosted, setup, opts, pending, on_sample, on_message) {
            Ok(r) => r,
            Err(e) => {
                // A tuner waiting on another query (e.g. the controller's parameters, when the
                // controller died between episodes) hears the reason on the telemetry.
                let _ = link.telemetry_end(0, 0.0, format!("aborted: {}", e.chain()), None);
                return Err(e);
            }
        }
    } else {
        let (samples, outcome) = link.steps(hosted, setup, None, on_sample, on_message)?;
        (samples, outcome, 0, setup.period)
    };
    let wall = started.elapsed();
    let status = if opts.episodes {
        format!("finished after {episodes} episodes")
    } else {
        outcome.status()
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
        match link.next_event(left, false) {
            Ok(Event::Alive(role, false)) => {
                if let Some(r) = REQUIRED.iter().find(|r| r.name() == role)
                    && !gone.contains(r)
                {
                    gone.push(*r);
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
            Ok(Event::Episode(q)) => {
                let _ = q.reply_err("the run is over").wait();
            }
            Ok(Event::Standby(_, q)) => {
                let _ = q.reply_err("the run is over").wait();
            }
            Ok(Event::Alive(_, true) | Event::Joined(..) | Event::Matching | Event::Checkpoint(_)) => {}
            Err(_) => break,
        }
    }
    // Late duplicates that arrived after the last step are refusals too.
    while let Ok(ev) = link.next_event(Duration::ZERO, false) {
        let r = match ev {
            Event::Estimate(b) => accept::<EstimateMsg>(&b, run, nonce, u64::MAX, true).err(),
            Event::Control(b) => accept::<ControlMsg>(&b, run, nonce, u64::MAX, true).err(),
            Event::Episode(q) => {
                let _ = q.reply_err("the run is over").wait();
                None
            }
            Event::Standby(_, q) => {
                let _ = q.reply_err("the run is over").wait();
                None
            }
            Event::Alive(..) | Event::Joined(..) | Event::Matching | Event::Checkpoint(_) => None,
        };
        if let Some(r) = r {
            link.rejected.count(&r);
        }
    }
    for (_, q) in link.standby.drain(..) {
        let _ = q.reply_err("the run is over: no swap took this standby").wait();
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
        fmi_version: 0,
        wall,
        handovers: link.handovers,
    })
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

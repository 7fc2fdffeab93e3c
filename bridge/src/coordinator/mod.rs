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

mod drive;
use drive::drive;
mod episodes;
pub(crate) mod joins;
mod plant_port;
pub use plant_port::{StartValues, start_values};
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
    /// The run's zenoh sessions use the low-latency transport ([`crate::ZenohOptions::low_latency`]):
    /// a peer that declares the other mode at its join is refused.
    pub low_latency: bool,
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
            low_latency: false,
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
    ///
    /// It parks at once. A bounded spin before parking (100 µs, on two cores or more) measured no
    /// better: with `pida bench lockstep --trace` on this 2-core machine, unpinned, the hand-off
    /// from u's callback to this thread took 8–13 µs parked and 12–31 µs spinning (the spin
    /// takes the core a peer or a zenoh thread needed), 225–317 µs a step either way.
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
    if let Err(e) = crate::trace::write("coordinator") {
        tracing::warn!("the trace could not be written: {e}");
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

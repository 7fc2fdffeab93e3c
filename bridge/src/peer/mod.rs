//! The peer runtime: serves any [`EstimatorComponent`] or [`ControllerComponent`] over zenoh, so the
//! algorithm crates stay free of zenoh and the in-process runner and the peers run the same code.
//!
//! A peer joins (handshake on `pida/<run>/join`, which also hands it the [`Setup`]), declares its
//! subscribers and publisher, then its liveliness token (the coordinator waits for it), and from then
//! on works inside zenoh's subscriber callbacks: a step message in, the component called, the answer
//! out, with no thread hand-off on the path. The peer never reads a wall clock for simulation time;
//! wall time only bounds how long it waits for the coordinator.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use component::{ControllerComponent, EstimatorComponent};
use controller::Setpoint;
use plant::{State, StateVector};
use zenoh::Session;
use zenoh::Wait;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use crate::protocol::{
    ControlMsg, Encoding, EstimateMsg, Join, Keys, Kind, MeasurementMsg, ParamSpec, ParamsOp, ParamsReply,
    ParamsRequest, ReferenceMsg, Reject, Rejected, Role, Setup, VERSION, Welcome, check_run_id, decode,
    decode_in, encode,
};
use crate::{BridgeError, zerr};

mod controller_peer;
mod serve;
use serve::serve;
mod estimator_peer;

/// Identity and time-outs of a peer.
#[derive(Debug, Clone)]
pub struct PeerOptions {
    /// Run id.
    pub run: String,
    /// Name shown in the coordinator's errors.
    pub name: String,
    /// Longest wait for the next step once stepping began.
    pub timeout: Duration,
    /// Longest wait for the coordinator before and after joining, until step 0.
    pub startup_timeout: Duration,
    /// The protocol version announced at the handshake ([`VERSION`]; other values exist to test the
    /// coordinator's refusal).
    pub version: u32,
    /// Set by the owner to make the peer give up at once (e.g. the coordinator of the same process
    /// failed before it could be seen).
    pub cancel: Arc<AtomicBool>,
    /// The step encodings offered at the join besides JSON (default: binary); the welcome says
    /// which one the run uses.
    pub encodings: Vec<Encoding>,
    /// Send the component's snapshot to the coordinator every this many steps (0: never, and
    /// offer no snapshots at the join: a replacement of this peer then starts without state).
    pub checkpoint_every: u64,
    /// Join as the standby of a planned swap: the welcome (with the handover) comes at the swap,
    /// so `startup_timeout` must cover the wait.
    pub standby: bool,
    /// What this peer runs (a controller's kind name), told at the join; none: the run's own.
    pub implementation: Option<String>,
    /// A standby that asks for its own swap at this time, s (`pida swap`).
    pub swap_at: Option<f64>,
    /// This peer's session uses zenoh's low-latency transport, told at the join (the coordinator
    /// refuses a peer whose mode differs from the run's).
    pub low_latency: bool,
}

impl PeerOptions {
    /// Peer `name` of run `run` with the default time-outs (5 s per step, 30 s to start).
    pub fn new(run: &str, name: &str) -> Self {
        Self {
            run: run.to_owned(),
            name: name.to_owned(),
            timeout: Duration::from_secs(5),
            startup_timeout: Duration::from_secs(30),
            version: VERSION,
            cancel: Arc::new(AtomicBool::new(false)),
            encodings: vec![Encoding::Binary],
            checkpoint_every: DEFAULT_CHECKPOINT_EVERY,
            standby: false,
            implementation: None,
            swap_at: None,
            low_latency: false,
        }
    }
}

/// Steps between two checkpoints by default: 1 s of flight at 1 kHz. Measured (`pida bench
/// checkpoint`): see the README.
pub const DEFAULT_CHECKPOINT_EVERY: u64 = 1000;

/// What a peer did.
#[derive(Debug, Clone)]
pub struct PeerReport {
    /// The role served.
    pub role: Role,
    /// Steps answered.
    pub steps: u64,
    /// Messages refused, by reason.
    pub rejected: Rejected,
    /// Wall time spent inside the component, s (reported, never used for simulation time).
    pub busy_s: f64,
}

enum PeerEvent {
    End,
    Failed(String),
    CoordinatorGone,
}

/// Asks the coordinator of `opts.run` for `role`; returns its welcome (the run's setup and the
/// session nonce every later message carries).
pub fn join(session: &Session, role: Role, opts: &PeerOptions) -> Result<Welcome, BridgeError> {
    check_run_id(&opts.run).map_err(BridgeError::Config)?;
    let keys = Keys::new(&opts.run);
    let querier = session
        .declare_querier(&keys.join)
        .timeout(opts.startup_timeout)
        .wait()
        .map_err(zerr("declaring the join querier"))?;
    // A get sent before the coordinator's queryable is known returns no reply at once: wait until
    // the querier matches it.
    let listener = querier
        .matching_listener()
        .wait()
        .map_err(zerr("join matching listener"))?;
    let deadline = Instant::now() + opts.startup_timeout;
    while !querier
        .matching_status()
        .wait()
        .map(|m| m.matching())
        .unwrap_or(false)
    {
        let left = deadline.saturating_duration_since(Instant::now());
        if opts.cancel.load(Ordering::Acquire) {
            return Err(BridgeError::Peer("cancelled".into()));
        }
        if left.is_zero() {
            return Err(BridgeError::Startup(format!(
                "no coordinator for run `{}` within {:?}{}",
                opts.run,
                opts.startup_timeout,
                crate::net::refusals_since_start()
            )));
        }
        let _ = listener.recv_timeout(left.min(Duration::from_millis(100)));
    }
    let body = Join {
        v: opts.version,
        run: opts.run.clone(),
        role,
        name: opts.name.clone(),
        encodings: opts.encodings.clone(),
        snapshots: opts.checkpoint_every > 0,
        standby: opts.standby,
        swap_at: opts.swap_at,
        implementation: opts.implementation.clone(),
        jacobi: true,
        low_latency: opts.low_latency,
    };
    let body = encode(&body).map_err(|e| BridgeError::Encode(e.to_string()))?;
    let replies = querier
        .get()
        .payload(body)
        .wait()
        .map_err(zerr("sending the join query"))?;
    let reply = replies
        .recv_timeout(opts.startup_timeout)
        .map_err(zerr("waiting for the join reply"))?
        .ok_or_else(|| {
            BridgeError::Startup(format!("the coordinator of run `{}` did not answer", opts.run))
        })?;
    match reply.result() {
        Ok(s) => {
            let w: Welcome = decode(&s.payload().to_bytes(), &opts.run)
                .map_err(|e| BridgeError::Refused(format!("bad welcome: {e}")))?;
            if w.role != role {
                return Err(BridgeError::Refused(format!(
                    "asked for {role}, granted {}",
                    w.role
                )));
            }
            w.setup
                .validate()
                .map_err(|e| BridgeError::Refused(format!("bad welcome: {e}")))?;
            if w.encoding != Encoding::Json && !opts.encodings.contains(&w.encoding) {
                return Err(BridgeError::Refused(format!(
                    "bad welcome: the {} encoding, which this peer did not offer",
                    w.encoding.name()
                )));
            }
            if w.nonce.is_empty() || w.nonce.len() > 64 {
                return Err(BridgeError::Refused(format!(
                    "bad welcome: a session nonce of {} characters",
                    w.nonce.len()
                )));
            }
            Ok(w)
        }
        Err(e) => Err(BridgeError::Refused(
            String::from_utf8_lossy(&e.payload().to_bytes()).into_owned(),
        )),
    }
}

/// An error and its sources, one line.
fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut next = e.source();
    while let Some(s) = next {
        text.push_str(": ");
        text.push_str(&s.to_string());
        next = s.source();
    }
    text
}

/// Publishes for a callback: a failure goes to the peer's main loop.
fn send<T: serde::Serialize>(p: &Publisher<'static>, msg: &T, tx: &Sender<PeerEvent>) {
    let r = encode(msg)
        .map_err(|e| format!("encoding: {e}"))
        .and_then(|b| p.put(b).wait().map_err(|e| format!("publishing: {e}")));
    if let Err(e) = r {
        let _ = tx.send(PeerEvent::Failed(e));
    }
}

/// What every peer keeps: its output publisher and its bookkeeping.
struct PeerState {
    /// The run's step encoding, from the welcome.
    encoding: Encoding,
    busy: Duration,
    expected: u64,
    rejected: Rejected,
    out: Publisher<'static>,
    run: String,
    /// The session nonce from the welcome: messages without it are a stranger's.
    nonce: String,
    tx: Sender<PeerEvent>,
    steps: Arc<AtomicU64>,
    /// Every message handled (steps, resets, probes): the peer's sign of life from the coordinator.
    progress: Arc<AtomicU64>,
    setup: Setup,
    /// See [`PeerOptions::checkpoint_every`].
    checkpoint_every: u64,
    /// `end` was read: nothing more is answered.
    ended: bool,
    /// The publisher of checkpoints (when they are sent).
    checkpoints: Option<Publisher<'static>>,
    role: Role,
}

impl PeerState {
    /// Publishes a step answer in the run's encoding (probes and resets go as JSON with [`send`]).
    fn send_step<T: serde::Serialize + crate::binary::Binary>(&self, msg: &T) {
        self.send_step_marked(msg, None);
    }

    /// [`Self::send_step`], noting `mark` of step k in the trace as the message is handed to zenoh
    /// (after the encoding, before the put: in the low-latency transport the put is the write).
    fn send_step_marked<T: serde::Serialize + crate::binary::Binary>(
        &self,
        msg: &T,
        mark: Option<(u64, crate::trace::Mark)>,
    ) {
        let r = crate::protocol::encode_step(msg, self.encoding)
            .map_err(|e| format!("encoding: {e}"))
            .and_then(|b| {
                if let Some((k, m)) = mark {
                    crate::trace::mark(k, m);
                }
                self.out.put(b).wait().map_err(|e| format!("publishing: {e}"))
            });
        if let Err(e) = r {
            let _ = self.tx.send(PeerEvent::Failed(e));
        }
    }

    /// Whether to take a checkpoint before step `k`.
    fn checkpoint_due(&self, k: u64) -> bool {
        self.checkpoint_every > 0 && k > 0 && k.is_multiple_of(self.checkpoint_every)
    }

    /// Sends a snapshot taken before step `k` (a failure ends the peer: its checkpoints are how
    /// the run survives it).
    fn send_checkpoint(&self, k: u64, snapshot: Option<Vec<u8>>) {
        let (Some(p), Some(bytes)) = (&self.checkpoints, snapshot) else {
            return;
        };
        let msg = crate::handover::CheckpointMsg {
            v: VERSION,
            run: self.run.clone(),
            nonce: self.nonce.clone(),
            role: self.role,
            k,
            state: crate::handover::encode_state(&bytes),
        };
        send(p, &msg, &self.tx);
    }

    /// The replacement's bookkeeping after a handover: the next step is `next`.
    fn resume_at(&mut self, next: u64) {
        self.expected = next;
        self.steps.store(next, Ordering::Release);
    }

    /// Step `expected` was answered.
    fn advance(&mut self) {
        self.expected += 1;
        self.steps.store(self.expected, Ordering::Release);
        self.alive();
    }

    fn alive(&self) {
        self.progress.fetch_add(1, Ordering::AcqRel);
    }

    /// A new episode: the next step is k = 0 again.
    fn reset(&mut self) {
        self.expected = 0;
        self.steps.store(0, Ordering::Release);
        self.alive();
    }
}

/// Why a factory could not build a component for a run's setup: any error, its source chain kept
/// (a `String` converts with `.into()` or `?`).
pub type BuildError = Box<dyn std::error::Error + Send + Sync + 'static>;

type Make<E> = Box<dyn FnMut(&Setup) -> Result<E, BuildError> + Send>;

struct EstimatorCore<E> {
    component: E,
    make: Make<E>,
    base: PeerState,
}

/// Builds a run's controller and, for a tunable one, holds its parameters: set by the tuner over
/// `pida/<run>/params`, taken at the next `reset`.
pub trait ControllerFactory: Send + 'static {
    /// The controller built.
    type Component: ControllerComponent + 'static;
    /// A controller for the run, with the parameters in force.
    fn build(&mut self, setup: &Setup) -> Result<Self::Component, BuildError>;
    /// The tunable parameters with their values and bounds; empty when there are none.
    fn parameters(&self) -> Vec<ParamSpec> {
        Vec::new()
    }
    /// Checks and keeps new values (for the next build); the error says which value is wrong.
    fn set_parameters(&mut self, values: &std::collections::BTreeMap<String, f64>) -> Result<(), String> {
        let _ = values;
        Err("this controller has no tunable parameters".into())
    }
}

/// A controller without parameters, built by a function of the setup.
struct FixedController<F>(F);

impl<C, F> ControllerFactory for FixedController<F>
where
    C: ControllerComponent + 'static,
    F: FnMut(&Setup) -> Result<C, BuildError> + Send + 'static,
{
    type Component = C;
    fn build(&mut self, setup: &Setup) -> Result<C, BuildError> {
        (self.0)(setup)
    }
}

struct ControllerCore<F: ControllerFactory> {
    component: F::Component,
    factory: F,
    base: PeerState,
    reference: Option<(f64, Setpoint)>,
    /// x̂ of the awaited step and the parameters estimated with it, if any.
    estimate: Option<([f64; 12], Option<[f64; 2]>)>,
    /// Under the Jacobi schedule, the x̂ (and parameters) of the last step, which this step's
    /// decision answers: the believed x₀ before step 0.
    held: ([f64; 12], Option<[f64; 2]>),
}

/// What a Jacobi controller answers at step 0: the belief the estimator starts from.
fn believed_start(setup: &Setup) -> ([f64; 12], Option<[f64; 2]>) {
    let mut x = [0.0; 12];
    x.copy_from_slice(setup.scenario.believed_initial_state().x.as_slice());
    (x, None)
}

/// Serves an estimator for one run: joins, builds the component from the run's setup with `make`,
/// answers every y_k with x̂_k until the coordinator ends the run. Errors when refused, when the
/// coordinator goes away or falls silent, or when `make` fails.
/// In episode mode `make` builds the estimator afresh at every reset.
pub fn serve_estimator<E: EstimatorComponent + 'static>(
    session: &Session,
    opts: &PeerOptions,
    make: impl FnMut(&Setup) -> Result<E, BuildError> + Send + 'static,
) -> Result<PeerReport, BridgeError> {
    let keys = Keys::new(&opts.run);
    let mut make: Make<E> = Box::new(make);
    serve(
        session,
        opts,
        Role::Estimator,
        &keys.estimate,
        |base| {
            Ok(EstimatorCore {
                component: make(&base.setup).map_err(|source| BridgeError::Build {
                    role: Role::Estimator,
                    source,
                })?,
                make,
                base,
            })
        },
        EstimatorCore::resume,
        &[(&keys.measurement, EstimatorCore::on_measurement)],
        None,
        |c| &c.base,
    )
}

/// Serves a controller for one run, as [`serve_estimator`] does an estimator.
pub fn serve_controller<C: ControllerComponent + 'static>(
    session: &Session,
    opts: &PeerOptions,
    make: impl FnMut(&Setup) -> Result<C, BuildError> + Send + 'static,
) -> Result<PeerReport, BridgeError> {
    serve_tunable_controller(session, opts, FixedController(make))
}

/// Serves a controller whose parameters a tuner may set (`pida/<run>/params`, see
/// `docs/protocol.md`); each `reset` builds it afresh with the parameters last set.
pub fn serve_tunable_controller<F: ControllerFactory>(
    session: &Session,
    opts: &PeerOptions,
    mut factory: F,
) -> Result<PeerReport, BridgeError> {
    let keys = Keys::new(&opts.run);
    serve(
        session,
        opts,
        Role::Controller,
        &keys.control,
        |base| {
            Ok(ControllerCore {
                component: factory.build(&base.setup).map_err(|source| BridgeError::Build {
                    role: Role::Controller,
                    source,
                })?,
                factory,
                held: believed_start(&base.setup),
                base,
                reference: None,
                estimate: None,
            })
        },
        ControllerCore::resume,
        &[
            (&keys.reference, ControllerCore::on_reference),
            (&keys.estimate, ControllerCore::on_estimate),
        ],
        Some((&keys.params, ControllerCore::on_params)),
        |c| &c.base,
    )
}

//! `--live[=ADDR]`: the run served to Foxglove (or any client of its WebSocket protocol) while it
//! flies: the channels of the MCAP output ([`crate::mcap_out::TOPICS`], same schemas, same JSON),
//! and during tuning `/tuning` (iteration, evaluations, best objective) with the episode being flown
//! on the flight's channels. (`--live=ADDR` with the `=`: a bare word after `--live` is a scenario.)
//!
//! Why the `foxglove` SDK: the protocol's handshake, channel advertisements, subscriptions and a
//! bounded per-client queue that drops the oldest message instead of blocking are its job, kept in
//! step with the Foxglove app by Foxglove; hand-writing them would add nothing.
//!
//! The run must not feel the view. The stepping thread only offers each step's frame to a one-slot
//! mailbox (`try_lock`, never a wait: if the publisher holds it, the frame is dropped) and goes on;
//! a publisher thread takes the newest frame at most `rate` times per second of wall time, encodes it
//! and logs it to the server, whose queue drops what a slow client cannot take. A flight running
//! 250× real time is therefore shown at `rate` frames per second, each one whole and in order; with
//! `--pace 1` the flight runs at real time and a viewer sees it as it would fly.
//!
//! A [`Live`] is a value: the command that wants a view starts one ([`LiveArgs::start`]) and hands
//! it to its flights as a sink ([`crate::fly::Sinks`]); dropping it stops the publisher and the
//! server.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::{Context as _, Result, msg};
use foxglove::{Context, RawChannel, Schema, WebSocketServerHandle};

use crate::mcap_out::{Frame, TOPICS, schemas};

/// The live view's options (`fly`, `bridge`, `paper`, `tune`, `observe`).
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct LiveArgs {
    /// Serve the run live over the Foxglove WebSocket protocol (default address 127.0.0.1:8765;
    /// port 0 picks a free one, printed): the MCAP's channels, at most --live-rate frames a second.
    #[cfg_attr(feature = "cli", arg(long, value_name = "ADDR", num_args = 0..=1, require_equals = true,
          default_missing_value = DEFAULT_ADDR))]
    pub live: Option<String>,
    /// Frames a second the live view publishes at most (the run is never slowed by it).
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 100.0, value_name = "HZ"))]
    pub live_rate: f64,
    /// With --live: start only once a viewer has connected (bounded by --startup-timeout, or 60 s).
    #[cfg_attr(feature = "cli", arg(long, requires = "live"))]
    pub live_wait: bool,
}

impl Default for LiveArgs {
    fn default() -> Self {
        Self {
            live: None,
            live_rate: 100.0,
            live_wait: false,
        }
    }
}

impl LiveArgs {
    /// The live view if asked (`tuning` adds `/tuning`), once a viewer is there with --live-wait
    /// (at most `wait`).
    pub fn start(&self, tuning: bool, wait: Duration, cancel: &AtomicBool) -> Result<Option<Live>> {
        let Some(addr) = &self.live else {
            return Ok(None);
        };
        let live = Live::start(addr, self.live_rate, tuning)?;
        if tuning {
            live.tuning_mode();
        }
        if self.live_wait {
            live.wait_for_viewer(wait, cancel)?;
        }
        Ok(Some(live))
    }
}

/// A tuning problem whose evaluations are shown live, one episode at a time: an evaluation that
/// finds the view free flies with its samples offered to it (the same cost: watching changes no
/// bit), the others fly unseen. With workers, only the local evaluations can be shown.
pub struct Watched<'a> {
    /// The problem.
    pub problem: &'a sim::tuning::TuningProblem,
    /// Where batches go when not on this process's rayon pool (`--workers`).
    pub batches: Option<&'a dyn tuner::Objective>,
    /// The view.
    pub live: &'a Live,
}

impl tuner::Objective for Watched<'_> {
    fn dim(&self) -> usize {
        self.problem.dim()
    }
    fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.problem.bounds()
    }
    fn eval(&self, x: &[f64], seed: u64) -> f64 {
        let p = self.problem;
        if !self.live.claim() {
            return p.eval(x, seed);
        }
        let period = p.scenario.period;
        let gains = sim::tuning::with_values(&p.base, &p.bounds, x);
        let cost = p.cost_watched(&gains, seed, &mut |s| {
            let f = Frame::of(s);
            self.live.offer(f, f.ns(period));
        });
        self.live.release();
        cost
    }
    fn eval_batch(&self, jobs: &[(&[f64], u64)]) -> Vec<f64> {
        use rayon::prelude::*;
        match self.batches {
            Some(b) => b.eval_batch(jobs),
            None => jobs.par_iter().map(|(x, seed)| self.eval(x, *seed)).collect(),
        }
    }
}

/// The address `--live` serves on when none is given.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// What the stepping thread leaves for the publisher.
#[derive(Default)]
struct Mailbox {
    frame: Option<(Frame, u64)>,
    tuning: Option<serde_json::Value>,
}

/// A live view: a WebSocket server and its publisher thread, both stopped when it is dropped.
pub struct Live {
    /// Held: the channels close when their context goes.
    _context: Arc<Context>,
    /// `None` once stopped.
    server: Option<WebSocketServerHandle>,
    /// Asks the publisher to end; joined on drop.
    stop: Arc<AtomicBool>,
    publisher: Option<std::thread::JoinHandle<()>>,
    mailbox: Arc<Mutex<Mailbox>>,
    /// Frames offered and frames published, for the closing line.
    offered: Arc<AtomicU64>,
    published: Arc<AtomicU64>,
    /// Log time = wall clock instead of simulation time (tuning: episodes overlap in time).
    wall_clock: Arc<AtomicBool>,
    /// Claimed by the tuning episode being shown.
    showing: AtomicBool,
}

impl Drop for Live {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(p) = self.publisher.take() {
            let _ = p.join();
        }
        if let Some(server) = self.server.take() {
            drop(server.stop());
        }
    }
}

impl Live {
    /// Starts a view on `addr` (`host:port`; port 0 picks a free one), publishing at most `rate`
    /// frames per second (and `/tuning` if `tuning`); prints where it serves.
    pub fn start(addr: &str, rate: f64, tuning: bool) -> Result<Live> {
        if !(rate.is_finite() && rate > 0.0 && rate <= 10_000.0) {
            return Err(msg!(
                "--live-rate must be in (0, 10000] frames per second, not {rate}"
            ));
        }
        let (host, port) = addr
            .rsplit_once(':')
            .and_then(|(h, p)| {
                Some((
                    h.trim_start_matches('[').trim_end_matches(']'),
                    p.parse::<u16>().ok()?,
                ))
            })
            .with_context(|| format!("--live {addr}: not HOST:PORT"))?;
        let ctx = Context::new();
        let mut channels = Vec::new();
        for (topic, (name, schema)) in TOPICS.iter().zip(schemas()) {
            channels.push(channel(&ctx, topic, name, schema)?);
        }
        let tuning = match tuning {
            true => Some(channel(&ctx, "/tuning", "pida.Tuning", tuning_schema())?),
            false => None,
        };
        let server = ctx
            .websocket_server()
            .name("pida-cosim")
            .bind(host, port)
            // A few seconds of frames at most; a client that falls further behind loses the oldest.
            .message_backlog_size(1024)
            .start_blocking()
            .map_err(|e| msg!("--live {addr}: cannot serve: {e}"))?;
        let mailbox = Arc::new(Mutex::new(Mailbox::default()));
        let published = Arc::new(AtomicU64::new(0));
        let (stop, wall_clock) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicBool::new(false)));
        let period = Duration::from_secs_f64(1.0 / rate);
        let publisher = {
            let publisher = Publisher {
                mailbox: mailbox.clone(),
                channels,
                tuning,
                wall: wall_clock.clone(),
                stop: stop.clone(),
                published: published.clone(),
            };
            std::thread::Builder::new()
                .name("live-view".into())
                .spawn(move || publisher.run(period))
                .context("starting the live view's publisher")?
        };
        let live = Live {
            _context: ctx,
            server: Some(server),
            stop,
            publisher: Some(publisher),
            mailbox,
            offered: Arc::default(),
            published,
            wall_clock,
            showing: AtomicBool::new(false),
        };
        eprintln!(
            "live view: ws://{host}:{} (Foxglove: Open connection, Foxglove WebSocket; layout examples/foxglove/pida.json)",
            live.port()
        );
        Ok(live)
    }
}

fn channel(ctx: &Arc<Context>, topic: &str, name: &str, schema: Vec<u8>) -> Result<Arc<RawChannel>> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(name, "jsonschema", schema))
        .build_raw()
        .map_err(|e| msg!("live view channel {topic}: {e}"))
}

fn tuning_schema() -> Vec<u8> {
    serde_json::json!({"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "pida.Tuning",
        "type": "object", "properties": {
            "iteration": {"type": "integer"}, "evaluations": {"type": "integer"},
            "best": {"type": "number"}}})
    .to_string()
    .into_bytes()
}

/// The publisher thread's side of a [`Live`].
struct Publisher {
    mailbox: Arc<Mutex<Mailbox>>,
    channels: Vec<Arc<RawChannel>>,
    tuning: Option<Arc<RawChannel>>,
    wall: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    published: Arc<AtomicU64>,
}

impl Publisher {
    fn run(self, period: Duration) {
        let Self {
            mailbox,
            channels,
            tuning,
            wall,
            stop,
            published,
        } = self;
        let mut next = Instant::now();
        while !stop.load(Ordering::Acquire) {
            next += period;
            if let Some(wait) = next.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            } else {
                next = Instant::now();
            }
            let (frame, tune) = match mailbox.lock() {
                Ok(mut m) => (m.frame.take(), m.tuning.take()),
                Err(_) => return,
            };
            if let (Some(t), Some(c)) = (tune, &tuning)
                && let Ok(bytes) = serde_json::to_vec(&t)
            {
                c.log(&bytes);
            }
            let Some((frame, ns)) = frame else {
                continue;
            };
            let wall = wall.load(Ordering::Relaxed);
            let Ok(messages) = frame.messages(ns) else {
                continue;
            };
            let meta = foxglove::PartialMetadata {
                log_time: (!wall).then_some(ns),
            };
            for (c, m) in channels.iter().zip(messages) {
                if let Some(m) = m {
                    c.log_with_meta(&m, meta);
                }
            }
            published.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl Live {
    /// The port served on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, WebSocketServerHandle::port)
    }

    /// Viewers connected now.
    pub fn clients(&self) -> usize {
        self.server
            .as_ref()
            .map_or(0, WebSocketServerHandle::client_count)
    }

    /// Leaves `frame` (at `ns`, simulation time) for the publisher unless it is busy (then the frame
    /// is dropped: the run never waits for the view).
    pub fn offer(&self, frame: Frame, ns: u64) {
        offer(&self.mailbox, &self.offered, frame, ns);
    }

    /// What another thread offers frames through (an observer's telemetry feed).
    pub fn feeder(&self) -> Feeder {
        Feeder {
            mailbox: self.mailbox.clone(),
            offered: self.offered.clone(),
        }
    }

    /// Frames offered, and frames published.
    pub fn counts(&self) -> (u64, u64) {
        (
            self.offered.load(Ordering::Relaxed),
            self.published.load(Ordering::Relaxed),
        )
    }

    /// Waits up to `limit` for a first viewer (`--live-wait`).
    /// `cancel` ends the wait as [`crate::Error::Interrupted`].
    pub fn wait_for_viewer(&self, limit: Duration, cancel: &AtomicBool) -> Result<()> {
        let start = Instant::now();
        eprintln!(
            "live view: waiting for a viewer (up to {:.0} s)",
            limit.as_secs_f64()
        );
        while self.clients() == 0 {
            if start.elapsed() > limit {
                return Err(msg!(
                    "--live-wait: no viewer connected to port {} within {:.0} s",
                    self.port(),
                    limit.as_secs_f64()
                ));
            }
            if cancel.load(Ordering::SeqCst) {
                return Err(crate::Error::Interrupted("waiting for a viewer".into()));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        // The client subscribes right after its connection: give it that moment.
        std::thread::sleep(Duration::from_millis(300));
        Ok(())
    }

    /// Tuning: log time becomes wall-clock time (episodes flown in parallel each start at t = 0).
    pub fn tuning_mode(&self) {
        self.wall_clock.store(true, Ordering::Relaxed);
    }

    /// Tuning progress for `/tuning`.
    pub fn tuning(&self, iteration: usize, evaluations: u64, best: f64) {
        if let Ok(mut m) = self.mailbox.lock() {
            m.tuning = Some(
                serde_json::json!({"iteration": iteration, "evaluations": evaluations,
                "best": best}),
            );
        }
    }

    /// Claims the view for one tuning episode (the one being shown); `false` if another has it.
    pub fn claim(&self) -> bool {
        self.showing
            .compare_exchange(false, true, Ordering::AcqRel, Ordering::Relaxed)
            .is_ok()
    }

    /// Releases what [`Live::claim`] took.
    pub fn release(&self) {
        self.showing.store(false, Ordering::Release);
    }
}

fn offer(mailbox: &Mutex<Mailbox>, offered: &AtomicU64, frame: Frame, ns: u64) {
    offered.fetch_add(1, Ordering::Relaxed);
    if let Ok(mut m) = mailbox.try_lock() {
        m.frame = Some((frame, ns));
    }
}

/// A [`Live`]'s mailbox for a thread of its own: frames it offers count as the view's.
#[derive(Clone)]
pub struct Feeder {
    mailbox: Arc<Mutex<Mailbox>>,
    offered: Arc<AtomicU64>,
}

impl Feeder {
    /// As [`Live::offer`].
    pub fn offer(&self, frame: Frame, ns: u64) {
        offer(&self.mailbox, &self.offered, frame, ns);
    }
}

/// `--pace X`: holds the flight to at most X× real time (0: as fast as it goes).
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    /// Set at the first step (a run's start-up is not flight time).
    start: Option<(Instant, f64)>,
    pace: f64,
}

impl Pacer {
    /// A pacer; `pace` is validated by the option's parser.
    pub fn new(pace: f64) -> Self {
        Self { start: None, pace }
    }

    /// Sleeps until t (simulation seconds) is due.
    pub fn wait(&mut self, t: f64) {
        if self.pace > 0.0 {
            let (start, t0) = *self.start.get_or_insert((Instant::now(), t));
            let due = Duration::try_from_secs_f64((t - t0) / self.pace).unwrap_or_default();
            if let Some(left) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(left);
            }
        }
    }
}

/// The closing line of a command that served a live view, once its last frame went out (so a
/// viewer's last frame is the flight's last step).
pub fn report(live: Option<&Live>) {
    if let Some(l) = live {
        let start = Instant::now();
        while start.elapsed() < Duration::from_millis(500)
            && l.mailbox
                .lock()
                .is_ok_and(|m| m.frame.is_some() || m.tuning.is_some())
        {
            std::thread::sleep(Duration::from_millis(2));
        }
        // The server's queue goes out on its own threads.
        std::thread::sleep(Duration::from_millis(100));
        let (offered, published) = l.counts();
        eprintln!(
            "live view: {published} of {offered} frames published ({} viewer(s) connected at the end)",
            l.clients()
        );
    }
}

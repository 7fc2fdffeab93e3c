//! The tuner's side of episode mode: a peer that joins a run as `tuner`, reads and sets the
//! controller's parameters (`pida/<run>/params`), asks the coordinator for episodes
//! (`pida/<run>/episode`) and collects each episode's telemetry, from which the caller scores it.
//! What it scores and how it searches is the caller's business (the CLI runs SDSA).

use std::collections::BTreeMap;
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use zenoh::Session;
use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::query::Querier;

use crate::peer::{PeerOptions, join};
use crate::protocol::{
    EpisodeOp, EpisodeReply, EpisodeRequest, Keys, Kind, ParamSpec, ParamsOp, ParamsReply, ParamsRequest,
    Role, Setup, TelemetryMsg, VERSION, Welcome, decode, decode_in, encode,
};
use crate::{BridgeError, zerr};

/// One episode as the telemetry told it.
#[derive(Debug, Clone)]
pub struct EpisodeTrace {
    /// The episode number.
    pub episode: u64,
    /// Step records k = 0, 1, … in order.
    pub records: Vec<TelemetryMsg>,
    /// `completed`, or why the FMU stopped it.
    pub status: String,
}

impl EpisodeTrace {
    /// Whether every step ran.
    pub fn completed(&self) -> bool {
        self.status == "completed"
    }
}

/// A joined tuner.
pub struct Tuner {
    run: String,
    /// The session nonce from the welcome.
    nonce: String,
    setup: Setup,
    params: Querier<'static>,
    episodes: Querier<'static>,
    telemetry: Receiver<Vec<u8>>,
    _sub: Subscriber<()>,
    _token: LivelinessToken,
    startup_timeout: Duration,
    /// Longest wait for the controller's answer to a parameters query (the peers' reply time-out).
    reply_timeout: Duration,
    episode_timeout: Duration,
    next: u64,
}

impl Tuner {
    /// Joins run `opts.run` as its tuner. `episode_timeout` bounds one whole episode.
    pub fn join(
        session: &Session,
        opts: &PeerOptions,
        episode_timeout: Duration,
    ) -> Result<Self, BridgeError> {
        let keys = Keys::new(&opts.run);
        // Telemetry first, so the coordinator knows this subscriber before the first episode.
        let (sub, telemetry) = crate::observer::telemetry(session, &opts.run)?;
        let Welcome { setup, nonce, .. } = join(session, Role::Tuner, opts)?;
        let token = session
            .liveliness()
            .declare_token(keys.alive(Role::Tuner))
            .wait()
            .map_err(zerr("declaring the tuner's liveliness token"))?;
        let querier = |key: &str, timeout: Duration| {
            session
                .declare_querier(key.to_owned())
                .timeout(timeout)
                .wait()
                .map_err(zerr("declaring a querier"))
        };
        Ok(Self {
            run: opts.run.clone(),
            nonce,
            setup,
            params: querier(&keys.params, opts.timeout)?,
            episodes: querier(&keys.episode, episode_timeout)?,
            telemetry,
            _sub: sub,
            _token: token,
            startup_timeout: opts.startup_timeout,
            reply_timeout: opts.timeout,
            episode_timeout,
            next: 0,
        })
    }

    /// The run's setup, as the coordinator handed it.
    pub fn setup(&self) -> &Setup {
        &self.setup
    }

    /// `e`, with the coordinator's reason when it aborted the run meanwhile (its telemetry `end`
    /// record says why; waited for briefly): a peer that died between episodes is seen first by
    /// whoever queried it, but only the coordinator names it.
    fn with_reason(&self, e: BridgeError) -> BridgeError {
        let until = Instant::now() + Duration::from_millis(500);
        while let Some(left) = until.checked_duration_since(Instant::now()) {
            let Ok(bytes) = self.telemetry.recv_timeout(left) else {
                break;
            };
            if let Ok(m) = decode_in::<TelemetryMsg>(&bytes, &self.run, &self.nonce)
                && m.kind == Kind::End
                && m.episode.is_none()
                && let Some(status) = m.status.filter(|s| s.starts_with("aborted"))
            {
                return BridgeError::Peer(format!("{e}; the coordinator {status}"));
            }
        }
        e
    }

    /// Waits until `q` reaches a queryable; `what` names it in the error.
    fn matched(&self, q: &Querier<'static>, what: &str) -> Result<(), BridgeError> {
        let deadline = Instant::now() + self.startup_timeout;
        while !q.matching_status().wait().map(|m| m.matching()).unwrap_or(false) {
            if Instant::now() > deadline {
                return Err(BridgeError::Startup(format!(
                    "run `{}`: nobody answers on {} within {:?}: {what}",
                    self.run,
                    q.key_expr(),
                    self.startup_timeout
                )));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(())
    }

    fn ask(q: &Querier<'static>, body: Vec<u8>, limit: Duration, what: &str) -> Result<Vec<u8>, BridgeError> {
        let replies = q.get().payload(body).wait().map_err(zerr("sending a query"))?;
        let reply = replies
            .recv_timeout(limit)
            .map_err(|_| BridgeError::Peer(format!("{what}: the answering peer went away without a reply")))?
            .ok_or_else(|| BridgeError::Peer(format!("{what}: no reply within {limit:?}")))?;
        match reply.result() {
            Ok(s) => Ok(s.payload().to_bytes().into_owned()),
            Err(e) => Err(BridgeError::Refused(format!(
                "{what}: {}",
                String::from_utf8_lossy(&e.payload().to_bytes())
            ))),
        }
    }

    fn params_query(
        &self,
        op: ParamsOp,
        values: BTreeMap<String, f64>,
    ) -> Result<Vec<ParamSpec>, BridgeError> {
        self.matched(
            &self.params,
            "the controller exposes no parameters (a controller peer that can be tuned serves this key)",
        )?;
        let body = encode(&ParamsRequest {
            v: VERSION,
            run: self.run.clone(),
            nonce: self.nonce.clone(),
            op,
            values,
        })
        .map_err(|e| BridgeError::Encode(e.to_string()))?;
        let what = match op {
            ParamsOp::Describe => "describing the controller's parameters",
            ParamsOp::Set => "setting the controller's parameters",
        };
        let bytes =
            Self::ask(&self.params, body, self.reply_timeout, what).map_err(|e| self.with_reason(e))?;
        let r: ParamsReply =
            decode(&bytes, &self.run).map_err(|e| BridgeError::Peer(format!("{what}: bad reply: {e}")))?;
        Ok(r.params)
    }

    /// The controller's parameters with their values and bounds.
    pub fn describe(&self) -> Result<Vec<ParamSpec>, BridgeError> {
        self.params_query(ParamsOp::Describe, BTreeMap::new())
    }

    /// Sets parameters for the next episode; returns every parameter as the controller now holds it.
    pub fn set(&self, values: BTreeMap<String, f64>) -> Result<Vec<ParamSpec>, BridgeError> {
        self.params_query(ParamsOp::Set, values)
    }

    fn episode_query(&self, op: EpisodeOp, episode: u64) -> Result<EpisodeReply, BridgeError> {
        self.matched(&self.episodes, "the coordinator is not in episode mode")?;
        let body = encode(&EpisodeRequest {
            v: VERSION,
            run: self.run.clone(),
            nonce: self.nonce.clone(),
            op,
            episode,
        })
        .map_err(|e| BridgeError::Encode(e.to_string()))?;
        let bytes = Self::ask(
            &self.episodes,
            body,
            self.episode_timeout,
            &format!("episode {episode}"),
        )?;
        decode(&bytes, &self.run).map_err(|e| BridgeError::Peer(format!("episode {episode}: bad reply: {e}")))
    }

    /// Runs one episode and returns its telemetry. An error when the coordinator refuses, a record is
    /// missing, or the episode does not end within the episode time-out.
    pub fn episode(&mut self) -> Result<EpisodeTrace, BridgeError> {
        let e = self.next;
        self.next += 1;
        let reply = self.episode_query(EpisodeOp::Run, e)?;
        // `samples` comes from the network: preallocate a bounded amount and let the records grow
        // (a scenario may have up to scenario::MAX_STEPS steps; a record is a few hundred bytes).
        let cap = usize::try_from(reply.samples.min(1 << 16)).unwrap_or(0);
        let mut records = Vec::with_capacity(cap);
        let deadline = Instant::now() + self.episode_timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let bytes = self.telemetry.recv_timeout(left).map_err(|_| {
                BridgeError::Peer(format!(
                    "episode {e}: the telemetry stopped after {} records",
                    records.len()
                ))
            })?;
            let Ok(m) = decode_in::<TelemetryMsg>(&bytes, &self.run, &self.nonce) else {
                continue;
            };
            if m.episode != Some(e) {
                continue;
            }
            match m.kind {
                Kind::Step => {
                    if m.k != records.len() as u64 {
                        return Err(BridgeError::Peer(format!(
                            "episode {e}: telemetry record {} arrived after {} records: records were lost",
                            m.k,
                            records.len()
                        )));
                    }
                    records.push(m);
                }
                Kind::End => {
                    if records.len() as u64 != reply.samples {
                        return Err(BridgeError::Peer(format!(
                            "episode {e}: {} telemetry records for {} samples",
                            records.len(),
                            reply.samples
                        )));
                    }
                    return Ok(EpisodeTrace {
                        episode: e,
                        records,
                        status: reply.status,
                    });
                }
                _ => {}
            }
        }
    }

    /// Ends the run: the coordinator tells the peers, who leave.
    pub fn finish(self) -> Result<(), BridgeError> {
        self.episode_query(EpisodeOp::Finish, self.next).map(|_| ())
    }
}

//! The replay driver: the recorded inputs of one component fed to a live one, its outputs compared
//! with the recording's, and where they first differ reported.

use std::sync::mpsc::channel;
use std::time::{Duration, Instant};

use zenoh::Session;
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use super::Recording;
use crate::protocol::{
    Channel, ControlMsg, EstimateMsg, Keys, Kind, MeasurementMsg, ReferenceMsg, Role, Setup, decode_in,
    encode,
};
use crate::{BridgeError, zerr};

/// Where a replayed component first differed.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// Step.
    pub k: u64,
    /// What was recorded.
    pub recorded: String,
    /// What the live component answered.
    pub live: String,
}

/// The outcome of a replay.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// Steps replayed.
    pub steps: u64,
    /// Steps whose output differed.
    pub differing: u64,
    /// The first of them.
    pub first: Option<Difference>,
}

impl std::fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.first {
            None => write!(f, "identical, {} steps", self.steps),
            Some(d) => write!(
                f,
                "differs first at step {} ({} of {} steps differ): recorded {}, live {}",
                d.k, self.differing, self.steps, d.recorded, d.live
            ),
        }
    }
}

/// Feeds the recorded inputs of `role` (estimator: y_k; controller: r_k and x̂_k) to the live peer
/// that joins run `run` (with `setup`, the recorded one or a variant), compares each answer with the
/// recorded one bit for bit, and reports. The replay is open loop: every input is the recorded one.
pub fn replay(
    session: &Session,
    rec: &Recording,
    role: Role,
    setup: &Setup,
    run: &str,
    timeout: Duration,
) -> Result<ReplayReport, BridgeError> {
    crate::protocol::check_run_id(run).map_err(BridgeError::Config)?;
    if role == Role::Bridge {
        return Err(BridgeError::Config(
            "replay a component: estimator or controller".into(),
        ));
    }
    let desk = Desk::open(session, role, setup, run)?;
    desk.await_ready(timeout)?;
    let mut report = ReplayReport {
        steps: 0,
        differing: 0,
        first: None,
    };
    let n_steps = rec.messages.iter().map(|(k, _, _)| *k).max().map_or(0, |k| k + 1);
    for k in 0..n_steps {
        let Some(recorded) = rec.find(k, desk.output) else {
            break;
        };
        for (channel, p) in &desk.pubs {
            let bytes = rec.find(k, *channel).ok_or_else(|| {
                BridgeError::Config(format!("the recording has no `{}` at step {k}", channel.suffix()))
            })?;
            p.put(rerun(bytes, *channel, run, &desk.nonce)?)
                .wait()
                .map_err(zerr("publishing"))?;
        }
        let live = desk.answer(k, timeout, setup.period)?;
        report.steps += 1;
        let (a, b) = (payload(recorded, role)?, payload(&live, role)?);
        if a != b {
            report.differing += 1;
            if report.first.is_none() {
                report.first = Some(Difference {
                    k,
                    recorded: a,
                    live: b,
                });
            }
        }
    }
    desk.end(report.steps)?;
    Ok(report)
}

/// The replay as the live peer's coordinator: a session nonce of its own, the join desk serving the
/// replayed role only, publishers of the inputs it is fed and a subscriber of its output. Events on
/// `rx`: `(true, bytes)` an output, `(false, [1|0])` the peer's liveliness coming or going.
struct Desk<'s> {
    run: String,
    nonce: String,
    role: Role,
    /// The replayed component's output, and the channel its probe goes on.
    output: Channel,
    probed: Channel,
    pubs: Vec<(Channel, zenoh::pubsub::Publisher<'s>)>,
    rx: std::sync::mpsc::Receiver<(bool, Vec<u8>)>,
    _subscribers: [zenoh::pubsub::Subscriber<()>; 2],
    _token: zenoh::liveliness::LivelinessToken,
    _join: zenoh::query::Queryable<()>,
}

impl<'s> Desk<'s> {
    fn open(session: &'s Session, role: Role, setup: &Setup, run: &str) -> Result<Self, BridgeError> {
        let keys = Keys::new(run);
        let nonce = crate::protocol::new_nonce();
        let (output, inputs, probed): (Channel, &[Channel], Channel) = match role {
            Role::Estimator => (Channel::Estimate, &[Channel::Measurement], Channel::Measurement),
            _ => (
                Channel::Control,
                &[Channel::Reference, Channel::Estimate],
                Channel::Estimate,
            ),
        };
        let (tx, rx) = channel::<(bool, Vec<u8>)>();
        let t = tx.clone();
        let out = session
            .declare_subscriber(output.key(&keys).to_owned())
            .callback(move |s| {
                let _ = t.send((true, s.payload().to_bytes().into_owned()));
            })
            .wait()
            .map_err(zerr("subscribing to the output"))?;
        let alive = session
            .liveliness()
            .declare_subscriber(keys.alive(role))
            .history(true)
            .callback(move |s| {
                let _ = tx.send((false, vec![u8::from(s.kind() == SampleKind::Put)]));
            })
            .wait()
            .map_err(zerr("watching the peer"))?;
        let mut pubs = Vec::new();
        for channel in inputs {
            pubs.push((
                *channel,
                session
                    .declare_publisher(channel.key(&keys).clone())
                    .congestion_control(CongestionControl::Block)
                    .wait()
                    .map_err(zerr("declaring a publisher"))?,
            ));
        }
        let token = session
            .liveliness()
            .declare_token(keys.alive(Role::Bridge))
            .wait()
            .map_err(zerr("declaring the token"))?;
        let join = crate::coordinator::joins::JoinDesk {
            joins: Default::default(),
            setup: setup.clone(),
            run: run.to_owned(),
            nonce: nonce.clone(),
            serves: vec![role],
            // The recorded messages are JSON, and so is what the replayed peer sends back.
            encoding: crate::protocol::Encoding::Json,
            // A replay is a debugging tool: whichever mode the replayed peer uses.
            low_latency: None,
            // Readiness is the peer's liveliness token and the matched publishers, as for the
            // coordinator.
            on_join: Box::new(|_, _, _, _| {}),
            on_standby: None,
        }
        .declare(session, &keys)?;
        Ok(Self {
            run: run.to_owned(),
            nonce,
            role,
            output,
            probed,
            pubs,
            rx,
            _subscribers: [out, alive],
            _token: token,
            _join: join,
        })
    }

    /// Ready: the peer is alive and every input publisher matched; then one probe round trip.
    fn await_ready(&self, timeout: Duration) -> Result<(), BridgeError> {
        let (run, nonce, role) = (self.run.as_str(), self.nonce.as_str(), self.role);
        let deadline = Instant::now() + Duration::from_secs(30).max(timeout);
        let mut alive = false;
        let mut n = 0u64;
        loop {
            if Instant::now() > deadline {
                return Err(BridgeError::Startup(format!(
                    "no {role} answered the replay of run `{run}`"
                )));
            }
            let matched = self
                .pubs
                .iter()
                .all(|(_, p)| p.matching_status().wait().map(|m| m.matching()).unwrap_or(false));
            if alive && matched {
                n += 1;
                let bytes = probe(self.probed, run, nonce, n)?;
                for (channel, p) in &self.pubs {
                    if *channel == self.probed {
                        p.put(bytes.clone()).wait().map_err(zerr("probing"))?;
                    }
                }
            }
            let until = Instant::now() + Duration::from_millis(100);
            while let Some(left) = until.checked_duration_since(Instant::now()) {
                match self.rx.recv_timeout(left) {
                    Ok((false, up)) => alive = up == [1],
                    Ok((true, b)) => {
                        if let Ok((Kind::Probe, k)) = kind_and_k(&b, run, nonce, role)
                            && k == n
                        {
                            return Ok(());
                        }
                    }
                    Err(_) => break,
                }
            }
        }
    }

    /// The live peer's answer to step k, within `timeout`.
    fn answer(&self, k: u64, timeout: Duration, period: f64) -> Result<Vec<u8>, BridgeError> {
        let aborted = |why: String| BridgeError::Aborted {
            role: self.role,
            name: String::new(),
            k,
            t: k as f64 * period,
            why,
        };
        let until = Instant::now() + timeout;
        loop {
            let left = until.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(left) {
                Ok((false, up)) if up == [0] => return Err(aborted("the replayed peer went away".into())),
                Ok((false, _)) => {}
                Ok((true, b)) => match kind_and_k(&b, &self.run, &self.nonce, self.role) {
                    Ok((Kind::Step, got)) if got == k => return Ok(b),
                    _ => {}
                },
                Err(_) => return Err(aborted(format!("no answer within {timeout:?}"))),
            }
        }
    }

    /// Ends the peer's run after `steps` steps, then lets the peer leave before our token goes.
    fn end(&self, steps: u64) -> Result<(), BridgeError> {
        let (run, nonce) = (self.run.as_str(), self.nonce.as_str());
        for (channel, p) in &self.pubs {
            let end = match channel {
                Channel::Measurement => encode(&MeasurementMsg::bare(run, nonce, Kind::End, steps, 0.0)),
                Channel::Reference => encode(&ReferenceMsg::bare(run, nonce, Kind::End, steps, 0.0)),
                // The coordinator ends a run on r and y only.
                Channel::Estimate | Channel::Control => continue,
            }
            .map_err(|e| BridgeError::Encode(e.to_string()))?;
            p.put(end).wait().map_err(zerr("ending"))?;
        }
        let until = Instant::now() + Duration::from_secs(2);
        while let Some(left) = until.checked_duration_since(Instant::now()) {
            match self.rx.recv_timeout(left) {
                Ok((false, up)) if up == [0] => break,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        Ok(())
    }
}

fn probe(channel: Channel, run: &str, nonce: &str, n: u64) -> Result<Vec<u8>, BridgeError> {
    let r = match channel {
        Channel::Measurement => encode(&MeasurementMsg::bare(run, nonce, Kind::Probe, n, 0.0)),
        Channel::Estimate => encode(&EstimateMsg::bare(run, nonce, Kind::Probe, n, 0.0)),
        Channel::Reference => encode(&ReferenceMsg::bare(run, nonce, Kind::Probe, n, 0.0)),
        Channel::Control => encode(&ControlMsg::bare(run, nonce, Kind::Probe, n, 0.0)),
    };
    r.map_err(|e| BridgeError::Encode(e.to_string()))
}

fn kind_and_k(bytes: &[u8], run: &str, nonce: &str, role: Role) -> Result<(Kind, u64), BridgeError> {
    let err = |e: crate::protocol::Reject| BridgeError::Peer(e.to_string());
    Ok(match role {
        Role::Estimator => {
            let m: EstimateMsg = decode_in(bytes, run, nonce).map_err(err)?;
            (m.kind, m.k)
        }
        _ => {
            let m: ControlMsg = decode_in(bytes, run, nonce).map_err(err)?;
            (m.kind, m.k)
        }
    })
}

/// A recorded message re-addressed to the replay's run and session.
fn rerun(bytes: &[u8], channel: Channel, run: &str, nonce: &str) -> Result<Vec<u8>, BridgeError> {
    let bad =
        |e: serde_json::Error| BridgeError::Config(format!("recorded `{}` message: {e}", channel.suffix()));
    let enc = |e: serde_json::Error| BridgeError::Encode(e.to_string());
    match channel {
        Channel::Measurement => {
            let mut m: MeasurementMsg = serde_json::from_slice(bytes).map_err(bad)?;
            m.run = run.to_owned();
            m.nonce = nonce.to_owned();
            encode(&m).map_err(enc)
        }
        Channel::Reference => {
            let mut m: ReferenceMsg = serde_json::from_slice(bytes).map_err(bad)?;
            m.run = run.to_owned();
            m.nonce = nonce.to_owned();
            encode(&m).map_err(enc)
        }
        Channel::Estimate => {
            let mut m: EstimateMsg = serde_json::from_slice(bytes).map_err(bad)?;
            m.run = run.to_owned();
            m.nonce = nonce.to_owned();
            encode(&m).map_err(enc)
        }
        Channel::Control => {
            let mut m: ControlMsg = serde_json::from_slice(bytes).map_err(bad)?;
            m.run = run.to_owned();
            m.nonce = nonce.to_owned();
            encode(&m).map_err(enc)
        }
    }
}

/// The output's payload as an exact text (Debug prints every f64 exactly): what is compared.
fn payload(bytes: &[u8], role: Role) -> Result<String, BridgeError> {
    let bad = |e: serde_json::Error| BridgeError::Peer(format!("output: {e}"));
    Ok(match role {
        Role::Estimator => {
            let m: EstimateMsg = serde_json::from_slice(bytes).map_err(bad)?;
            format!("x̂ {:?}", m.estimate)
        }
        _ => {
            let m: ControlMsg = serde_json::from_slice(bytes).map_err(bad)?;
            format!("u {:?} {:?}", m.thrust, m.command)
        }
    })
}

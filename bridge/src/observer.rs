//! An observer of a run from anywhere on the zenoh network: the run's telemetry
//! (`pida/<run>/telemetry`), every record validated before it is believed.
//!
//! The observer does not join (the run owes it nothing and cannot be slowed by it: the coordinator
//! encodes telemetry only while someone subscribes, and publishes without waiting). It learns the
//! session nonce from the first valid record and then refuses records of another nonce as a
//! stranger's; a forger that speaks first is the limit of that rule, which authentication and access
//! control close (`docs/security.md`).

use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::Duration;

use zenoh::Session;
use zenoh::Wait;
use zenoh::pubsub::Subscriber;

use crate::protocol::{Keys, Rejected, TelemetryMsg, decode};
use crate::{BridgeError, zerr};

/// A telemetry record is about a kilobyte; anything far larger is refused unread.
pub const MAX_RECORD_BYTES: usize = 64 * 1024;

/// A subscription to one run's telemetry.
pub struct Observer {
    gate: Gate,
    rx: Receiver<Vec<u8>>,
    _sub: Subscriber<()>,
}

/// What decides whether a record is believed: its size, the run's envelope, finite numbers, and
/// the nonce learnt from the first valid record.
#[derive(Debug)]
pub struct Gate {
    run: String,
    nonce: Option<String>,
    /// Records refused, by reason.
    pub rejected: Rejected,
    /// Records refused for their size.
    pub oversized: u64,
}

/// What [`Observer::next`] saw.
#[derive(Debug)]
pub enum Seen {
    /// A valid record of the run.
    Record(Box<TelemetryMsg>),
    /// Nothing within the time given.
    Quiet,
}

impl Observer {
    /// Subscribes to run `run`'s telemetry on `session`.
    pub fn subscribe(session: &Session, run: &str) -> Result<Self, BridgeError> {
        let (sub, rx) = telemetry(session, run)?;
        Ok(Self {
            gate: Gate::new(run),
            rx,
            _sub: sub,
        })
    }

    /// Records refused so far, by reason, and for their size.
    pub fn refused(&self) -> (Rejected, u64) {
        (self.gate.rejected, self.gate.oversized)
    }

    /// The next valid record, waiting at most `wait`.
    pub fn next(&mut self, wait: Duration) -> Seen {
        let deadline = std::time::Instant::now() + wait;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let bytes = match self.rx.recv_timeout(left) {
                Ok(b) => b,
                Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => return Seen::Quiet,
            };
            if let Some(m) = self.gate.accept(&bytes) {
                return Seen::Record(Box::new(m));
            }
        }
    }
}

impl Gate {
    /// A gate for run `run`, with no nonce learnt yet.
    pub fn new(run: &str) -> Self {
        Self {
            run: run.to_owned(),
            nonce: None,
            rejected: Rejected::default(),
            oversized: 0,
        }
    }

    /// The record in `bytes` if it is to be believed; counts the refusal otherwise.
    pub fn accept(&mut self, bytes: &[u8]) -> Option<TelemetryMsg> {
        if bytes.len() > MAX_RECORD_BYTES {
            self.oversized += 1;
            return None;
        }
        let m: TelemetryMsg = match decode(bytes, &self.run) {
            Ok(m) => m,
            Err(e) => {
                self.rejected.count(&e);
                return None;
            }
        };
        if let Err(why) = validate(&m) {
            self.rejected.count(&crate::protocol::Reject::Malformed(why));
            return None;
        }
        match &self.nonce {
            None => self.nonce = Some(m.nonce.clone()),
            Some(n) if *n != m.nonce => {
                self.rejected.count(&crate::protocol::Reject::Stranger {
                    run: self.run.clone(),
                });
                return None;
            }
            Some(_) => {}
        }
        Some(m)
    }
}

/// Run `run`'s telemetry records as they arrive, unread, for whoever decodes them (the observer, the
/// tuner of episode mode): the subscription, and where its records go.
pub(crate) fn telemetry(
    session: &Session,
    run: &str,
) -> Result<(Subscriber<()>, Receiver<Vec<u8>>), BridgeError> {
    let (tx, rx) = channel();
    let sub = session
        .declare_subscriber(&Keys::new(run).telemetry)
        .callback(move |s| {
            let _ = tx.send(s.payload().to_bytes().into_owned());
        })
        .wait()
        .map_err(zerr("subscribing to the telemetry"))?;
    Ok((sub, rx))
}

/// A step record whose numbers are all finite and whose time is not negative: what an observer can
/// write down (the coordinator never sends anything else).
pub fn validate(m: &TelemetryMsg) -> Result<(), String> {
    if !(m.t.is_finite() && m.t >= 0.0) {
        return Err(format!("time {}", m.t));
    }
    let finite = |what: &str, v: &[f64]| match v.iter().find(|x| !x.is_finite()) {
        Some(x) => Err(format!("{what} holds {x}")),
        None => Ok(()),
    };
    if let Some(x) = &m.truth {
        finite("truth", x)?;
    }
    if let Some(x) = &m.estimate {
        finite("estimate", x)?;
    }
    if let Some(x) = &m.thrust {
        finite("thrust", x)?;
    }
    if let Some(d) = m.disturbance {
        finite("disturbance", &[d])?;
    }
    if let Some(s) = &m.sigma {
        crate::protocol::check_sigma(s, m.k)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::protocol::{Kind, VERSION, encode};

    fn record(run: &str, nonce: &str, k: u64, truth0: f64) -> Vec<u8> {
        let mut truth = [0.0; 12];
        truth[0] = truth0;
        encode(&TelemetryMsg {
            v: VERSION,
            run: run.into(),
            nonce: nonce.into(),
            kind: Kind::Step,
            k,
            t: k as f64 * 1e-3,
            truth: Some(truth),
            setpoint: None,
            estimate: Some([0.0; 12]),
            thrust: Some([1.0; 4]),
            disturbance: Some(0.0),
            status: None,
            saturated: None,
            episode: None,
            measurement: None,
            command: None,
            sigma: None,
            health: None,
        })
        .unwrap()
    }

    #[test]
    fn the_gate_learns_the_nonce_and_refuses_strangers_garbage_and_giants() {
        let mut g = Gate::new("r1");
        assert_eq!(g.accept(&record("r1", "n1", 0, 1.0)).map(|m| m.k), Some(0));
        // Another nonce after the first: a stranger (a leftover run with the same id, a forger).
        assert!(g.accept(&record("r1", "n2", 1, 1.0)).is_none());
        // Another run, garbage, a non-finite state, an oversized payload.
        assert!(g.accept(&record("r2", "n1", 1, 1.0)).is_none());
        assert!(g.accept(b"{not json").is_none());
        let nan = String::from_utf8(record("r1", "n1", 1, 1.0))
            .unwrap()
            .replacen("[1.0,", "[1e999,", 1);
        assert!(g.accept(nan.as_bytes()).is_none());
        assert!(g.accept(&vec![b' '; MAX_RECORD_BYTES + 1]).is_none());
        assert_eq!(g.oversized, 1);
        assert_eq!(g.rejected.total(), 4, "{:?}", g.rejected);
        // The run's own records still pass.
        assert_eq!(g.accept(&record("r1", "n1", 1, 2.0)).map(|m| m.k), Some(1));
    }
}

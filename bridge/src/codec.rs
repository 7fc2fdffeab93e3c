//! How messages travel: encoding, decoding with the receiver's checks (version, run, session
//! nonce, shape) in that order, the refusal reasons and their counts, and the session nonce. The
//! message types are in [`crate::protocol`], which re-exports all of this.

use serde::{Deserialize, Serialize};

use crate::binary::Binary;
use crate::protocol::{
    ControlMsg, Encoding, EpisodeReply, EpisodeRequest, EstimateMsg, Join, MeasurementMsg, ParamsReply,
    ParamsRequest, ReferenceMsg, TelemetryMsg, VERSION, Welcome,
};

/// Why a message was refused. Every refusal is counted; none is trusted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Reject {
    /// Not JSON, or not the message this key carries.
    #[error("malformed message: {0}")]
    Malformed(String),
    /// A protocol version other than ours.
    #[error("protocol version {theirs}, this peer speaks {VERSION}")]
    Version {
        /// The message's version.
        theirs: u32,
    },
    /// A message of another run on our key.
    #[error("message of run `{theirs}` on run `{ours}`")]
    ForeignRun {
        /// The message's run id.
        theirs: String,
        /// Ours.
        ours: String,
    },
    /// Our run id without our session's nonce: a stranger, or a process of an earlier run with the
    /// same id. Counted with the foreign runs.
    #[error(
        "message of run `{run}` without this session's nonce (a stranger, or an earlier run with the same id)"
    )]
    Stranger {
        /// The run id.
        run: String,
    },
    /// A step index other than the one awaited: stale, duplicate or from the future.
    #[error("step {got} while awaiting step {expected}")]
    Stale {
        /// The message's step.
        got: u64,
        /// The awaited step.
        expected: u64,
    },
}

/// Refusal counts, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejected {
    /// Not JSON or not the expected shape.
    pub malformed: u64,
    /// Wrong protocol version.
    pub version: u64,
    /// Another run's id, or our id without our session's nonce.
    pub foreign_run: u64,
    /// Stale, duplicate or out-of-order step index.
    pub stale: u64,
}

impl Rejected {
    /// Counts one refusal.
    pub fn count(&mut self, r: &Reject) {
        match r {
            Reject::Malformed(_) => self.malformed += 1,
            Reject::Version { .. } => self.version += 1,
            Reject::ForeignRun { .. } | Reject::Stranger { .. } => self.foreign_run += 1,
            Reject::Stale { .. } => self.stale += 1,
        }
    }

    /// All refusals.
    pub fn total(&self) -> u64 {
        self.malformed + self.version + self.foreign_run + self.stale
    }
}

impl std::fmt::Display for Rejected {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} malformed, {} wrong version, {} foreign run, {} stale",
            self.malformed, self.version, self.foreign_run, self.stale
        )
    }
}

/// The fields every message has, read first so that a message of another version or run is
/// refused for that reason, not as malformed.
#[derive(Deserialize)]
struct Envelope {
    v: u32,
    run: String,
}

/// Decodes a message of type `T` for run `run`, JSON or (for a step message) binary, refusing (in
/// this order) another version, another run and a wrong shape. The common case parses once; only a
/// JSON message that fails is parsed again (as an envelope) to say why.
pub fn decode<T: serde::de::DeserializeOwned + HasEnvelope>(bytes: &[u8], run: &str) -> Result<T, Reject> {
    let m = if crate::binary::is_binary(bytes) {
        // A step message in the binary encoding negotiated at the join, told apart by its first
        // byte; its layout fails as a whole, so a wrong shape is malformed whatever its envelope.
        T::from_binary(bytes)
            .unwrap_or_else(|| Err("a binary message on a key that carries JSON only".into()))
            .map_err(Reject::Malformed)?
    } else {
        match serde_json::from_slice::<T>(bytes) {
            Ok(m) => m,
            Err(e) => {
                return Err(match serde_json::from_slice::<Envelope>(bytes) {
                    Ok(env) if env.v != VERSION => Reject::Version { theirs: env.v },
                    Ok(env) if env.run != run => Reject::ForeignRun {
                        theirs: env.run,
                        ours: run.to_owned(),
                    },
                    _ => Reject::Malformed(e.to_string()),
                });
            }
        }
    };
    let (v, r) = m.envelope();
    if v != VERSION {
        Err(Reject::Version { theirs: v })
    } else if r != run {
        Err(Reject::ForeignRun {
            theirs: r.to_owned(),
            ours: run.to_owned(),
        })
    } else {
        Ok(m)
    }
}

/// Decodes a message of run `run` that must carry the session nonce `nonce`: as [`decode`], and a
/// message with our run id but another (or no) nonce is refused as a stranger's.
pub fn decode_in<T: serde::de::DeserializeOwned + HasEnvelope + HasNonce>(
    bytes: &[u8],
    run: &str,
    nonce: &str,
) -> Result<T, Reject> {
    let m: T = decode(bytes, run)?;
    if m.nonce() != nonce {
        return Err(Reject::Stranger { run: run.to_owned() });
    }
    Ok(m)
}

/// A fresh session nonce: 16 hex digits from the operating system's randomness.
///
/// Why a nonce and not the sender's zenoh id: zenoh's samples carry no sender id in its stable API.
/// The nonce stops a stranger that does not listen (a leftover process of an earlier run with the
/// same id, a misconfigured tool) from ending, resetting or feeding a run; anyone who can subscribe to
/// the run's keys can read it, so against an eavesdropper the defence is authentication and access
/// control (`docs/security.md`). Not a simulation draw: it never touches the run's bits. std's
/// `RandomState` is seeded by the OS per instance, which is all a nonce needs (no extra crate).
pub fn new_nonce() -> String {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::hash::RandomState::new().build_hasher();
    h.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos()),
    );
    h.write_u32(std::process::id());
    format!("{:016x}", h.finish())
}

/// Decodes a message that has a version but no run or nonce yet (a join, a worker's job): another
/// version is named as such before any other check, so a peer of another build learns why.
pub fn decode_versioned<T: serde::de::DeserializeOwned>(bytes: &[u8], what: &str) -> Result<T, String> {
    #[derive(Deserialize)]
    struct V {
        v: u32,
    }
    let v: V = serde_json::from_slice(bytes).map_err(|e| format!("malformed {what}: {e}"))?;
    if v.v != VERSION {
        return Err(format!(
            "protocol version mismatch: the {what} speaks version {}, this build speaks version {VERSION}",
            v.v
        ));
    }
    serde_json::from_slice(bytes).map_err(|e| format!("malformed {what}: {e}"))
}

/// Messages that carry the session nonce.
pub trait HasNonce {
    /// The nonce.
    fn nonce(&self) -> &str;
}

macro_rules! nonce {
    ($($t:ty),*) => {$(
        impl HasNonce for $t {
            fn nonce(&self) -> &str {
                &self.nonce
            }
        }
    )*};
}
nonce!(
    TelemetryMsg,
    ReferenceMsg,
    MeasurementMsg,
    EstimateMsg,
    ControlMsg,
    ParamsRequest,
    EpisodeRequest,
    crate::handover::CheckpointMsg
);

/// Messages that carry the protocol version and the run id.
pub trait HasEnvelope {
    /// (v, run).
    fn envelope(&self) -> (u32, &str);
    /// The message read from its binary form, for the step messages that have one
    /// ([`crate::binary`]); `None` for a message that travels as JSON only.
    fn from_binary(_bytes: &[u8]) -> Option<Result<Self, String>>
    where
        Self: Sized,
    {
        None
    }
}

macro_rules! envelope {
    ($($t:ty),*) => {$(
        impl HasEnvelope for $t {
            fn envelope(&self) -> (u32, &str) {
                (self.v, &self.run)
            }
        }
    )*};
}
envelope!(
    Join,
    Welcome,
    TelemetryMsg,
    ParamsRequest,
    ParamsReply,
    EpisodeRequest,
    EpisodeReply,
    crate::handover::CheckpointMsg
);

macro_rules! step_envelope {
    ($($t:ty),*) => {$(
        impl HasEnvelope for $t {
            fn envelope(&self) -> (u32, &str) {
                (self.v, &self.run)
            }
            fn from_binary(bytes: &[u8]) -> Option<Result<Self, String>> {
                Some(<$t as Binary>::read(bytes))
            }
        }
    )*};
}
step_envelope!(ReferenceMsg, MeasurementMsg, EstimateMsg, ControlMsg);

/// Encodes a message as JSON (every message has this form). Only non-finite numbers can fail (JSON
/// has no NaN); the caller reports them.
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, serde_json::Error> {
    serde_json::to_vec(msg)
}

/// Encodes a step message in the run's encoding (the one the welcome named).
pub fn encode_step<T: Serialize + Binary>(msg: &T, encoding: Encoding) -> Result<Vec<u8>, String> {
    match encoding {
        Encoding::Json => encode(msg).map_err(|e| e.to_string()),
        Encoding::Binary => {
            let mut out = Vec::with_capacity(192);
            msg.write(&mut out)?;
            Ok(out)
        }
    }
}

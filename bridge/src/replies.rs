//! Which replies to the awaited step the coordinator takes: the first x̂_k or u_k of this session
//! with its payload; a harmless late probe copy; or the peer's own word (or unreadable step) that it
//! cannot answer, which ends the run naming it. Everything else is a counted refusal.

use crate::protocol::{ControlMsg, EstimateMsg, Kind, Reject, VERSION, decode_in};

/// A step reply (x̂ or u) as [`accept`] needs to see it.
pub(crate) trait StepReply {
    fn kind(&self) -> Kind;
    fn k(&self) -> u64;
    fn has_payload(&self) -> bool;
    fn error(&self) -> Option<&str>;
    /// What is wrong with an optional field of the payload, if anything (the payload itself is
    /// checked by its decoder).
    fn invalid(&self) -> Option<String> {
        None
    }
}

impl StepReply for EstimateMsg {
    fn kind(&self) -> Kind {
        self.kind
    }
    fn k(&self) -> u64 {
        self.k
    }
    fn has_payload(&self) -> bool {
        self.estimate.is_some()
    }
    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }
    fn invalid(&self) -> Option<String> {
        crate::protocol::check_sigma(self.sigma.as_ref()?, self.k).err()
    }
}

impl StepReply for ControlMsg {
    fn kind(&self) -> Kind {
        self.kind
    }
    fn k(&self) -> u64 {
        self.k
    }
    fn has_payload(&self) -> bool {
        self.thrust.is_some()
    }
    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }
}

/// What a reply to the awaited step is.
pub(crate) enum Accepted<T> {
    /// The first step-k reply with its payload.
    Step(T),
    /// A late probe copy: harmless.
    Ignored,
    /// The peer of this session says it cannot answer step k, or sent step k in a shape that cannot
    /// be read (e.g. a NaN, which JSON cannot carry): the run cannot go on, and waiting for the
    /// time-out would only hide why.
    Failed(String),
}

/// Checks a reply for step `k`: a refusal for anything that is not the first step-k message of this
/// session with its payload (or a harmless probe copy).
pub(crate) fn accept<
    T: serde::de::DeserializeOwned + crate::protocol::HasEnvelope + crate::protocol::HasNonce + StepReply,
>(
    bytes: &[u8],
    run: &str,
    nonce: &str,
    k: u64,
    already: bool,
) -> Result<Accepted<T>, Reject> {
    let m: T = match decode_in(bytes, run, nonce) {
        Ok(m) => m,
        Err(Reject::Malformed(e)) => return unreadable_step(bytes, run, nonce, k, already, e),
        Err(r) => return Err(r),
    };
    let got = m.k();
    match m.kind() {
        Kind::Probe => Ok(Accepted::Ignored),
        Kind::End | Kind::Reset => Err(Reject::Malformed(format!("a peer sent `{:?}`", m.kind()))),
        Kind::Step if got != k || already => Err(Reject::Stale { got, expected: k }),
        Kind::Step => match m.error() {
            Some(why) => Ok(Accepted::Failed(why.to_owned())),
            None if !m.has_payload() => Err(Reject::Malformed(format!("step {got} without its payload"))),
            None => match m.invalid() {
                Some(why) => Ok(Accepted::Failed(why)),
                None => Ok(Accepted::Step(m)),
            },
        },
    }
}

/// A message that does not parse: if its envelope says it is this session's answer to the awaited
/// step, the peer is broken and the run fails naming it; otherwise it is one more malformed refusal.
fn unreadable_step<T>(
    bytes: &[u8],
    run: &str,
    nonce: &str,
    k: u64,
    already: bool,
    e: String,
) -> Result<Accepted<T>, Reject> {
    #[derive(serde::Deserialize)]
    struct Head {
        v: u32,
        run: String,
        #[serde(default)]
        nonce: String,
        kind: Kind,
        k: u64,
    }
    match serde_json::from_slice::<Head>(bytes) {
        Ok(h)
            if h.v == VERSION
                && h.run == run
                && h.nonce == nonce
                && h.kind == Kind::Step
                && h.k == k
                && !already =>
        {
            let text = String::from_utf8_lossy(bytes);
            let hint = if ["null", "NaN", "Infinity"].iter().any(|w| text.contains(w)) {
                "non-finite value (JSON has no NaN or infinity: it arrives as null or an invalid literal); "
            } else {
                ""
            };
            Ok(Accepted::Failed(format!("{hint}step {k} cannot be read: {e}")))
        }
        _ => Err(Reject::Malformed(e)),
    }
}

/// An x̂ or u that arrives while no episode runs: a late probe copy is harmless (`None`); anything else
/// is a refusal, decoded with the usual checks first so that a stranger's is counted as one.
pub(crate) fn between_episodes<T>(bytes: &[u8], run: &str, nonce: &str) -> Option<Reject>
where
    T: serde::de::DeserializeOwned + crate::protocol::HasEnvelope + crate::protocol::HasNonce + StepReply,
{
    match decode_in::<T>(bytes, run, nonce) {
        Ok(m) if m.kind() == Kind::Probe => None,
        Ok(_) => Some(Reject::Malformed("a step message between episodes".into())),
        Err(r) => Some(r),
    }
}

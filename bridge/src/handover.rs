//! Checkpoints and handovers: what lets a run go on when a peer dies.
//!
//! A peer that offered `"snapshots": true` at its join sends its component's whole memory every K
//! steps on `pida/<run>/checkpoint` ([`CheckpointMsg`]); the coordinator keeps the last one per role
//! and the inputs it has given that role since ([`Held`]). When the peer's liveliness token goes,
//! the coordinator holds the plant at the awaited step and welcomes a replacement for the role with
//! a [`Handover`]: the checkpoint and those inputs, which the replacement restores and replays
//! without publishing, so that it answers the awaited step exactly as the dead peer would have. A
//! peer that offered no snapshots is replaced by one built afresh from the setup (marked "without
//! state"). See `docs/protocol.md`, "Checkpoints and handover".

use std::collections::VecDeque;

use base64::Engine as _;
use controller::Setpoint;
use plant::Measurement;
use serde::{Deserialize, Serialize};

use crate::protocol::Role;

/// `pida/<run>/checkpoint`: a peer's component memory before step `k` (after step k − 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMsg {
    /// Protocol version.
    pub v: u32,
    /// Run id.
    pub run: String,
    /// The session nonce from the welcome.
    pub nonce: String,
    /// Whose memory.
    pub role: Role,
    /// The step the memory is ready for.
    pub k: u64,
    /// The component's snapshot, base64 (standard alphabet, padded).
    pub state: String,
}

/// One step's inputs to a role, as the coordinator gave them (replayed by a replacement).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReplayInput {
    /// Step index.
    pub k: u64,
    /// t_k, s.
    pub t: f64,
    /// Estimator: y_k.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measurement: Option<Measurement>,
    /// Estimator: the thrust applied over the previous period.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub applied_thrust: Option<[f64; 4]>,
    /// Controller: r_k.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub setpoint: Option<Setpoint>,
    /// Controller: x̂_k.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimate: Option<[f64; 12]>,
    /// Controller: the parameters estimated with x̂_k.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parameters: Option<[f64; 2]>,
}

/// What a replacement gets in its welcome: where to start and how to get there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Handover {
    /// Whether the dead peer's memory is handed over (its checkpoint, or its start when it died
    /// before its first checkpoint). False: the replacement starts afresh from the setup at `next`.
    pub with_state: bool,
    /// The snapshot to restore, base64; absent with `with_state`: build from the setup (the memory
    /// at step 0) and replay from there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state: Option<String>,
    /// The step the state is ready for (0 without a snapshot: the start).
    pub from: u64,
    /// The inputs of steps `from` ..< `next`, in order, to replay without publishing.
    pub inputs: Vec<ReplayInput>,
    /// The step the replacement answers first.
    pub next: u64,
}

impl Handover {
    /// A replacement built afresh from the setup that answers step `next` first.
    pub fn fresh(next: u64) -> Self {
        Self {
            with_state: false,
            state: None,
            from: next,
            inputs: Vec::new(),
            next,
        }
    }

    /// Checks the handover is whole for `role`: inputs of steps `from` ..< `next` in order, each
    /// with what the role needs, and a state that decodes; returns the snapshot's bytes.
    pub fn check(&self, role: Role) -> Result<Option<Vec<u8>>, String> {
        if self.next < self.from || self.next - self.from != self.inputs.len() as u64 {
            return Err(format!(
                "{} inputs for steps {} ..< {}",
                self.inputs.len(),
                self.from,
                self.next
            ));
        }
        for (j, i) in self.inputs.iter().enumerate() {
            if i.k != self.from + j as u64 {
                return Err(format!(
                    "replay input {j} is of step {} (expected {})",
                    i.k,
                    self.from + j as u64
                ));
            }
            check_input(role, i)?;
        }
        if !self.with_state && !self.inputs.is_empty() {
            return Err("inputs to replay without a state to replay them on".into());
        }
        self.state.as_deref().map(decode_state).transpose()
    }
}

/// Encodes a snapshot for [`CheckpointMsg::state`] (base64: JSON has no byte strings).
pub fn encode_state(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// The longest snapshot accepted, in bytes (a GF's is about 9 KB).
pub const MAX_STATE: usize = 4 << 20;

/// Decodes [`CheckpointMsg::state`], bounded before decoding.
pub fn decode_state(text: &str) -> Result<Vec<u8>, String> {
    if text.len() > MAX_STATE / 3 * 4 + 4 {
        return Err(format!(
            "a snapshot of {} base64 characters (at most {MAX_STATE} bytes)",
            text.len()
        ));
    }
    base64::engine::general_purpose::STANDARD
        .decode(text)
        .map_err(|e| format!("snapshot is not base64: {e}"))
}

/// The most inputs kept for one role: past this without a checkpoint, the role's memory is given
/// up (a replacement then starts without state) rather than memory growing without bound.
pub const MAX_HELD: usize = 1 << 20;

/// What the coordinator holds for one role so that a replacement can continue it.
#[derive(Debug, Default)]
pub struct Held {
    /// The peer offered snapshots at its join.
    pub snapshots: bool,
    /// The last checkpoint: (step it is ready for, base64 snapshot); none: the start (step 0).
    pub checkpoint: Option<(u64, String)>,
    /// Inputs since the checkpoint (or the start), oldest first.
    pub inputs: VecDeque<ReplayInput>,
    /// The memory was given up ([`MAX_HELD`]).
    pub lost: bool,
}

impl Held {
    /// Keeps step `input.k`'s input, when the peer can be continued.
    pub fn push(&mut self, input: ReplayInput) {
        if !self.snapshots || self.lost {
            return;
        }
        if self.inputs.len() >= MAX_HELD {
            self.lost = true;
            self.inputs = VecDeque::new();
            self.checkpoint = None;
            return;
        }
        self.inputs.push_back(input);
    }

    /// Takes a checkpoint for step `k` (a later one replaces an earlier one; an older one than
    /// held, or one past `awaited`, is refused).
    pub fn checkpoint(&mut self, k: u64, state: String, awaited: u64) -> Result<(), String> {
        if !self.snapshots {
            return Err("a checkpoint from a peer that offered no snapshots".into());
        }
        if k > awaited {
            return Err(format!(
                "a checkpoint for step {k}, ahead of the awaited step {awaited}"
            ));
        }
        if self.checkpoint.as_ref().is_some_and(|(held, _)| *held > k) {
            return Err(format!("a checkpoint for step {k}, older than the one held"));
        }
        while self.inputs.front().is_some_and(|i| i.k < k) {
            self.inputs.pop_front();
        }
        self.checkpoint = Some((k, state));
        Ok(())
    }

    /// The handover to a replacement that answers step `next` first.
    pub fn handover(&self, next: u64) -> Handover {
        if !self.snapshots || self.lost {
            return Handover::fresh(next);
        }
        Handover {
            with_state: true,
            state: self.checkpoint.as_ref().map(|(_, s)| s.clone()),
            from: self.checkpoint.as_ref().map_or(0, |(k, _)| *k),
            inputs: self.inputs.iter().filter(|i| i.k < next).copied().collect(),
            next,
        }
    }
}

/// A handover that happened, for the report, the `_lockstep.json` and the recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandoverRecord {
    /// The role replaced.
    pub role: Role,
    /// The step the replacement answered first.
    pub k: u64,
    /// Its time, s.
    pub t: f64,
    /// The peer that died.
    pub old: String,
    /// The one that took over.
    pub new: String,
    /// With the dead peer's memory (false: "handed over without state").
    pub with_state: bool,
    /// Inputs the replacement replayed.
    pub replayed: usize,
    /// From the death seen to the run going on, s (wall time: reported, never used).
    pub pause_s: f64,
    /// When the run went on, s since the Unix epoch (wall time, for a benchmark that knows when it
    /// killed the peer: the pause as a user sees it, start-up of the replacement included).
    #[serde(default)]
    pub resumed_unix_s: f64,
    /// A planned swap (the scenario's `swap`), not a death.
    #[serde(default)]
    pub planned: bool,
}

/// Now, s since the Unix epoch ([`HandoverRecord::resumed_unix_s`]; wall time, reported only).
pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl HandoverRecord {
    /// One line: `handover at step k (t = … s): controller `a` → `b`, with state, 312 inputs replayed, paused 1.2 s`.
    pub fn line(&self) -> String {
        format!(
            "{} at step {} (t = {} s): {} `{}` -> `{}`, {}, {} inputs replayed, paused {:.3} s",
            if self.planned { "planned swap" } else { "handover" },
            self.k,
            self.t,
            self.role,
            self.old,
            self.new,
            if self.with_state {
                "with state"
            } else {
                "without state"
            },
            self.replayed,
            self.pause_s
        )
    }
}

/// Checks a replay input has what the role needs (a handover is a network input too).
pub fn check_input(role: Role, i: &ReplayInput) -> Result<(), String> {
    let ok = match role {
        Role::Estimator => i.measurement.is_some() && i.applied_thrust.is_some(),
        Role::Controller => i.setpoint.is_some() && i.estimate.is_some(),
        _ => false,
    };
    if ok {
        Ok(())
    } else {
        Err(format!("replay input of step {} lacks what a {role} needs", i.k))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn input(k: u64) -> ReplayInput {
        ReplayInput {
            k,
            t: k as f64 * 1e-3,
            measurement: Some(Measurement {
                attitude: None,
                rates: None,
                altitude: Some(1.0),
                position: None,
                taken: Some(k as f64 * 1e-3),
            }),
            applied_thrust: Some([1.0; 4]),
            setpoint: None,
            estimate: None,
            parameters: None,
        }
    }

    #[test]
    fn a_checkpoint_drops_the_inputs_before_it_and_the_handover_replays_the_rest() {
        let mut h = Held {
            snapshots: true,
            ..Default::default()
        };
        for k in 0..25 {
            h.push(input(k));
        }
        // Before any checkpoint: from the start.
        let s = h.handover(25);
        assert_eq!((s.from, s.inputs.len(), s.state.is_none()), (0, 25, true));
        assert!(s.check(Role::Estimator).unwrap().is_none());
        h.checkpoint(20, encode_state(b"memory at 20"), 25).unwrap();
        let s = h.handover(24);
        assert_eq!(s.from, 20);
        assert_eq!(
            s.inputs.iter().map(|i| i.k).collect::<Vec<_>>(),
            vec![20, 21, 22, 23]
        );
        assert_eq!(s.check(Role::Estimator).unwrap().unwrap(), b"memory at 20");
        // An older checkpoint, or one ahead of the awaited step, is refused.
        assert!(h.checkpoint(10, encode_state(b"old"), 25).is_err());
        assert!(h.checkpoint(30, encode_state(b"future"), 25).is_err());
        // The estimator's inputs are not a controller's.
        assert!(s.check(Role::Controller).is_err());
    }

    #[test]
    fn a_peer_without_snapshots_is_handed_over_without_state() {
        let mut h = Held::default();
        h.push(input(0));
        assert!(h.inputs.is_empty());
        assert!(h.checkpoint(0, String::new(), 5).is_err());
        let s = h.handover(7);
        assert_eq!(s, Handover::fresh(7));
        assert!(!s.with_state);
    }

    #[test]
    fn a_forged_handover_is_refused() {
        let mut h = Handover {
            with_state: true,
            state: Some("not base64 !".into()),
            from: 3,
            inputs: vec![input(3), input(4)],
            next: 5,
        };
        assert!(h.check(Role::Estimator).unwrap_err().contains("base64"));
        h.state = None;
        h.inputs[1].k = 9;
        assert!(h.check(Role::Estimator).is_err(), "a gap in the inputs");
        h.inputs.pop();
        assert!(h.check(Role::Estimator).is_err(), "fewer inputs than steps");
        let fresh_with_inputs = Handover {
            with_state: false,
            inputs: vec![input(5)],
            ..Handover::fresh(5)
        };
        assert!(fresh_with_inputs.check(Role::Estimator).is_err());
        assert!(decode_state(&"A".repeat(MAX_STATE * 2)).is_err());
    }
}

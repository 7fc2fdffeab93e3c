//! The handshake: a peer's join checked (version, run, a role this coordinator serves and that is
//! still free) and answered with the welcome. The lockstep coordinator and the replay
//! ([`crate::record::replay`], the coordinator of one replayed peer) both answer joins here.

use super::*;
use crate::protocol::decode_versioned;

/// Joins seen so far, shared with the join queryable's callback.
#[derive(Default)]
pub(crate) struct Joins {
    pub(crate) by_role: HashMap<Role, String>,
    pub(crate) refused: Vec<String>,
    /// Roles whose peer died mid-run, with what their replacement is handed; the first join for
    /// the role takes it (a second is refused as for a taken role).
    pub(crate) vacant: HashMap<Role, crate::handover::Handover>,
}

/// What the join queryable's callback owns: the run it answers for, the roles it grants and where
/// it reports a join.
pub(crate) struct JoinDesk {
    pub(crate) joins: Arc<Mutex<Joins>>,
    pub(crate) setup: Setup,
    pub(crate) run: String,
    pub(crate) nonce: String,
    /// The roles a peer may take here (the coordinator: estimator, controller, tuner; a replay: the
    /// replayed one).
    pub(crate) serves: Vec<Role>,
    /// The encoding of the run's step messages; with binary, a peer must offer it. (The tuner sends
    /// no step messages: any tuner is welcome.)
    pub(crate) encoding: Encoding,
    /// zenoh's transport mode of this run (see [`crate::ZenohOptions::low_latency`]): a peer must
    /// declare the same; none: any (a replay).
    pub(crate) low_latency: Option<bool>,
    /// Called with each accepted join (role, peer name, whether it offered snapshots), after the
    /// welcome went out.
    pub(crate) on_join: Box<dyn Fn(Role, String, bool, Option<String>) + Send + Sync>,
    /// Takes a standby's join (answered at the swap); none: standbys are refused.
    pub(crate) on_standby: Option<Box<dyn Fn(Join, zenoh::query::Query) + Send + Sync>>,
}

/// What a join asks for.
enum Checked {
    /// Welcome it now.
    Now(Box<Welcome>, Role, String, bool, Option<String>),
    /// A standby: answered at the swap.
    Standby(Join),
}

impl JoinDesk {
    fn check(&self, bytes: &[u8]) -> Result<Checked, String> {
        let run = self.run.as_str();
        let j: Join = decode_versioned(bytes, "peer")?;
        if j.run != run {
            return Err(format!("join for run `{}` on run `{run}`", j.run));
        }
        if j.role == Role::Bridge {
            return Err("a peer cannot join as the bridge".into());
        }
        if !self.serves.contains(&j.role) {
            let serves: Vec<&str> = self.serves.iter().map(|r| r.name()).collect();
            return Err(format!(
                "run `{run}` takes no {}: it serves {} only; refused `{}`",
                j.role,
                serves.join(" and "),
                j.name
            ));
        }
        if self.encoding != Encoding::Json && j.role != Role::Tuner && !j.encodings.contains(&self.encoding) {
            return Err(format!(
                "run `{run}` sends its steps in the {} encoding, which {} `{}` does not offer (it speaks \
                 json only): start the coordinator with --encoding json",
                self.encoding.name(),
                j.role,
                j.name
            ));
        }
        if let Some(ours) = self.low_latency
            && j.role != Role::Tuner
            && j.low_latency != ours
        {
            // zenoh negotiates a mismatched pair down to a plain transport silently: the run would
            // fly, slower than either side asked for.
            return Err(format!(
                "run `{run}` uses zenoh's {} transport, {} `{}` joined in the {} one: start every process \
                 of the run {} --zenoh-low-latency (or the same transport.unicast.lowlatency in the zenoh config)",
                crate::net::mode_name(ours),
                j.role,
                j.name,
                crate::net::mode_name(j.low_latency),
                if ours { "with" } else { "without" }
            ));
        }
        if !self.setup.schedule.is_sequential() && j.role != Role::Tuner && !j.jacobi {
            return Err(format!(
                "run `{run}` flies the {} schedule, which {} `{}` does not declare (join field `jacobi`): \
                 it would fly sequentially and give another run",
                self.setup.schedule.name(),
                j.role,
                j.name
            ));
        }
        let mut g = self
            .joins
            .lock()
            .map_err(|_| "coordinator state poisoned".to_owned())?;
        if j.standby {
            drop(g);
            if self.on_standby.is_none() || j.role != Role::Controller {
                return Err(format!(
                    "run `{run}` takes no standby {}; refused `{}`",
                    j.role, j.name
                ));
            }
            return Ok(Checked::Standby(j));
        }
        if let Some(first) = g.by_role.get(&j.role) {
            return Err(format!(
                "run `{run}` already has a {} (`{first}`); refused `{}`",
                j.role, j.name
            ));
        }
        g.by_role.insert(j.role, j.name.clone());
        let handover = g.vacant.remove(&j.role);
        Ok(Checked::Now(
            Box::new(Welcome {
                v: VERSION,
                run: run.to_owned(),
                role: j.role,
                nonce: self.nonce.clone(),
                encoding: if j.role == Role::Tuner {
                    Encoding::Json
                } else {
                    self.encoding
                },
                setup: self.setup.clone(),
                handover,
            }),
            j.role,
            j.name,
            j.snapshots,
            j.implementation,
        ))
    }

    /// Answers one join query: the welcome, or an error reply saying why (also kept for the report).
    pub(crate) fn answer(&self, q: zenoh::query::Query) {
        let bytes = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        match self.check(&bytes) {
            Ok(Checked::Standby(j)) => {
                if let Some(f) = &self.on_standby {
                    f(j, q);
                }
            }
            Ok(Checked::Now(w, role, name, snapshots, implementation)) => {
                let body = encode(&w).unwrap_or_default();
                let _ = q.reply(q.key_expr().clone(), body).wait();
                (self.on_join)(role, name, snapshots, implementation);
            }
            Err(why) => {
                if let Ok(mut g) = self.joins.lock() {
                    g.refused.push(why.clone());
                }
                let _ = q.reply_err(why).wait();
            }
        }
    }

    /// Declares the run's join queryable on `session`, answered by this desk.
    pub(crate) fn declare(
        self,
        session: &Session,
        keys: &Keys,
    ) -> Result<zenoh::query::Queryable<()>, BridgeError> {
        session
            .declare_queryable(&keys.join)
            .callback(move |q| self.answer(q))
            .wait()
            .map_err(zerr("declaring the join queryable"))
    }
}

//! The handshake: a peer's join checked (version, run, role free) and answered with the welcome.

use super::*;
use crate::protocol::decode_versioned;

fn answer_join(
    bytes: &[u8],
    run: &str,
    nonce: &str,
    joins: &Mutex<Joins>,
    setup: &Setup,
) -> Result<(Welcome, Role, String), String> {
    let j: Join = decode_versioned(bytes, "peer")?;
    if j.run != run {
        return Err(format!("join for run `{}` on run `{run}`", j.run));
    }
    if j.role == Role::Bridge {
        return Err("a peer cannot join as the bridge".into());
    }
    let mut g = joins
        .lock()
        .map_err(|_| "coordinator state poisoned".to_owned())?;
    if let Some(first) = g.by_role.get(&j.role) {
        return Err(format!(
            "run `{run}` already has a {} (`{first}`); refused `{}`",
            j.role, j.name
        ));
    }
    g.by_role.insert(j.role, j.name.clone());
    Ok((
        Welcome {
            v: VERSION,
            run: run.to_owned(),
            role: j.role,
            nonce: nonce.to_owned(),
            setup: setup.clone(),
        },
        j.role,
        j.name,
    ))
}

/// What the join queryable's callback owns: the run it answers for and where it reports a join.
pub(super) struct JoinDesk {
    pub(super) joins: Arc<Mutex<Joins>>,
    pub(super) setup: Setup,
    pub(super) run: String,
    pub(super) nonce: String,
    /// The coordinator's event channel: an accepted join is reported as [`Event::Joined`].
    pub(super) events: Sender<Event>,
}

impl JoinDesk {
    /// Answers one join query: the welcome, or an error reply saying why (also kept for the report).
    pub(super) fn answer(&self, q: &zenoh::query::Query) {
        let bytes = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        match answer_join(&bytes, &self.run, &self.nonce, &self.joins, &self.setup) {
            Ok((w, role, name)) => {
                let body = encode(&w).unwrap_or_default();
                let _ = q.reply(q.key_expr().clone(), body).wait();
                let _ = self.events.send(Event::Joined(role, name));
            }
            Err(why) => {
                if let Ok(mut g) = self.joins.lock() {
                    g.refused.push(why.clone());
                }
                let _ = q.reply_err(why).wait();
            }
        }
    }
}

//! The handshake: a peer's join checked (version, run, role free) and answered with the welcome.

use super::*;

pub(super) fn answer_join(
    bytes: &[u8],
    run: &str,
    nonce: &str,
    joins: &Mutex<Joins>,
    setup: &Setup,
) -> Result<(Welcome, Role, String), String> {
    #[derive(serde::Deserialize)]
    struct V {
        v: u32,
    }
    let v: V = serde_json::from_slice(bytes).map_err(|e| format!("malformed join: {e}"))?;
    if v.v != VERSION {
        return Err(format!(
            "protocol version mismatch: the peer speaks version {}, this coordinator speaks version {VERSION}",
            v.v
        ));
    }
    let j: Join = serde_json::from_slice(bytes).map_err(|e| format!("malformed join: {e}"))?;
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

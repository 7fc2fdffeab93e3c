//! Opening zenoh sessions: zenoh's own configuration passes through, with the defaults a lockstep
//! run needs when the user gives none.

use std::path::PathBuf;

use zenoh::{Config, Session, Wait};

use crate::BridgeError;

/// Where zenoh's configuration comes from.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ZenohOptions {
    /// A zenoh configuration file (JSON5); authoritative when given.
    pub config: Option<PathBuf>,
    /// Endpoints to connect to (e.g. `tcp/127.0.0.1:7447`), replacing the file's.
    pub connect: Vec<String>,
    /// Endpoints to listen on, replacing the file's.
    pub listen: Vec<String>,
}

impl ZenohOptions {
    /// The zenoh configuration. Without a file: peer mode, multicast scouting off (it silently fails
    /// in containers and takes seconds elsewhere), and only the endpoints given; zenoh's default
    /// listen endpoint `tcp/[::]:0` would advertise every interface, and unreachable ones cost a
    /// 10 s connect time-out each.
    pub fn to_config(&self) -> Result<Config, BridgeError> {
        let zerr = |what: String| move |e: zenoh::Error| BridgeError::Zenoh(format!("{what}: {e}"));
        let mut c = match &self.config {
            Some(p) => Config::from_file(p).map_err(zerr(format!("zenoh config {}", p.display())))?,
            None => {
                let mut c = Config::default();
                c.insert_json5("mode", "\"peer\"").map_err(zerr("mode".into()))?;
                c.insert_json5("scouting/multicast/enabled", "false")
                    .map_err(zerr("scouting".into()))?;
                c.insert_json5("listen/endpoints", "[]")
                    .map_err(zerr("listen".into()))?;
                c
            }
        };
        let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
        if !self.connect.is_empty() {
            c.insert_json5("connect/endpoints", &list(&self.connect))
                .map_err(zerr(format!("connect endpoints {:?}", self.connect)))?;
        }
        let listen = if self.listen.is_empty() && self.config.is_none() {
            self.connect
                .first()
                .and_then(|e| listen_toward(e))
                .into_iter()
                .collect()
        } else {
            self.listen.clone()
        };
        if !listen.is_empty() {
            c.insert_json5("listen/endpoints", &list(&listen))
                .map_err(zerr(format!("listen endpoints {listen:?}")))?;
        }
        Ok(c)
    }

    /// Opens a session with this configuration.
    pub fn open(&self) -> Result<Session, BridgeError> {
        let c = self.to_config()?;
        zenoh::open(c)
            .wait()
            .map_err(|e| BridgeError::Zenoh(format!("opening the zenoh session: {e}")))
    }
}

/// A listen endpoint on the local address that routes toward `endpoint` (`proto/host:port`), on an
/// ephemeral port. Why: peers of a run must reach each other directly (zenoh peers do not route for
/// one another, and the chain's x̂ goes estimator → controller), and gossip tells each peer the
/// others' listen endpoints; a peer that only connects could never be reached. The address is found
/// by connecting a UDP socket, which sends nothing.
fn listen_toward(endpoint: &str) -> Option<String> {
    let (proto, addr) = endpoint.split_once('/')?;
    let addr = addr.split('#').next()?;
    let target = std::net::ToSocketAddrs::to_socket_addrs(addr).ok()?.next()?;
    let any = if target.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
    let sock = std::net::UdpSocket::bind(any).ok()?;
    sock.connect(target).ok()?;
    let local = sock.local_addr().ok()?.ip();
    Some(match local {
        std::net::IpAddr::V4(ip) => format!("{proto}/{ip}:0"),
        std::net::IpAddr::V6(ip) => format!("{proto}/[{ip}]:0"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_connecting_peer_listens_on_the_address_toward_its_endpoint() {
        assert_eq!(
            listen_toward("tcp/127.0.0.1:7447").as_deref(),
            Some("tcp/127.0.0.1:0")
        );
        assert_eq!(listen_toward("nonsense"), None);
    }
}

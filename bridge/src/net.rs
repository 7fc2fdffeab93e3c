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
        if !self.listen.is_empty() {
            c.insert_json5("listen/endpoints", &list(&self.listen))
                .map_err(zerr(format!("listen endpoints {:?}", self.listen)))?;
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

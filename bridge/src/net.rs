//! Opening zenoh sessions: zenoh's own configuration passes through, with the defaults a lockstep
//! run needs when the user gives none.

use std::path::PathBuf;

use zenoh::{Config, Session, Wait};

use crate::BridgeError;

/// Which of two peers that learn of each other by gossip opens the connection: only the one with
/// the greater zenoh id. Why: with zenoh's default (`always`) two peers that discover each other at
/// the same moment both connect, each keeps the transport it accepted, both opened ones are closed as
/// duplicates, and neither can reach the other (seen here: the estimator's x̂ never reached the
/// controller in about one start in four when both peers started together).
pub const GOSSIP_STRATEGY: &str = "\"greater-zid\"";

/// Where zenoh's configuration comes from.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ZenohOptions {
    /// A zenoh configuration file (JSON5); authoritative when given.
    pub config: Option<PathBuf>,
    /// Endpoints to connect to (e.g. `tcp/127.0.0.1:7447`), replacing the file's.
    pub connect: Vec<String>,
    /// Endpoints to listen on, replacing the file's.
    pub listen: Vec<String>,
    /// zenoh's low-latency unicast transport (`transport/unicast/lowlatency`, with QoS off, which
    /// zenoh requires of it), over the file's settings. Every session of a run must agree: zenoh
    /// negotiates a mismatched pair down to a plain transport without a word, so the peers declare
    /// their mode at the join and the coordinator refuses one that differs.
    pub low_latency: bool,
}

/// The two transport modes, as errors and docs name them.
pub fn mode_name(low_latency: bool) -> &'static str {
    if low_latency {
        "low-latency (QoS off)"
    } else {
        "default (QoS on)"
    }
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
                c.insert_json5("scouting/gossip/autoconnect_strategy", GOSSIP_STRATEGY)
                    .map_err(zerr("gossip".into()))?;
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
        if self.low_latency {
            c.insert_json5("transport/unicast/lowlatency", "true")
                .map_err(zerr("low latency".into()))?;
            c.insert_json5("transport/unicast/qos/enabled", "false")
                .map_err(zerr("qos".into()))?;
        }
        Ok(c)
    }

    /// Whether sessions opened with these options use the low-latency transport: the flag, or the
    /// configuration file's own `transport.unicast.lowlatency`.
    pub fn is_low_latency(&self) -> Result<bool, BridgeError> {
        let c = self.to_config()?;
        Ok(c.get_json("transport/unicast/lowlatency")
            .is_ok_and(|v| v.trim() == "true"))
    }

    /// The unix-socket files this session will listen on (`unixsock-stream/<path>`).
    fn socket_paths(&self) -> Vec<PathBuf> {
        self.listen
            .iter()
            .filter_map(|e| e.strip_prefix("unixsock-stream/"))
            .map(|p| PathBuf::from(p.split('#').next().unwrap_or(p)))
            .collect()
    }

    /// Opens a session with this configuration.
    pub fn open(&self) -> Result<Session, BridgeError> {
        let c = self.to_config()?;
        for path in self.socket_paths() {
            clear_stale_socket(&path)?;
        }
        zenoh::open(c)
            .wait()
            .map_err(|e| BridgeError::Zenoh(format!("opening the zenoh session: {e}")))
    }
}

/// Removes a unix socket file no process listens on any more (one left by a killed run), so that a
/// new run can listen there; refuses a path another process listens on, or one that is not a
/// socket. Why here: zenoh's listener deletes whatever is at the path whenever its own lock file
/// (`<path>.lock`) is free, which would be a user's file, or the live socket of a program that is
/// not zenoh; and its error for a zenoh listener already there names only the lock.
fn clear_stale_socket(path: &std::path::Path) -> Result<(), BridgeError> {
    use std::os::unix::fs::FileTypeExt as _;
    let Ok(meta) = std::fs::symlink_metadata(path) else {
        return Ok(());
    };
    if !meta.file_type().is_socket() {
        return Err(BridgeError::Zenoh(format!(
            "listen endpoint unixsock-stream/{}: the path exists and is not a socket",
            path.display()
        )));
    }
    match std::os::unix::net::UnixStream::connect(path) {
        Ok(_) => Err(BridgeError::Zenoh(format!(
            "listen endpoint unixsock-stream/{}: another process listens on this socket",
            path.display()
        ))),
        Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {
            tracing::info!("removing the stale socket {}", path.display());
            std::fs::remove_file(path).map_err(|e| {
                BridgeError::Zenoh(format!(
                    "listen endpoint unixsock-stream/{}: a stale socket that cannot be removed: {e}",
                    path.display()
                ))
            })
        }
        Err(e) => Err(BridgeError::Zenoh(format!(
            "listen endpoint unixsock-stream/{}: {e}",
            path.display()
        ))),
    }
}

/// A listen endpoint on the local address that routes toward `endpoint` (`proto/host:port`), on an
/// ephemeral port. Why: peers of a run must reach each other directly (zenoh peers do not route for
/// one another, and the chain's x̂ goes estimator → controller), and gossip tells each peer the
/// others' listen endpoints; a peer that only connects could never be reached. The address is found
/// by connecting a UDP socket, which sends nothing. Toward a unix socket: a socket of this session's
/// own beside it (`<path>.<pid>.<n>`; zenoh removes it when the session closes, and a leftover of a
/// killed process is never reused: the name is new for every session).
fn listen_toward(endpoint: &str) -> Option<String> {
    static SESSIONS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    if let Some(path) = endpoint.strip_prefix("unixsock-stream/") {
        let path = path.split('#').next()?;
        let n = SESSIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        return Some(format!("unixsock-stream/{path}.{}.{n}", std::process::id()));
    }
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

/// What zenoh refused in this process: connections that failed authentication (user/password),
/// TLS handshakes, messages denied by the access control list, connect failures. zenoh reports
/// these only through its log (`tracing`), never through the API, so a run that waits for a peer
/// whose credentials are wrong would only time out; this layer keeps those events so the time-out
/// can say why. Installed by the binaries ([`install_diagnostics`]).
static REFUSALS: std::sync::Mutex<Vec<(String, u64)>> = std::sync::Mutex::new(Vec::new());

/// Distinct refusals kept (the first ones; later ones are counted only).
const MAX_REFUSALS: usize = 32;

/// The zenoh log targets whose events can name a refusal, with the level they log it at.
const TARGETS: [(&str, tracing::Level); 5] = [
    ("zenoh_transport::unicast::establishment", tracing::Level::DEBUG),
    ("zenoh_link_tls", tracing::Level::DEBUG),
    (
        "zenoh::net::routing::interceptor::access_control",
        tracing::Level::TRACE,
    ),
    ("zenoh::net::runtime::orchestrator", tracing::Level::DEBUG),
    ("zenoh_link_tcp", tracing::Level::DEBUG),
];

/// Classifies one zenoh log line; `None` for everything that is not a refusal (zenoh also logs
/// that authentication is configured, and every accepted connection, at the same levels).
fn refusal(target: &str, level: tracing::Level, message: &str) -> Option<String> {
    let m = tidy(message);
    let has = |s: &str| m.contains(s);
    // A failed handshake reaches zenoh's TLS accept loop as a warning (with a hint about file
    // limits that does not apply to it).
    let tls_warning = level <= tracing::Level::WARN && !has("expiration");
    let kind = if has("UsrPwd") && (has("Invalid") || has("invalid")) {
        "authentication (user/password) failed"
    } else if target.starts_with("zenoh_link_tls") && (has("Can not accept") || tls_warning) {
        "TLS handshake failed"
    } else if target.contains("access_control") && has("unauthorized") && !m.starts_with("Using cached") {
        "access control denied"
    } else if has("in response to an OpenSyn") || has("instead of an OpenSyn") {
        "the other side closed the handshake"
    } else if has("Unable to connect") {
        "could not connect"
    } else {
        return None;
    };
    Some(format!("{kind}: {m}"))
}

/// A log line without zenoh's source locations (` at /…/file.rs:N.`), endpoint metadata
/// (`#key=value;…`) and retry notes, cut to a readable length.
fn tidy(message: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut skip = false;
    for c in message.trim().chars() {
        if c == '#' {
            skip = true;
        } else if skip && (c.is_whitespace() || c == ':' || c == '!' || c == ']') {
            skip = false;
        }
        if !skip {
            out.push(c);
        }
    }
    for cut in [
        " at /",
        ". Retry in",
        ". Hint: increase the system open file limit",
    ] {
        if let Some(i) = out.find(cut) {
            out.truncate(i);
        }
    }
    if out.chars().count() > 300 {
        out = out.chars().take(300).collect::<String>() + "…";
    }
    out
}

struct Message(String);

impl tracing::field::Visit for Message {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
    fn record_str(&mut self, field: &tracing::field::Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_owned();
        }
    }
}

struct RefusalLayer;

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for RefusalLayer {
    fn on_event(&self, event: &tracing::Event<'_>, _: tracing_subscriber::layer::Context<'_, S>) {
        let mut m = Message(String::new());
        event.record(&mut m);
        let meta = event.metadata();
        if let Some(r) = refusal(meta.target(), *meta.level(), &m.0) {
            record_refusal(r);
        }
    }
}

fn record_refusal(r: String) {
    if let Ok(mut g) = REFUSALS.lock() {
        if let Some(e) = g.iter_mut().find(|(s, _)| *s == r) {
            e.1 += 1;
        } else if g.len() < MAX_REFUSALS {
            g.push((r, 1));
        }
    }
}

/// Installs the process's `tracing` subscriber: the refusal layer (only zenoh's refusal events
/// reach it), plus zenoh's log on stderr when `RUST_LOG` is set. For binaries; a second call (or
/// another subscriber already installed) leaves the first in place.
pub fn install_diagnostics() {
    use tracing_subscriber::Layer as _;
    use tracing_subscriber::layer::SubscriberExt as _;
    let mut targets = tracing_subscriber::filter::Targets::new();
    for (t, level) in TARGETS {
        targets = targets.with_target(t, level);
    }
    let refusals = RefusalLayer.with_filter(targets);
    // Two subscriber types rather than an `Option` layer: a `None` layer counts as interested in
    // every callsite, so the registry then created and closed every zenoh span on the step path
    // (perf: 8 % of a step in one process).
    let _ = if std::env::var_os("RUST_LOG").is_some() {
        let log = tracing_subscriber::fmt::layer()
            .with_writer(std::io::stderr)
            .with_filter(tracing_subscriber::EnvFilter::from_default_env());
        tracing::subscriber::set_global_default(tracing_subscriber::registry().with(refusals).with(log))
    } else {
        tracing::subscriber::set_global_default(tracing_subscriber::registry().with(refusals))
    };
}

/// The refusals seen so far in this process, each with how often it happened.
pub fn refusals() -> Vec<(String, u64)> {
    REFUSALS.lock().map(|g| g.clone()).unwrap_or_default()
}

/// The refusals as a clause to append to a time-out error: empty when there were none.
pub fn refusals_since_start() -> String {
    let r = refusals();
    if r.is_empty() {
        return String::new();
    }
    // The first few say why; the rest only count.
    const SHOWN: usize = 4;
    let mut list: Vec<String> = r
        .iter()
        .take(SHOWN)
        .map(|(s, n)| if *n > 1 { format!("{s} (×{n})") } else { s.clone() })
        .collect();
    if r.len() > SHOWN {
        list.push(format!("and {} more", r.len() - SHOWN));
    }
    format!(". Meanwhile zenoh refused: {}", list.join("; "))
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
        let own = listen_toward("unixsock-stream//tmp/pida.sock").unwrap_or_default();
        let pid = std::process::id();
        assert!(
            own.starts_with(&format!("unixsock-stream//tmp/pida.sock.{pid}.")),
            "{own}"
        );
        assert_ne!(Some(own), listen_toward("unixsock-stream//tmp/pida.sock"));
    }

    #[test]
    fn low_latency_turns_qos_off_and_is_read_back_from_a_file_too() {
        let o = ZenohOptions {
            low_latency: true,
            ..Default::default()
        };
        let c = o.to_config().expect("config");
        assert_eq!(
            c.get_json("transport/unicast/qos/enabled").ok().as_deref(),
            Some("false")
        );
        assert!(o.is_low_latency().expect("mode"));
        assert!(!ZenohOptions::default().is_low_latency().expect("mode"));
        let dir = std::env::temp_dir().join(format!("pida-net-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let file = dir.join("ll.json5");
        std::fs::write(
            &file,
            "{ mode: 'peer', transport: { unicast: { lowlatency: true, qos: { enabled: false } } } }",
        )
        .expect("write");
        let from_file = ZenohOptions {
            config: Some(file),
            ..Default::default()
        };
        assert!(from_file.is_low_latency().expect("mode"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_stale_socket_is_cleared_a_live_one_or_a_plain_file_refused() {
        let dir = std::env::temp_dir().join(format!("pida-sock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let stale = dir.join("stale.sock");
        drop(std::os::unix::net::UnixListener::bind(&stale).expect("bind"));
        assert!(stale.exists(), "a dropped listener leaves its file");
        clear_stale_socket(&stale).expect("a stale socket is removed");
        assert!(!stale.exists());
        let live = dir.join("live.sock");
        let _l = std::os::unix::net::UnixListener::bind(&live).expect("bind");
        let e = clear_stale_socket(&live)
            .expect_err("a live socket is kept")
            .to_string();
        assert!(e.contains("another process listens"), "{e}");
        assert!(live.exists());
        let plain = dir.join("notes.txt");
        std::fs::write(&plain, "keep me").expect("write");
        let e = clear_stale_socket(&plain)
            .expect_err("a plain file is kept")
            .to_string();
        assert!(e.contains("not a socket"), "{e}");
        assert_eq!(std::fs::read_to_string(&plain).ok().as_deref(), Some("keep me"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_shipped_security_templates_are_valid_zenoh_configurations() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/zenoh");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            let o = ZenohOptions {
                config: Some(e.path()),
                ..Default::default()
            };
            if let Err(err) = o.to_config() {
                panic!("{}: {err}", e.path().display());
            }
            n += 1;
        }
        assert_eq!(n, 4, "templates in {}", dir.display());
    }

    #[test]
    fn zenoh_log_lines_are_classified_as_refusals_or_ignored() {
        use tracing::Level;
        let t = "zenoh_transport::unicast::establishment::accept";
        let refusal = |target: &str, m: &str| super::refusal(target, Level::DEBUG, m);
        let pw = refusal(t, "UsrPwd extension - Recv OpenSyn. Invalid password.");
        assert!(pw.is_some_and(|s| s.starts_with("authentication (user/password) failed")));
        let tls = refusal(
            "zenoh_link_tls::unicast",
            "Can not accept TLS connection: peer sent no certificates",
        );
        assert!(tls.is_some_and(|s| s.starts_with("TLS handshake failed")));
        let acl = "zenoh::net::routing::interceptor::access_control";
        assert!(refusal(acl, "abc on all is unauthorized to Put on pida/x/y").is_some());
        assert_eq!(refusal(acl, "abc on all is authorized to Put on pida/x/y"), None);
        assert_eq!(refusal(t, "New transport link accepted from a to b"), None);
    }
}

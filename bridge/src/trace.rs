//! Where a lockstep step's time goes: a per-process record of when each step message was sent and
//! received, for `pida bench lockstep --trace`.
//!
//! Why wall-clock nanoseconds (`CLOCK_REALTIME`) and not `Instant`: the three processes of a run
//! must be read on one time line, and the realtime clock is the one they share on a host (and
//! across network namespaces, which share the kernel). Off unless the environment variable
//! [`ENV`] names a folder, so a run pays nothing for it; on, a mark is a clock read and a push
//! under a mutex nobody else holds for long (tens of nanoseconds against a step of ~150 µs).
//! Each process writes `<folder>/<role>.csv` (`k,mark,ns`) when it ends.

use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};
use std::time::{SystemTime, UNIX_EPOCH};

/// The environment variable that turns the trace on: the folder to write into.
pub const ENV: &str = "PIDA_TRACE";

/// The most marks a process keeps (beyond them marks are dropped and counted): eight bytes of k,
/// one of mark and eight of time each, 64 MiB at most.
const CAPACITY: usize = 1 << 22;

/// A moment of step k's path through the three processes, in the order a sequential step meets
/// them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Mark {
    /// The coordinator handed y_k to zenoh (marks of sending are taken before the put: in the
    /// low-latency transport the put is the socket write, which may run the receiver first).
    YSent = 0,
    /// The estimator peer's callback received y_k.
    YReceived = 1,
    /// The estimator peer handed x̂_k to zenoh.
    EstimateSent = 2,
    /// The controller peer's callback received x̂_k.
    EstimateReceived = 3,
    /// The controller peer handed u_k to zenoh.
    ControlSent = 4,
    /// The coordinator's callback received u_k.
    ControlReceived = 5,
    /// The coordinator's stepping thread took u_k (after its wake-up).
    ControlTaken = 6,
}

impl Mark {
    /// Every mark, in the order of its number.
    pub const ALL: [Mark; 7] = [
        Mark::YSent,
        Mark::YReceived,
        Mark::EstimateSent,
        Mark::EstimateReceived,
        Mark::ControlSent,
        Mark::ControlReceived,
        Mark::ControlTaken,
    ];

    /// The mark of number `n`, if any.
    pub fn from_number(n: u8) -> Option<Mark> {
        Self::ALL.get(usize::from(n)).copied()
    }
}

/// The marks kept (step, mark, ns) and how many were dropped past [`CAPACITY`].
#[derive(Default)]
struct Marks {
    kept: Vec<(u64, u8, u64)>,
    dropped: u64,
}

struct Trace {
    folder: PathBuf,
    marks: Mutex<Marks>,
}

fn trace() -> Option<&'static Trace> {
    static TRACE: OnceLock<Option<Trace>> = OnceLock::new();
    TRACE
        .get_or_init(|| {
            let folder = std::env::var_os(ENV).filter(|v| !v.is_empty())?;
            Some(Trace {
                folder: PathBuf::from(folder),
                marks: Mutex::new(Marks {
                    kept: Vec::with_capacity(1 << 16),
                    dropped: 0,
                }),
            })
        })
        .as_ref()
}

/// Whether this process traces.
pub fn enabled() -> bool {
    trace().is_some()
}

/// Now, in nanoseconds of the realtime clock (0 if the clock is before 1970).
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// Records `mark` of step `k` at `ns` (from [`now_ns`], taken where the event happened).
pub fn mark_at(k: u64, mark: Mark, ns: u64) {
    if let Some(t) = trace() {
        let mut g = t.marks.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if g.kept.len() < CAPACITY {
            g.kept.push((k, mark as u8, ns));
        } else {
            g.dropped += 1;
        }
    }
}

/// The latest arrival of u in this process ([`control_arrived`]), taken by the stepping thread.
static ARRIVAL: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Notes that a u arrived now (in the callback, before its step is known): in a lockstep one u
/// is in flight at a time, so the stepping thread that accepts u_k takes this as its arrival.
pub fn control_arrived() {
    if enabled() {
        ARRIVAL.store(now_ns(), std::sync::atomic::Ordering::Relaxed);
    }
}

/// Records u_k's arrival ([`control_arrived`]) and that the stepping thread takes it now.
pub fn control_taken(k: u64) {
    if enabled() {
        let arrived = ARRIVAL.load(std::sync::atomic::Ordering::Relaxed);
        mark_at(k, Mark::ControlReceived, arrived);
        mark_at(k, Mark::ControlTaken, now_ns());
    }
}

/// Records `mark` of step `k` now.
pub fn mark(k: u64, mark: Mark) {
    if enabled() {
        mark_at(k, mark, now_ns());
    }
}

/// Writes this process's marks to `<folder>/<name>.csv` (through a temporary name), if tracing;
/// the marks are kept, so a later call writes them all again.
pub fn write(name: &str) -> std::io::Result<()> {
    use std::fmt::Write as _;
    let Some(t) = trace() else {
        return Ok(());
    };
    let g = t.marks.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let mut s = String::with_capacity(g.kept.len() * 24 + 32);
    s.push_str("k,mark,ns\n");
    for (k, m, ns) in &g.kept {
        let _ = writeln!(s, "{k},{m},{ns}");
    }
    if g.dropped > 0 {
        tracing::warn!("trace: {} marks past the first {CAPACITY} dropped", g.dropped);
    }
    std::fs::create_dir_all(&t.folder)?;
    let path = t.folder.join(format!("{name}.csv"));
    let tmp = t.folder.join(format!(".{name}.csv.tmp"));
    std::fs::write(&tmp, s)?;
    std::fs::rename(&tmp, &path)
}

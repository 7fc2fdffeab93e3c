//! `pida observe --run-id ID [--mcap FILE] [--live]`: a running run's telemetry, from anywhere on the
//! zenoh network, written as MCAP and/or served live. The run does not know or wait for it.
//!
//! Telemetry carries every step's truth, estimate, setpoint, measurement, thrusts, the controller's
//! record (channel demands, saturation) and disturbance: the MCAP has the channels of `pida fly
//! --mcap`, the values of the run's CSV bit for bit. An observer that starts mid-run, misses records
//! or never sees the run's end writes what it saw, marked partial (`pida.observed` metadata: first and
//! last step, steps seen and missing, why). Episode records (tuning over zenoh) are shown live only.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use crate::{Result, bail};
use bridge::observer::{Observer, Seen};
use bridge::protocol::Kind;

use crate::lockstep::{ZenohArgs, secs};
use crate::mcap_out::{Frame, McapOut};

/// `pida observe`'s options.
#[derive(Debug, Clone)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct ObserveArgs {
    /// The run to observe (its keys lie under pida/<run-id>/).
    #[cfg_attr(feature = "cli", arg(long))]
    pub run_id: String,
    /// Write what is seen as MCAP (renamed into place when the run ends or the observer stops).
    #[cfg_attr(feature = "cli", arg(long, value_name = "FILE"))]
    pub mcap: Option<PathBuf>,
    /// The live view.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub view: crate::live::LiveArgs,
    /// Longest wait for the first record, s.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 60.0))]
    pub startup_timeout: f64,
    /// Longest silence after a record before the observer gives up (the file is then partial), s.
    #[cfg_attr(feature = "cli", arg(long, default_value_t = 10.0))]
    pub timeout: f64,
    /// zenoh configuration.
    #[cfg_attr(feature = "cli", command(flatten))]
    pub zenoh: ZenohArgs,
    /// Set to stop (the binary gives its Ctrl-C flag).
    #[cfg_attr(feature = "cli", arg(skip))]
    pub cancel: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

/// What was seen of the run.
#[derive(Default)]
struct Tally {
    first: Option<u64>,
    last: Option<u64>,
    steps: u64,
    missing: u64,
    episodes: u64,
    end: Option<String>,
}

/// Observes until the run ends, the telemetry falls silent, or Ctrl-C.
pub fn run(a: &ObserveArgs) -> Result<()> {
    if a.mcap.is_none() && a.view.live.is_none() {
        bail!("pida observe: nothing to do; pass --mcap FILE, --live, or both");
    }
    let stop = a.cancel.clone();
    let (startup, silence) = (
        secs("--startup-timeout", a.startup_timeout)?,
        secs("--timeout", a.timeout)?,
    );
    let session = a.zenoh.options().open()?;
    let mut obs = Observer::subscribe(&session, &a.run_id)?;
    let view = a.view.start(false, startup, &a.cancel)?;
    let live = view.as_ref();
    eprintln!("observing run `{}` (zenoh id {})", a.run_id, session.zid());
    let mut setup = BTreeMap::new();
    setup.insert("run".to_owned(), a.run_id.clone());
    setup.insert("source".to_owned(), "telemetry (pida observe)".to_owned());
    let mut out = match &a.mcap {
        Some(p) => Some(McapOut::create(
            p,
            &setup,
            crate::mcap_out::Shape {
                period: None,
                every: 1,
                measurements: true,
                compact: false,
            },
        )?),
        None => None,
    };
    let mut tally = Tally::default();
    let mut quiet = Duration::ZERO;
    let why_stopped = loop {
        if stop.load(std::sync::atomic::Ordering::SeqCst) {
            break "interrupted (Ctrl-C)".to_owned();
        }
        let limit = if tally.first.is_none() { startup } else { silence };
        let slice = Duration::from_millis(200);
        let m = match obs.next(slice) {
            Seen::Record(m) => m,
            Seen::Quiet => {
                quiet += slice;
                if quiet >= limit {
                    break format!("no telemetry for {:.0} s", limit.as_secs_f64());
                }
                continue;
            }
        };
        quiet = Duration::ZERO;
        match (m.kind, m.episode) {
            (Kind::End, None) => {
                tally.end = m.status.clone();
                break String::new();
            }
            (Kind::Step, episode) => {
                let Some(f) = Frame::of_telemetry(&m) else {
                    continue;
                };
                if let Some(l) = live {
                    l.offer(f, (f.t * 1e9).round() as u64);
                }
                if episode.is_some() {
                    tally.episodes += u64::from(f.k == 0);
                    continue;
                }
                match tally.last {
                    Some(last) if f.k <= last => continue, // a repeat: zenoh does not reorder
                    Some(last) => tally.missing += f.k - last - 1,
                    None => tally.first = Some(f.k),
                }
                tally.last = Some(f.k);
                tally.steps += 1;
                if let Some(o) = out.as_mut() {
                    o.push(&f)?;
                }
            }
            _ => {}
        }
    };
    if tally.first.is_none() && tally.end.is_none() {
        // Nothing seen: no file (the temporary one goes with `out`), and an error.
        drop(out);
        bail!(
            "no telemetry of run `{}`: {why_stopped} (a `pida fly --run-id ID` run is named ID-<scenario>; {} refused)",
            a.run_id,
            obs.refused().0.total()
        );
    }
    let partial = tally.first != Some(0) || tally.missing > 0 || tally.end.is_none();
    let mut why = Vec::new();
    if let Some(f) = tally.first.filter(|f| *f > 0) {
        why.push(format!("started at step {f}"));
    }
    if tally.missing > 0 {
        why.push(format!("{} steps missing", tally.missing));
    }
    if tally.end.is_none() {
        why.push(format!("no end record ({why_stopped})"));
    }
    let range = match (tally.first, tally.last) {
        (Some(f), Some(l)) => format!("steps {f}..={l}, {} records", tally.steps),
        _ => "no step".to_owned(),
    };
    let status = tally.end.clone().unwrap_or_else(|| why_stopped.clone());
    if let Some(mut o) = out.take() {
        let mut meta = BTreeMap::new();
        meta.insert("partial".to_owned(), partial.to_string());
        meta.insert(
            "first_step".to_owned(),
            tally.first.map_or(String::new(), |v| v.to_string()),
        );
        meta.insert(
            "last_step".to_owned(),
            tally.last.map_or(String::new(), |v| v.to_string()),
        );
        meta.insert("steps_seen".to_owned(), tally.steps.to_string());
        meta.insert("steps_missing".to_owned(), tally.missing.to_string());
        meta.insert("end".to_owned(), status.clone());
        meta.insert("why_partial".to_owned(), why.join("; "));
        o.metadata("pida.observed", meta)?;
        o.finish()?;
    }
    let marked = if partial {
        format!(" (partial: {})", why.join("; "))
    } else {
        String::new()
    };
    println!(
        "observed run `{}`: {range}, end: {status}{marked}; {} refused, {} oversized{}",
        a.run_id,
        obs.refused().0.total(),
        obs.refused().1,
        if tally.episodes > 0 {
            format!(", {} episodes shown live", tally.episodes)
        } else {
            String::new()
        }
    );
    if let Some(p) = &a.mcap {
        println!("  mcap: {}", p.display());
    }
    crate::live::report(live);
    if stop.load(std::sync::atomic::Ordering::SeqCst) {
        return Err(crate::Error::Interrupted(format!("observing run `{}`", a.run_id)));
    }
    Ok(())
}

/// Feeds run `run`'s telemetry to the live view from a thread of its own, until the guard drops:
/// `pida tune --transport zenoh --live` shows the episodes the bridge flies this way.
pub fn feed_live(session: &zenoh::Session, run: &str, live: &crate::live::Live) -> Result<FeedGuard> {
    let live = live.feeder();
    let mut obs = Observer::subscribe(session, run)?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    std::thread::Builder::new()
        .name("live-feed".into())
        .spawn(move || {
            while !flag.load(std::sync::atomic::Ordering::Relaxed) {
                if let Seen::Record(m) = obs.next(Duration::from_millis(200))
                    && let Some(f) = Frame::of_telemetry(&m)
                {
                    live.offer(f, (f.t * 1e9).round() as u64);
                }
            }
        })?;
    Ok(FeedGuard(stop))
}

/// Stops [`feed_live`]'s thread when dropped.
pub struct FeedGuard(std::sync::Arc<std::sync::atomic::AtomicBool>);

impl Drop for FeedGuard {
    fn drop(&mut self) {
        self.0.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

//! `pida bench soak --steps N`: the lockstep as three processes over TCP (bridge, estimator peer,
//! controller peer) for N steps of the spiral while a rogue in this process publishes garbage on every
//! key of the run at 1 kHz (malformed bytes, another version, another run, our run without the
//! session nonce, stale steps with the nonce it overheard). It reports whether the CSV equals the
//! in-process run's (SHA-256 of both, so a 10⁶-step CSV need not be held twice), the refusals each
//! process counted, and the resident set size of each process at the start and the end of the run
//! (sampled from /proc once a second: flat means no growth per step).

use std::fmt::Write as _;
use std::io::Read as _;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use flight::{Context, Result, bail};
use serde::Serialize;
use sha2::Digest;
use zenoh::Wait;

/// RSS of one process over the run, kB.
#[derive(Debug, Clone, Serialize)]
struct Rss {
    process: String,
    /// The first sample, 2 s after the start (the start-up over, stepping under way).
    start_kb: u64,
    /// The sample halfway through the run.
    mid_kb: u64,
    end_kb: u64,
    max_kb: u64,
    samples: usize,
}

#[derive(Debug, Serialize)]
struct Soak {
    steps: u64,
    wall_s: f64,
    us_per_step: f64,
    csv_identical_to_in_process: bool,
    csv_sha256: String,
    rogue_messages_sent: u64,
    /// What each process printed or wrote about the messages it refused.
    bridge_refused: serde_json::Value,
    estimator_refused: String,
    controller_refused: String,
    rss: Vec<Rss>,
    /// Every how many steps the CSVs keep a row (about 10⁵ rows whatever the steps: a 10⁷-step
    /// CSV of every step would be 12 GB).
    csv_every: u64,
    /// What one sample takes in memory: what a bridge that kept every one would grow by per step
    /// (it keeps none: metrics accumulate as it flies, figures come from a bounded decimation).
    sample_bytes: usize,
    /// The bridge's RSS growth from the first sample to its maximum, per step, bytes (the start-up
    /// of a bounded buffer, the figures' decimated samples, shows here; it does not grow with N).
    bridge_growth_bytes_per_step: f64,
    /// The bridge's RSS growth over the second half of the run, kB (flat: about 0).
    bridge_growth_second_half_kb: i64,
}

fn rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}

fn sha256(path: &Path) -> Result<String> {
    let mut f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut h = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    }))
}

/// Publishes garbage on every key of `run` at 1 kHz until `stop`; returns how many messages it sent.
fn rogue(session: &zenoh::Session, run: &str, stop: &AtomicBool, sent: &AtomicU64) -> Result<()> {
    let keys = bridge::protocol::Keys::new(run);
    let names = [
        &keys.reference,
        &keys.measurement,
        &keys.estimate,
        &keys.control,
        &keys.telemetry,
    ];
    let pubs = names
        .iter()
        .map(|k| session.declare_publisher((*k).clone()).wait())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| flight::msg!("rogue publishers: {e}"))?;
    // The nonce, overheard from the coordinator's own messages on y.
    let nonce = Arc::new(std::sync::Mutex::new(String::new()));
    let n2 = nonce.clone();
    let _sub = session
        .declare_subscriber(keys.measurement.clone())
        .callback(move |s| {
            if let Ok(m) = serde_json::from_slice::<serde_json::Value>(&s.payload().to_bytes())
                && let Some(n) = m.get("nonce").and_then(|n| n.as_str())
                && let Ok(mut g) = n2.lock()
                && g.is_empty()
            {
                *g = n.to_owned();
            }
        })
        .wait()
        .map_err(|e| flight::msg!("rogue subscriber: {e}"))?;
    let v = bridge::VERSION;
    let mut i = 0u64;
    let start = Instant::now();
    while !stop.load(Ordering::Acquire) {
        let n = nonce.lock().map(|g| g.clone()).unwrap_or_default();
        let body = match i % 5 {
            0 => b"{\"v\":2,\"run\":\"".to_vec(),
            1 => format!(
                r#"{{"v":{},"run":"{run}","nonce":"{n}","kind":"end","k":0,"t":0}}"#,
                v + 1
            )
            .into_bytes(),
            2 => format!(r#"{{"v":{v},"run":"someone-else","kind":"end","k":0,"t":0}}"#).into_bytes(),
            3 => format!(r#"{{"v":{v},"run":"{run}","kind":"end","k":0,"t":0}}"#).into_bytes(),
            _ => format!(r#"{{"v":{v},"run":"{run}","nonce":"{n}","kind":"step","k":0,"t":0}}"#).into_bytes(),
        };
        let p = &pubs[(i / 5) as usize % pubs.len()];
        p.put(body).wait().map_err(|e| flight::msg!("rogue put: {e}"))?;
        sent.fetch_add(1, Ordering::Relaxed);
        i += 1;
        // 1 kHz on average, whatever the scheduling jitter.
        let due = start + Duration::from_micros(1000 * i);
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    Ok(())
}

fn output(c: Child) -> Result<(bool, String)> {
    let o = c.wait_with_output()?;
    Ok((
        o.status.success(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ),
    ))
}

/// Runs the soak, prints the report, writes `<out>/bench_soak.json`.
pub fn run(out: &Path, steps: u64) -> Result<()> {
    if steps == 0 || steps > scenario::MAX_STEPS {
        bail!("--steps must be 1 to {}", scenario::MAX_STEPS);
    }
    std::fs::create_dir_all(out)?;
    let exe = std::env::current_exe()?;
    let work = std::env::temp_dir().join(format!("pida-bench-soak-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work)?;
    let mut sc = scenario::Scenario::load("spiral")?;
    sc.duration = steps as f64 * sc.period;
    sc.name = "soak".into();
    let sc_path = work.join("soak.toml");
    std::fs::write(&sc_path, toml::to_string(&sc)?)?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let run_id = "soak";
    let zen = work.join("zenoh");
    let every = (steps / 100_000).max(1);
    let every_arg = every.to_string();
    eprintln!("soak: {steps} steps over {ep}, a rogue at 1 kHz on every key, a CSV row every {every} steps");
    let started = Instant::now();
    let bridge = Command::new(&exe)
        .arg("bridge")
        .arg(&sc_path)
        .args([
            "--run-id",
            run_id,
            "--listen",
            &ep,
            "--csv-every",
            &every_arg,
            "--out",
        ])
        .arg(&zen)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()?;
    let mut peers = Vec::new();
    for role in ["estimator", "controller"] {
        peers.push(
            Command::new(&exe)
                .args(["peer", role, "--run-id", run_id, "--connect", &ep])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()?,
        );
    }
    let pids = [
        ("bridge", bridge.id()),
        ("estimator", peers[0].id()),
        ("controller", peers[1].id()),
    ];
    let session = bridge::ZenohOptions {
        connect: vec![ep.clone()],
        // Reachable by the peers too (each pair of peers connects one way only).
        listen: vec!["tcp/127.0.0.1:0".into()],
        ..Default::default()
    }
    .open()?;
    let stop = AtomicBool::new(false);
    let sent = AtomicU64::new(0);
    let (rss, bridge_out, rogue_result) = std::thread::scope(|s| {
        let r = s.spawn(|| rogue(&session, run_id, &stop, &sent));
        let (rss, bridge) = watch(bridge, &pids, started);
        stop.store(true, Ordering::Release);
        (rss, output(bridge), r.join())
    });
    let wall = started.elapsed().as_secs_f64();
    match rogue_result {
        Ok(r) => r?,
        Err(_) => bail!("the rogue thread panicked"),
    }
    let (ok, text) = bridge_out?;
    let mut peer_text = Vec::new();
    for p in peers {
        peer_text.push(output(p)?.1);
    }
    if !ok {
        bail!("the soak's bridge failed: {text}\n{}", peer_text.join("\n"));
    }
    let refused = |t: &str| {
        t.lines()
            .find_map(|l| l.split_once("refused ").map(|(_, r)| r.to_owned()))
            .unwrap_or_else(|| "(not reported)".into())
    };
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(zen.join("soak_lockstep.json"))?)?;
    // The same flight in process, and the two CSVs compared by digest.
    let direct = work.join("direct");
    let status = Command::new(&exe)
        .arg("fly")
        .arg(&sc_path)
        .args(["--transport", "in-process", "--csv-every", &every_arg, "--out"])
        .arg(&direct)
        .stdout(Stdio::null())
        .status()?;
    if !status.success() {
        bail!("the in-process soak flight failed");
    }
    let (a, b) = (sha256(&zen.join("soak.csv"))?, sha256(&direct.join("soak.csv"))?);
    let report = Soak {
        steps,
        wall_s: wall,
        us_per_step: wall * 1e6 / steps as f64,
        csv_identical_to_in_process: a == b,
        csv_sha256: a,
        rogue_messages_sent: sent.load(Ordering::Relaxed),
        bridge_refused: summary.get("rejected").cloned().unwrap_or_default(),
        estimator_refused: refused(&peer_text[0]),
        controller_refused: refused(&peer_text[1]),
        csv_every: every,
        sample_bytes: std::mem::size_of::<sim::Sample>(),
        // From the maximum: the last sample may come after the bridge freed its samples.
        bridge_growth_bytes_per_step: (rss[0].max_kb as f64 - rss[0].start_kb as f64) * 1024.0 / steps as f64,
        bridge_growth_second_half_kb: rss[0].end_kb as i64 - rss[0].mid_kb as i64,
        rss,
    };
    say(&report);
    let json = out.join("bench_soak.json");
    flight::write_atomic(&json, serde_json::to_string_pretty(&report)?)?;
    println!("wrote {}", json.display());
    let _ = std::fs::remove_dir_all(&work);
    if !report.csv_identical_to_in_process {
        bail!("the soak's CSV differs from the in-process run");
    }
    Ok(())
}

/// Samples each process's resident memory once a second from 2 s in (the start-up over) until the
/// bridge exits; the samples and the exited bridge.
fn watch(mut bridge: Child, pids: &[(&str, u32); 3], started: Instant) -> (Vec<Rss>, Child) {
    let mut rss: Vec<Rss> = pids
        .iter()
        .map(|(n, _)| Rss {
            process: (*n).into(),
            start_kb: 0,
            mid_kb: 0,
            end_kb: 0,
            max_kb: 0,
            samples: 0,
        })
        .collect();
    let mut series: Vec<Vec<u64>> = vec![Vec::new(); pids.len()];
    while bridge.try_wait().ok().flatten().is_none() {
        if started.elapsed() > Duration::from_secs(2) {
            for ((row, (_, pid)), series) in rss.iter_mut().zip(pids).zip(&mut series) {
                if let Some(kb) = rss_kb(*pid) {
                    series.push(kb);
                    if row.samples == 0 {
                        row.start_kb = kb;
                    }
                    row.end_kb = kb;
                    row.max_kb = row.max_kb.max(kb);
                    row.samples += 1;
                }
            }
        }
        std::thread::sleep(Duration::from_secs(1));
    }
    for (row, series) in rss.iter_mut().zip(&series) {
        row.mid_kb = series.get(series.len() / 2).copied().unwrap_or(0);
    }
    (rss, bridge)
}

/// The benchmark's lines.
fn say(report: &Soak) {
    println!(
        "soak: {} steps in {:.1} s ({:.1} µs/step); CSV {} the in-process run; rogue sent {}",
        report.steps,
        report.wall_s,
        report.us_per_step,
        if report.csv_identical_to_in_process {
            "identical to"
        } else {
            "DIFFERS from"
        },
        report.rogue_messages_sent
    );
    println!(
        "refused: bridge {}, estimator {}, controller {}",
        report.bridge_refused, report.estimator_refused, report.controller_refused
    );
    for r in &report.rss {
        println!(
            "RSS {}: {} kB at the start, {} kB halfway, {} kB at the end, {} kB max ({} samples)",
            r.process, r.start_kb, r.mid_kb, r.end_kb, r.max_kb, r.samples
        );
    }
    println!(
        "the bridge grew {:.2} bytes per step from the start, {} kB over the second half (keeping \
         every sample would be {} bytes per step)",
        report.bridge_growth_bytes_per_step, report.bridge_growth_second_half_kb, report.sample_bytes
    );
}

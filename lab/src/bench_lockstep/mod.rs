//! `pida bench lockstep`: the 60 s spiral at 1 kHz over zenoh, all in one process and as three
//! processes on one host, over tcp/127.0.0.1 and over unix sockets, in zenoh's default and
//! low-latency transports, pinned to one core and not, each next to zenoh's raw ping-pong round
//! trip for the same payload, setting and placement, measured in the same run.
//!
//! Why ratios: this machine is shared and noisy; a lockstep step is judged against the raw hops it
//! needs (the chain needs three one-way hops, 1.5 round trips), measured minutes apart at most.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::mpsc::channel;
use std::time::{Duration, Instant};

use bridge::protocol::Encoding;
use controller::PidaGains;
use flight::{Result, bail};
use scenario::Scenario;
use serde::Serialize;
use sim::EstimatorKind;
use zenoh::Wait;
use zenoh::qos::CongestionControl;

use flight::lockstep::{LockstepArgs, Transport, ZenohArgs};
use flight::results::LockstepSummary;

mod netns;
mod trace;

use netns::Netns;
use trace::{Hops, hops};

/// A step message's size: the measurement message of the spiral is about this long.
const PAYLOAD: usize = 320;
const ROUNDS: usize = 5_000;

/// How three processes on this host reach each other.
#[derive(Debug, Clone, Copy)]
struct Setting {
    /// Unix sockets instead of tcp/127.0.0.1.
    unix: bool,
    /// zenoh's low-latency transport (QoS off).
    low_latency: bool,
}

impl Setting {
    fn name(self) -> String {
        format!(
            "{}, {}",
            if self.unix {
                "unixsock-stream"
            } else {
                "tcp/127.0.0.1"
            },
            if self.low_latency {
                "low latency"
            } else {
                "default"
            }
        )
    }

    /// A fresh endpoint of this setting (a free port, or a socket path of its own).
    fn endpoint(self, work: &Path, tag: &str) -> Result<String> {
        Ok(if self.unix {
            std::fs::create_dir_all(work)?;
            format!("unixsock-stream/{}", work.join(format!("{tag}.sock")).display())
        } else {
            format!("tcp/127.0.0.1:{}", free_port()?)
        })
    }

    fn flags(self) -> Vec<&'static str> {
        if self.low_latency {
            vec!["--zenoh-low-latency"]
        } else {
            vec![]
        }
    }
}

#[derive(Serialize)]
struct Row {
    placement: String,
    lockstep_wall_s: f64,
    steps: u64,
    steps_per_s: f64,
    realtime_factor: f64,
    us_per_step: f64,
    raw_rtt_us_mean: f64,
    raw_rtt_us_median: f64,
    sequential_hops: f64,
    ratio_to_raw_hops: f64,
    /// With `--trace`: where the step's time went, medians per segment.
    #[serde(skip_serializing_if = "Option::is_none")]
    trace: Option<Hops>,
}

fn stats(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    (mean, v.get(v.len() / 2).copied().unwrap_or(f64::NAN))
}

/// Round trips between this process and a `pida bench-pong` (or, with `local`, inside one session).
fn ping(connect: Option<&str>, run: &str, low_latency: bool) -> Result<Vec<f64>> {
    let z = ZenohArgs {
        connect: connect.into_iter().map(str::to_owned).collect(),
        zenoh_low_latency: low_latency,
        ..Default::default()
    };
    let session = z.options().open()?;
    let (ping_key, pong_key) = (format!("pida-bench/{run}/ping"), format!("pida-bench/{run}/pong"));
    let _local_pong = if connect.is_none() {
        let s2 = session.clone();
        let pk = pong_key.clone();
        Some(
            session
                .declare_subscriber(ping_key.clone())
                .callback(move |s| {
                    let _ = s2
                        .put(pk.clone(), s.payload().clone())
                        .congestion_control(CongestionControl::Block)
                        .express(true)
                        .wait();
                })
                .wait()
                .map_err(|e| flight::msg!("{e}"))?,
        )
    } else {
        None
    };
    let (tx, rx) = channel();
    let _sub = session
        .declare_subscriber(pong_key)
        .callback(move |_| {
            let _ = tx.send(Instant::now());
        })
        .wait()
        .map_err(|e| flight::msg!("{e}"))?;
    let publisher = session
        .declare_publisher(ping_key)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| flight::msg!("{e}"))?;
    let deadline = Instant::now() + Duration::from_secs(20);
    // Matched, and one round made it (the pong side's own publisher is matched too).
    loop {
        if Instant::now() > deadline {
            bail!("the ping-pong peer never answered");
        }
        if publisher
            .matching_status()
            .wait()
            .map(|m| m.matching())
            .unwrap_or(false)
        {
            publisher
                .put(vec![0u8; PAYLOAD])
                .wait()
                .map_err(|e| flight::msg!("{e}"))?;
            if rx.recv_timeout(Duration::from_millis(100)).is_ok() {
                break;
            }
        } else {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    while rx.try_recv().is_ok() {}
    let mut rtts = Vec::with_capacity(ROUNDS);
    let payload = vec![7u8; PAYLOAD];
    for _ in 0..ROUNDS {
        let t0 = Instant::now();
        publisher
            .put(payload.clone())
            .wait()
            .map_err(|e| flight::msg!("{e}"))?;
        let t1 = rx
            .recv_timeout(Duration::from_secs(5))
            .map_err(|_| flight::msg!("a pong was lost"))?;
        rtts.push((t1 - t0).as_secs_f64() * 1e6);
    }
    Ok(rtts)
}

/// `pida bench-pong`: echoes every ping (the far end of the raw round trip).
pub fn pong(listen: &str, run: &str, rounds: usize, low_latency: bool) -> Result<()> {
    let z = ZenohArgs {
        listen: vec![listen.to_owned()],
        zenoh_low_latency: low_latency,
        ..Default::default()
    };
    let session = z.options().open()?;
    let pong_key = format!("pida-bench/{run}/pong");
    let publisher = session
        .declare_publisher(pong_key)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| flight::msg!("{e}"))?;
    let (tx, rx) = channel();
    let _sub = session
        .declare_subscriber(format!("pida-bench/{run}/ping"))
        .callback(move |s| {
            let _ = tx.send(s.payload().clone());
        })
        .wait()
        .map_err(|e| flight::msg!("{e}"))?;
    let mut n = 0;
    while n < rounds + 1_000 {
        match rx.recv_timeout(Duration::from_secs(20)) {
            Ok(p) => {
                publisher.put(p).wait().map_err(|e| flight::msg!("{e}"))?;
                n += 1;
            }
            Err(_) => break,
        }
    }
    Ok(())
}

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

fn command(pin: bool, exe: &Path) -> Command {
    command_in(None, pin, exe)
}

/// `exe` run in network namespace `ns` (`ip netns exec`), or here.
fn command_in(ns: Option<&str>, pin: bool, exe: &Path) -> Command {
    if let Some(ns) = ns {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]);
        if pin {
            c.args(["taskset", "-c", "0"]);
        }
        c.arg(exe);
        return c;
    }
    if pin {
        let mut c = Command::new("taskset");
        c.args(["-c", "0"]).arg(exe);
        c
    } else {
        Command::new(exe)
    }
}

/// Raw round trips to a ponger process with the given placement and setting.
fn raw_remote(pin: bool, exe: &Path, work: &Path, tag: &str, setting: Setting) -> Result<Vec<f64>> {
    let ep = setting.endpoint(work, tag)?;
    raw_to(None, &ep, pin, exe, tag, setting)
}

/// Raw round trips to a ponger listening on `ep`, in namespace `ns` or here.
fn raw_to(
    ns: Option<&str>,
    ep: &str,
    pin: bool,
    exe: &Path,
    tag: &str,
    setting: Setting,
) -> Result<Vec<f64>> {
    let mut ponger = command_in(ns, pin, exe)
        .args(["bench-pong", "--listen", ep, "--run-id", tag, "--rounds"])
        .arg(ROUNDS.to_string())
        .args(setting.flags())
        .stdout(Stdio::null())
        .spawn()?;
    let r = ping(Some(ep), tag, setting.low_latency);
    let _ = ponger.kill();
    let _ = ponger.wait();
    r
}

/// The spiral with bridge, estimator and controller as three processes.
fn lockstep_remote(
    pin: bool,
    exe: &Path,
    dir: &Path,
    tag: &str,
    encoding: Encoding,
    setting: Setting,
) -> Result<Traced> {
    let ep = setting.endpoint(dir, tag)?;
    lockstep_at(&ep, None, pin, exe, dir, tag, encoding, setting)
}

/// A lockstep run's summary, and with `trace` its segments.
type Traced = (LockstepSummary, Option<Hops>);

/// The spiral with the bridge listening on `ep`, the estimator in namespace `estimator_ns` (or
/// here) and the controller here.
#[allow(clippy::too_many_arguments)] // one call site per placement; a struct would only rename them
fn lockstep_at(
    ep: &str,
    estimator_ns: Option<&str>,
    pin: bool,
    exe: &Path,
    dir: &Path,
    tag: &str,
    encoding: Encoding,
    setting: Setting,
) -> Result<Traced> {
    let ep = ep.to_owned();
    let out = dir.join(tag);
    let trace_dir = dir.join(format!("{tag}-trace"));
    let traced = |mut c: Command| {
        if TRACE.load(std::sync::atomic::Ordering::Relaxed) {
            c.env(bridge::trace::ENV, &trace_dir);
        }
        c
    };
    let mut bridge = traced(command(pin, exe))
        .args(["bridge", "spiral", "--run-id", tag, "--listen", &ep, "--encoding"])
        .arg(encoding.name())
        .args(setting.flags())
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .spawn()?;
    let mut peers = Vec::new();
    for role in ["estimator", "controller"] {
        let ns = if role == "estimator" { estimator_ns } else { None };
        peers.push(
            traced(command_in(ns, pin, exe))
                .args(["peer", role, "--run-id", tag, "--connect", &ep])
                .args(setting.flags())
                .stdout(Stdio::null())
                .spawn()?,
        );
    }
    let status = bridge.wait()?;
    for mut p in peers {
        let _ = p.wait();
    }
    if !status.success() {
        bail!("the {tag} bridge failed");
    }
    let text = std::fs::read_to_string(out.join("spiral_lockstep.json"))?;
    let summary = serde_json::from_str(&text)?;
    let hops = if TRACE.load(std::sync::atomic::Ordering::Relaxed) {
        Some(hops(&trace_dir)?)
    } else {
        None
    };
    Ok((summary, hops))
}

/// Whether this run traces its three-process rows (`--trace`).
static TRACE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Runs the benchmark, prints the table, writes `<out>/bench_lockstep.json`; with `trace`, every
/// three-process row also says where its step's time went (`bridge::trace`).
pub fn run(out: &Path, trace: bool) -> Result<()> {
    TRACE.store(trace, std::sync::atomic::Ordering::Relaxed);
    std::fs::create_dir_all(out)?;
    let exe = std::env::current_exe()?;
    let sc = Scenario::load("spiral")?;
    let gains = controller::ControllerGains::Pida(PidaGains::paper());
    let work: PathBuf = std::env::temp_dir().join(format!("pida-bench-lockstep-{}", std::process::id()));
    let mut rows = Vec::new();

    // In-process loop, for scale.
    let t0 = Instant::now();
    let mut e = sim::Episode::flying(&sc, &gains, sc.seed, sim::EstimatorKind::None)?;
    e.run(|_| {});
    let direct = t0.elapsed().as_secs_f64();

    // All in one process: one zenoh session; the step messages in either encoding.
    for encoding in [Encoding::Json, Encoding::Binary] {
        let mut samples = 0u64;
        let (report, _) = flight::lockstep::fly_zenoh(
            &sc,
            &gains,
            sc.seed,
            EstimatorKind::None,
            &LockstepArgs {
                transport: Transport::Zenoh,
                encoding,
                ..Default::default()
            },
            |_| samples += 1,
        )?;
        let (mean, median) = stats(ping(None, "local", false)?);
        rows.push(row(
            &format!("one process (one session), {}", encoding.name()),
            report.wall.as_secs_f64(),
            samples,
            mean,
            median,
        ));
    }

    let have_taskset = Command::new("taskset").arg("-V").output().is_ok();
    for pin in [true, false] {
        if pin && !have_taskset {
            println!("taskset not found: the pinned rows are not measured");
            continue;
        }
        let tag = if pin { "pinned" } else { "unpinned" };
        for (i, (unix, low_latency)) in [(false, false), (false, true), (true, false), (true, true)]
            .into_iter()
            .enumerate()
        {
            let setting = Setting { unix, low_latency };
            let raw = raw_remote(pin, &exe, &work, &format!("raw-{tag}-{i}"), setting)?;
            let (mean, median) = stats(raw);
            // JSON only in the first setting, for scale: the encoding costs the same in every one.
            let encodings: &[Encoding] = if i == 0 {
                &[Encoding::Json, Encoding::Binary]
            } else {
                &[Encoding::Binary]
            };
            for &encoding in encodings {
                let e = encoding.name();
                let t = format!("bench-{tag}-{i}-{e}");
                let (s, hops) = lockstep_remote(pin, &exe, &work, &t, encoding, setting)?;
                let place = if pin {
                    format!(
                        "3 processes, {}, all on core 0 (taskset -c 0), {e}",
                        setting.name()
                    )
                } else {
                    format!("3 processes, {}, unpinned, {e}", setting.name())
                };
                rows.push(Row {
                    trace: hops,
                    ..row(&place, s.wall_s, s.samples, mean, median)
                });
            }
        }
    }
    // Two network namespaces (this one and another) joined by a veth pair: separate hosts as far
    // as zenoh can tell. The estimator runs over there, so y and x̂ cross the pair, u does not.
    match Netns::up(&format!("pbl{}", std::process::id() % 100_000)) {
        Ok(Some(ns)) => {
            for low_latency in [false, true] {
                let setting = Setting {
                    unix: false,
                    low_latency,
                };
                let name = format!("veth, {}", if low_latency { "low latency" } else { "default" });
                let t = format!("raw-ns-{}", u8::from(low_latency));
                let raw = raw_to(
                    Some(&ns.name),
                    &format!("tcp/{}:{}", Netns::THEIRS, free_port()?),
                    false,
                    &exe,
                    &t,
                    setting,
                )?;
                let (mean, median) = stats(raw);
                let t = format!("bench-ns-{}", u8::from(low_latency));
                let ep = format!("tcp/{}:{}", Netns::OURS, free_port()?);
                let (s, hops) = lockstep_at(
                    &ep,
                    Some(&ns.name),
                    false,
                    &exe,
                    &work,
                    &t,
                    Encoding::Binary,
                    setting,
                )?;
                rows.push(Row {
                    trace: hops,
                    ..row(
                    &format!(
                        "3 processes, the estimator in another network namespace ({name}), unpinned, binary"
                    ),
                    s.wall_s,
                    s.samples,
                    mean,
                    median,
                )
                });
            }
        }
        Ok(None) => {}
        Err(e) => println!("the network-namespace rows are not measured: {e}"),
    }
    let _ = std::fs::remove_dir_all(&work);

    println!(
        "in-process loop (no zenoh): {direct:.3} s for 60 s, {:.0}x real time",
        60.0 / direct
    );
    println!(
        "| placement | wall [s] | steps/s | x real time | µs/step | raw RTT mean / median [µs] | 1.5 RTT [µs] | ratio |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {:.3} | {:.0} | {:.1} | {:.1} | {:.1} / {:.1} | {:.1} | {:.2} |",
            r.placement,
            r.lockstep_wall_s,
            r.steps_per_s,
            r.realtime_factor,
            r.us_per_step,
            r.raw_rtt_us_mean,
            r.raw_rtt_us_median,
            r.sequential_hops * r.raw_rtt_us_mean / 2.0,
            r.ratio_to_raw_hops
        );
    }
    trace::print(
        rows.iter()
            .filter_map(|r| r.trace.as_ref().map(|h| (r.placement.as_str(), h))),
    );
    let json = out.join("bench_lockstep.json");
    flight::write_atomic(
        &json,
        serde_json::to_string_pretty(&serde_json::json!({
            "payload_bytes": PAYLOAD,
            "raw_rounds": ROUNDS,
            "in_process_wall_s": direct,
            "rows": rows,
        }))?,
    )?;
    println!("wrote {}", json.display());
    Ok(())
}

fn row(placement: &str, wall: f64, steps: u64, rtt_mean: f64, rtt_median: f64) -> Row {
    let us = wall / steps.max(1) as f64 * 1e6;
    // The chain's sequential path: y → estimator → x̂ → controller → u → bridge, three one-way hops.
    let hops = 3.0;
    Row {
        placement: placement.to_owned(),
        lockstep_wall_s: wall,
        steps,
        steps_per_s: steps as f64 / wall,
        realtime_factor: 60.0 / wall,
        us_per_step: us,
        raw_rtt_us_mean: rtt_mean,
        raw_rtt_us_median: rtt_median,
        sequential_hops: hops,
        ratio_to_raw_hops: us / (hops * rtt_mean / 2.0),
        trace: None,
    }
}

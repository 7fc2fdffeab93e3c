//! `pida bench live`: what a connected live viewer costs the run. The 60 s spiral with the GF, in
//! process and over zenoh in one process (binary steps), each flown without the view and with it
//! (`--live` on 127.0.0.1, one viewer subscribed to every channel and reading everything),
//! alternated, medians of `rounds` pairs; the samples of both must be identical.
//!
//! The viewer is a `tungstenite` client thread in this process: it competes for the same two cores,
//! which is the harder case.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use bridge::protocol::Encoding;
use flight::{Context, Result, bail};
use scenario::Scenario;
use sim::lineup::median;
use sim::{EstimatorKind, Sample};

use flight::live::Live;
use flight::lockstep::{LockstepArgs, Transport};
use flight::mcap_out::Frame;

/// A Foxglove WebSocket client that subscribes to every advertised channel and counts the message
/// frames it reads, until `stop`.
fn viewer(port: u16, stop: Arc<AtomicBool>, frames: Arc<AtomicU64>) -> Result<std::thread::JoinHandle<()>> {
    use tungstenite::client::IntoClientRequest as _;
    let mut req = format!("ws://127.0.0.1:{port}")
        .into_client_request()
        .map_err(|e| flight::msg!("viewer request: {e}"))?;
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        tungstenite::http::HeaderValue::from_static("foxglove.sdk.v1"),
    );
    let (mut ws, _) = tungstenite::connect(req).map_err(|e| flight::msg!("viewer: cannot connect: {e}"))?;
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_millis(50)))?;
    }
    Ok(std::thread::spawn(move || {
        while !stop.load(Ordering::Relaxed) {
            match ws.read() {
                Ok(tungstenite::Message::Text(t)) => {
                    let Ok(m) = serde_json::from_str::<serde_json::Value>(t.as_str()) else {
                        continue;
                    };
                    if m["op"] == "advertise" {
                        let subs: Vec<serde_json::Value> = m["channels"]
                            .as_array()
                            .into_iter()
                            .flatten()
                            .enumerate()
                            .map(|(i, c)| serde_json::json!({"id": i + 1, "channelId": c["id"]}))
                            .collect();
                        let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string();
                        let _ = ws.send(tungstenite::Message::text(msg));
                    }
                }
                Ok(tungstenite::Message::Binary(_)) => {
                    frames.fetch_add(1, Ordering::Relaxed);
                }
                Ok(_) => {}
                Err(tungstenite::Error::Io(e))
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(_) => break,
            }
        }
    }))
}

/// One flight: its samples and the stepping's wall time per step, µs.
fn fly(sc: &Scenario, transport: Transport, live: Option<&Live>) -> Result<(Vec<Sample>, f64)> {
    let gains = controller::ControllerGains::Pida(controller::PidaGains::paper());
    let mut samples = Vec::with_capacity(sc.steps() as usize + 1);
    let mut keep = |s: &Sample| {
        samples.push(*s);
        if let Some(l) = live {
            let f = Frame::of(s);
            l.offer(f, f.ns(sc.period));
        }
    };
    let wall = match transport {
        Transport::InProcess => {
            let mut e = sim::Episode::flying(sc, &gains, sc.seed, EstimatorKind::Gf)?;
            let t0 = Instant::now();
            e.run(&mut keep);
            t0.elapsed()
        }
        Transport::Zenoh => {
            let args = LockstepArgs {
                transport,
                encoding: Encoding::Binary,
                ..Default::default()
            };
            let (r, _) =
                flight::lockstep::fly_zenoh(sc, &gains, sc.seed, EstimatorKind::Gf, &args, &mut keep)?;
            r.wall
        }
    };
    let us = wall.as_secs_f64() * 1e6 / samples.len().max(1) as f64;
    Ok((samples, us))
}

/// Runs the benchmark, writes `bench_live.json` and prints the table.
pub fn run(out: &Path, rounds: usize) -> Result<()> {
    std::fs::create_dir_all(out)?;
    let sc = Scenario::load("spiral")?;
    let live = Live::start("127.0.0.1:0", 100.0, false)?;
    let (stop, frames) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicU64::new(0)));
    let client = viewer(live.port(), stop.clone(), frames.clone())?;
    let start = Instant::now();
    while live.clients() == 0 && start.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(10));
    }
    if live.clients() == 0 {
        bail!("the benchmark's viewer did not connect");
    }
    std::thread::sleep(Duration::from_millis(300));
    let mut rows = Vec::new();
    let mut text = String::from(
        "| transport | without view [µs/step] | with a viewer [µs/step] | overhead | frames read |\n|---|---|---|---|---|\n",
    );
    for (name, transport) in [
        ("in process", Transport::InProcess),
        ("zenoh, one process, binary", Transport::Zenoh),
    ] {
        let (mut plain, mut seen) = (Vec::new(), Vec::new());
        let before = frames.load(Ordering::Relaxed);
        for _ in 0..rounds.max(1) {
            let (a, us_a) = fly(&sc, transport, None)?;
            let (b, us_b) = fly(&sc, transport, Some(&live))?;
            if a != b {
                bail!("{name}: the flight with the viewer differs from the one without");
            }
            plain.push(us_a);
            seen.push(us_b);
        }
        let read = frames.load(Ordering::Relaxed) - before;
        let (p, s) = (median(plain.clone()), median(seen.clone()));
        let overhead = s / p - 1.0;
        text.push_str(&format!(
            "| {name} | {p:.3} | {s:.3} | {:+.1} % | {read} |\n",
            overhead * 100.0
        ));
        rows.push(
            serde_json::json!({"transport": name, "without_us_per_step": plain,
            "with_viewer_us_per_step": seen, "median_without": p, "median_with": s,
            "overhead": overhead, "frames_read": read}),
        );
    }
    stop.store(true, Ordering::Relaxed);
    let _ = client.join();
    println!("{text}");
    flight::write_atomic(&out.join("bench_live.md"), &text)?;
    flight::write_atomic(
        &out.join("bench_live.json"),
        serde_json::to_string_pretty(&serde_json::json!({"scenario": "spiral", "estimator": "gf",
            "rounds": rounds, "live_rate_hz": 100.0, "rows": rows}))
        .context("bench_live.json")?,
    )?;
    Ok(())
}

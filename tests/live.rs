//! `--live` as a user runs it: the shipped Foxglove layout against a real flight's channels, and
//! tuning shown live (in process and over zenoh), seen by an independent client (the Python
//! `websockets` package, `support/live_client.py`). A flight's live view itself is tested through
//! the library (`flight/tests/live.rs`).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use support::{free_port, ok, pida, python, root, seen, short, tempdir, wait};

/// The viewer of `support`, with this repository's venv and client.
fn viewer(port: u16, seconds: u32, slow: bool) -> Child {
    support::viewer(&support::python(), &root(), port, seconds, slow)
}

#[test]
fn the_shipped_foxglove_layout_plots_fields_the_channels_have() {
    let text = std::fs::read_to_string(root().join("examples/foxglove/pida.json")).unwrap();
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut paths = Vec::new();
    fn walk(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(o) => {
                for (k, x) in o {
                    match (k.as_str(), x) {
                        ("value", serde_json::Value::String(s)) if s.starts_with('/') => out.push(s.clone()),
                        _ => walk(x, out),
                    }
                }
            }
            serde_json::Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
            _ => {}
        }
    }
    walk(&layout["configById"], &mut paths);
    assert!(paths.len() >= 10, "{paths:?}");
    // One message of every channel, from a real flight's MCAP (read by the Python reader).
    let dir = tempdir("layout");
    let sc = short("spiral", 0.5, &dir);
    let mcap = dir.join("f.mcap");
    ok(pida()
        .arg("fly")
        .arg(&sc)
        .args(["--transport", "in-process", "--mcap"])
        .arg(&mcap)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap());
    let script = "import json,sys\nfrom mcap.reader import make_reader\nseen={}\nfor s,c,m in make_reader(open(sys.argv[1],'rb')).iter_messages():\n    seen.setdefault(c.topic, json.loads(m.data))\nprint(json.dumps(seen))";
    let first: serde_json::Value = serde_json::from_str(
        ok(Command::new(python())
            .args(["-c", script])
            .arg(&mcap)
            .output()
            .unwrap())
        .trim(),
    )
    .unwrap();
    for p in &paths {
        // `/topic.field.sub[2]`: the topic is a channel, and the path leads to a number.
        let (topic, rest) = p.split_once('.').unwrap_or_else(|| panic!("{p}: no field"));
        let mut v = first
            .get(topic)
            .unwrap_or_else(|| panic!("{p}: no channel {topic}"));
        for part in rest.split('.') {
            let (name, index) = match part.split_once('[') {
                Some((n, i)) => (n, Some(i.trim_end_matches(']').parse::<usize>().unwrap())),
                None => (part, None),
            };
            v = v.get(name).unwrap_or_else(|| panic!("{p}: no field {name}"));
            if let Some(i) = index {
                v = v.get(i).unwrap_or_else(|| panic!("{p}: no element {i}"));
            }
        }
        assert!(v.is_number() || v.is_boolean(), "{p}: {v}");
    }
}

#[test]
fn tuning_shows_its_progress_and_episodes_and_tunes_the_same_gains() {
    let dir = tempdir("live-tune");
    let sc = short("step", 4.0, &dir);
    let tune = |out: &str, live: Option<u16>| {
        let mut c = pida();
        c.arg("tune")
            .arg(&sc)
            .args(["--iters", "6", "--out"])
            .arg(dir.join(out));
        if let Some(port) = live {
            c.arg(format!("--live=127.0.0.1:{port}")).arg("--live-wait");
        }
        c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
    };
    let port = free_port();
    let watched = tune("watched", Some(port));
    let v = viewer(port, 60, false);
    let (good, text) = wait(watched, Duration::from_secs(300), "tune --live");
    assert!(good, "{text}");
    let seen = seen(v);
    let (good, text) = wait(tune("plain", None), Duration::from_secs(300), "tune");
    assert!(good, "{text}");
    // Watching changes no bit of the search: the same tuned gains.
    let gains = |out: &str| {
        std::fs::read_to_string(dir.join(out).join("tuned.toml"))
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#'))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(gains("watched"), gains("plain"));
    assert_eq!(seen["channels"]["/tuning"]["schema"], "pida.Tuning", "{seen}");
    let iterations: Vec<u64> = seen["iterations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i.as_u64().unwrap())
        .collect();
    assert_eq!(iterations.last(), Some(&6), "{seen}");
    let bests: Vec<f64> = seen["bests"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b.as_f64().unwrap())
        .collect();
    assert!(
        bests.windows(2).all(|w| w[1] <= w[0]),
        "the best objective rose: {bests:?}"
    );
    // Episodes were shown as they flew.
    assert!(seen["counts"]["/truth"].as_u64().unwrap_or(0) >= 1, "{seen}");
}

/// Tuning over zenoh: the episodes the bridge flies reach the view from the telemetry, the progress
/// from SDSA.
#[test]
fn tuning_over_zenoh_shows_the_bridges_episodes() {
    let dir = tempdir("live-tune-zenoh");
    let sc = short("step", 3.0, &dir);
    let port = free_port();
    let tune = pida()
        .arg("tune")
        .arg(&sc)
        .args(["--transport", "zenoh", "--iters", "2", "--out"])
        .arg(dir.join("out"))
        .arg(format!("--live=127.0.0.1:{port}"))
        .arg("--live-wait")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let v = viewer(port, 120, false);
    let (good, text) = wait(tune, Duration::from_secs(300), "tune --transport zenoh --live");
    assert!(good, "{text}");
    let seen = seen(v);
    let iterations = seen["iterations"].as_array().unwrap();
    assert_eq!(iterations.last().and_then(|i| i.as_u64()), Some(2), "{seen}");
    assert!(seen["counts"]["/truth"].as_u64().unwrap_or(0) >= 1, "{seen}");
    // Telemetry carries the measurement too.
    assert!(
        seen["counts"]["/measurement"].as_u64().unwrap_or(0) >= 1,
        "{seen}"
    );
}

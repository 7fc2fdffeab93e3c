//! The live view through the library (`flight::live::Live`, a sink of the flight): the run served
//! over the Foxglove WebSocket protocol, seen by an independent client (the Python `websockets`
//! package, `tests/support/live_client.py`): the advertised channels and schemas, messages in order
//! up to the flight's last step, and a lockstep CSV that is byte-identical with a viewer connected
//! (a fast one, and one too slow to keep up) and without.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::process::Child;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use bridge::protocol::Encoding;
use flight::LockstepArgs;
use flight::live::Live;
use flight::results::{ResultsFolder, Who};
use sim::EstimatorKind;
use support::{Scratch, python, root, seen, short};

/// The viewer of `support`, with this repository's venv and client.
fn viewer(port: u16, seconds: u32, slow: bool) -> Child {
    support::viewer(&python(), &root(), port, seconds, slow)
}

const TOPICS: [(&str, &str); 7] = [
    ("/pose", "foxglove.PoseInFrame"),
    ("/truth", "pida.State"),
    ("/estimate", "pida.Estimate"),
    ("/setpoint", "pida.Setpoint"),
    ("/measurement", "pida.Measurement"),
    ("/thrust", "pida.Thrust"),
    ("/disturbance", "pida.Disturbance"),
];

#[test]
fn a_viewer_sees_the_flight_in_order_and_the_lockstep_csv_does_not_change() {
    let dir = Scratch::new("live");
    let sc = short("spiral", 3.0, &dir.0);
    let gains = flight::load_controller(None, None).unwrap();
    let fly = |out: &str, live: Option<&Live>, pace: f64| {
        let mut lockstep = LockstepArgs {
            encoding: Encoding::Binary,
            ..Default::default()
        };
        lockstep.output.pace = pace;
        ResultsFolder::create(&dir.join(out), &lockstep, live)
            .unwrap()
            .fly(
                std::slice::from_ref(&sc),
                Who::new(&gains.0, &gains.1),
                None,
                EstimatorKind::Gf,
                &[],
            )
            .unwrap();
    };
    fly("plain", None, 0.0);
    let plain = std::fs::read(dir.join("plain").join("spiral_gf.csv")).unwrap();

    for (out, slow) in [("viewed", false), ("slow", true)] {
        // Port 0: the system picks a free one, which the view then reports.
        let live = Live::start("127.0.0.1:0", 200.0, false).unwrap();
        // The slow viewer would read its backlog long after the run: it stops after 15 s.
        let v = viewer(live.port(), if slow { 15 } else { 60 }, slow);
        live.wait_for_viewer(Duration::from_secs(60), &AtomicBool::new(false))
            .unwrap();
        // At twice real time: about 1.5 s to watch.
        fly(out, Some(&live), 2.0);
        let (offered, published) = live.counts();
        assert!(
            published >= 1 && published <= offered,
            "{published} of {offered} frames"
        );
        drop(live);
        let seen = seen(v);
        let csv = std::fs::read(dir.join(out).join("spiral_gf.csv")).unwrap();
        assert!(
            csv == plain,
            "{out}: the CSV with a viewer differs from the one without"
        );
        if slow {
            // Too slow to take everything: it got some frames, in order, and the run did not wait.
            assert!(seen["counts"]["/truth"].as_u64().unwrap() >= 1, "{seen}");
            assert!(
                seen["ordered"].as_object().unwrap().values().all(|o| o == true),
                "{seen}"
            );
            continue;
        }
        let channels = seen["channels"].as_object().unwrap();
        assert_eq!(channels.len(), TOPICS.len(), "{seen}");
        for (topic, schema) in TOPICS {
            assert_eq!(channels[topic]["schema"], schema, "{topic}: {seen}");
            assert_eq!(channels[topic]["encoding"], "json");
            assert_eq!(channels[topic]["schemaEncoding"], "jsonschema");
            // 1.5 s at up to 200 frames a second: well over 50 each (the steps are 3,001).
            let n = seen["counts"][topic].as_u64().unwrap_or(0);
            assert!((50..=3001).contains(&n), "{topic}: {n} messages: {seen}");
            assert_eq!(seen["ordered"][topic], true, "{topic} out of order: {seen}");
        }
        // The last frame shown is the flight's last step.
        assert_eq!(seen["last_truth"].as_f64(), Some(3.0), "{seen}");
    }
}

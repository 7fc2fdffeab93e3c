#![allow(clippy::unwrap_used, missing_docs)]
//! The lockstep against the in-process loop, and its faults: rogue messages, refused joins, two runs
//! on one network, silent and dead peers (episode mode is episodes.rs). Everything on loopback,
//! multicast scouting off.

use std::time::{Duration, Instant};

use bridge::protocol::{ControlMsg, Encoding, Keys, Kind, MeasurementMsg, decode, encode};
use bridge::{BridgeError, CoordinatorOptions, Mapping, Role, Setup, ZenohOptions};
use sim::{ControllerSlot, EstimatorKind};
use zenoh::Wait;

mod support;
use support::*;

#[test]
fn one_session_lockstep_equals_the_in_process_loop_with_the_gf() {
    let sc = scenario("step", 1.5);
    let s = local();
    let (r, got, peers) = lockstep(&s, &s, "eq-gf", &setup(&sc, 3, EstimatorKind::Gf));
    let r = r.unwrap();
    same(&got, &in_process(&sc, 3, EstimatorKind::Gf));
    assert_eq!(r.samples, sc.steps() + 1);
    assert_eq!(r.rejected.total(), 0);
    assert_eq!(peers[0].steps, sc.steps() + 1);
    assert_eq!(peers[1].steps, sc.steps() + 1);
}

#[test]
fn rogue_messages_are_refused_counted_and_change_nothing() {
    let sc = scenario("step", 1.0);
    let s = local();
    let run = "rogue";
    let keys = Keys::new(run);
    // At step 100 a rogue that eavesdrops (it knows the session nonce) injects, on every key, one
    // malformed message, one of version 3, one of another run and one stale step; and a stranger that
    // does not know the nonce sends `end` on r and y.
    let (k2, s2) = (keys.clone(), s.clone());
    let _rogue = s
        .declare_subscriber(&keys.measurement)
        .callback(move |smp| {
            let Ok(m) = decode::<MeasurementMsg>(&smp.payload().to_bytes(), "rogue") else {
                return;
            };
            if m.kind != Kind::Step || m.k != 100 {
                return;
            }
            let n = m.nonce.clone();
            let stale = |key: &str| match key {
                "u" => encode(&ControlMsg {
                    thrust: Some([9.0; 4]),
                    ..ControlMsg::bare("rogue", &n, Kind::Step, 50, 0.05)
                })
                .unwrap(),
                "xhat" => format!(r#"{{"v":2,"run":"rogue","nonce":"{n}","kind":"step","k":50,"t":0.05,"estimate":[{}]}}"#, ["0.0"; 12].join(",")).into_bytes(),
                "r" => format!(r#"{{"v":2,"run":"rogue","nonce":"{n}","kind":"step","k":50,"t":0.05,"setpoint":{{"attitude":[0,0,0],"altitude":1,"position":null,"acceleration":null}}}}"#).into_bytes(),
                _ => format!(r#"{{"v":2,"run":"rogue","nonce":"{n}","kind":"step","k":50,"t":0.05,"measurement":{{"attitude":null,"rates":null,"altitude":null,"position":null}},"applied_thrust":[0,0,0,0]}}"#).into_bytes(),
            };
            for (key, name) in [(&k2.control, "u"), (&k2.estimate, "xhat"), (&k2.reference, "r"), (&k2.measurement, "y")] {
                let good = String::from_utf8(stale(name)).unwrap();
                let bad: Vec<Vec<u8>> = vec![
                    b"{\"v\":2,\"run\":\"rogue\",\"kind\":\"st".to_vec(),
                    good.replace("\"v\":2", "\"v\":3").into_bytes(),
                    good.replace("\"run\":\"rogue\"", "\"run\":\"other\"").into_bytes(),
                    good.into_bytes(),
                ];
                for b in bad {
                    s2.put(key.clone(), b).wait().unwrap();
                }
            }
            // The stranger: right version and run id, no nonce.
            for key in [&k2.reference, &k2.measurement] {
                s2.put(key.clone(), br#"{"v":2,"run":"rogue","kind":"end","k":100,"t":0.1}"#.to_vec())
                    .wait()
                    .unwrap();
            }
        })
        .wait()
        .unwrap();
    let (r, got, [est, ctl]) = lockstep(&s, &s, run, &setup(&sc, 1, EstimatorKind::None));
    let r = r.unwrap();
    same(&got, &in_process(&sc, 1, EstimatorKind::None));
    // The coordinator reads u and x̂; the estimator y; the controller r and x̂.
    let two = bridge::Rejected {
        malformed: 2,
        version: 2,
        foreign_run: 2,
        stale: 2,
    };
    assert_eq!(r.rejected, two, "coordinator");
    // The stranger's `end` counts with the foreign runs, and ended nobody (the run completed).
    assert_eq!(
        ctl.rejected,
        bridge::Rejected {
            foreign_run: 3,
            ..two
        },
        "controller"
    );
    assert_eq!(
        est.rejected,
        bridge::Rejected {
            malformed: 1,
            version: 1,
            foreign_run: 2,
            stale: 1
        },
        "estimator"
    );
}

#[test]
fn the_binary_encoding_gives_the_in_process_loop_bit_for_bit_with_every_optional_field() {
    // gf-params sends x̂ with its parameters, PIDA reports its command record, the sensors of
    // step_dropout drop out in bursts: every optional field of r, y, x̂ and u travels in the binary
    // layout.
    let sc = scenario("step_dropout", 1.0);
    let s = local();
    let st = setup(&sc, 5, EstimatorKind::GfParams);
    let (r, got, peers) = lockstep_in(&s, &s, "eq-binary", &st, Encoding::Binary);
    let r = r.unwrap();
    let want = in_process(&sc, 5, EstimatorKind::GfParams);
    assert!(want.iter().any(|x| x.measurement.attitude.is_none()));
    assert!(want.iter().all(|x| x.parameters.is_some() && x.command.is_some()));
    same(&got, &want);
    assert_eq!(r.rejected.total(), 0);
    assert_eq!(peers[0].steps, sc.steps() + 1);
}

#[test]
fn a_binary_run_refuses_a_peer_that_speaks_json_only_saying_why() {
    let sc = scenario("step", 0.5);
    let s = local();
    let run = "binary-joins";
    let mut copts = CoordinatorOptions::new(run);
    copts.startup_timeout = Duration::from_secs(3);
    copts.encoding = Encoding::Binary;
    let st = setup(&sc, 1, EstimatorKind::None);
    std::thread::scope(|scope| {
        let coord =
            scope.spawn(|| bridge::coordinate(&s, fmu_dir(), &Mapping::default(), &st, &copts, |_| {}));
        let mut o = peers_opts(run);
        o.name = "json-only".into();
        o.encodings.clear();
        let e = bridge::join(&s, Role::Estimator, &o).unwrap_err().to_string();
        assert!(
            e.contains("binary encoding") && e.contains("json-only") && e.contains("--encoding json"),
            "{e}"
        );
        // A peer that offers it is welcomed into the binary run.
        let w = bridge::join(&s, Role::Controller, &peers_opts(run)).unwrap();
        assert_eq!(w.encoding, Encoding::Binary);
        let e = coord.join().unwrap().unwrap_err().to_string();
        assert!(e.contains("no estimator"), "{e}");
    });
}

#[test]
fn a_second_controller_and_a_wrong_version_are_refused_at_the_handshake() {
    let sc = scenario("step", 0.5);
    let s = local();
    let run = "joins";
    let mut copts = CoordinatorOptions::new(run);
    copts.startup_timeout = Duration::from_secs(3);
    let st = setup(&sc, 1, EstimatorKind::None);
    std::thread::scope(|scope| {
        let coord =
            scope.spawn(|| bridge::coordinate(&s, fmu_dir(), &Mapping::default(), &st, &copts, |_| {}));
        let mut o = peers_opts(run);
        o.version = 99;
        let e = bridge::join(&s, Role::Controller, &o).unwrap_err().to_string();
        assert!(e.contains("version 99") && e.contains("version 2"), "{e}");
        // The first controller joins (and then never declares itself ready) ...
        let first = peers_opts(run);
        bridge::join(&s, Role::Controller, &first).unwrap();
        // ... so a second one is refused, by name.
        let mut second = peers_opts(run);
        second.name = "intruder".into();
        let e = bridge::serve_controller(&s, &second, make_ctl)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("already has a controller") && e.contains("intruder"),
            "{e}"
        );
        let e = coord.join().unwrap().unwrap_err().to_string();
        assert!(e.contains("no estimator") && e.contains("ready"), "{e}");
    });
}

#[test]
fn two_runs_on_one_network_do_not_interfere() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let a = ZenohOptions {
        listen: vec![format!("tcp/127.0.0.1:{port}")],
        ..Default::default()
    }
    .open()
    .unwrap();
    let b = ZenohOptions {
        connect: vec![format!("tcp/127.0.0.1:{port}")],
        ..Default::default()
    }
    .open()
    .unwrap();
    let sc = scenario("spiral", 1.0);
    let (sa, sb) = (
        setup(&sc, 1, EstimatorKind::None),
        setup(&sc, 2, EstimatorKind::None),
    );
    // Each run's coordinator on one session and its peers on the other: both cross the link.
    let (ra, rb) = std::thread::scope(|scope| {
        let ra = scope.spawn(|| lockstep(&a, &b, "run-a", &sa));
        let rb = scope.spawn(|| lockstep(&b, &a, "run-b", &sb));
        (ra.join().unwrap(), rb.join().unwrap())
    });
    for ((r, got, _), seed) in [(ra, 1), (rb, 2)] {
        assert_eq!(r.unwrap().rejected.total(), 0);
        same(&got, &in_process(&sc, seed, EstimatorKind::None));
    }
}

/// A hand-written controller that answers steps up to `last`, then goes silent (`drop_token` false)
/// or vanishes (`drop_token` true).
fn faulty_controller(s: &zenoh::Session, run: &str, last: u64, drop_token: bool) {
    let keys = Keys::new(run);
    let welcome = bridge::join(s, Role::Controller, &peers_opts(run)).unwrap();
    let trim = plant::hover_trim(&welcome.setup.params);
    let publisher = s.declare_publisher(keys.control.clone()).wait().unwrap();
    let token = s
        .liveliness()
        .declare_token(keys.alive(Role::Controller))
        .wait()
        .unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let run2 = run.to_owned();
    let _sub = s
        .declare_subscriber(&keys.estimate)
        .callback(move |smp| {
            let m: bridge::protocol::EstimateMsg = decode(&smp.payload().to_bytes(), &run2).unwrap();
            let _ = tx.send((m.kind, m.k));
        })
        .wait()
        .unwrap();
    let _r = s
        .declare_subscriber(&keys.reference)
        .callback(|_| {})
        .wait()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while let Ok((kind, k)) = rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
        if kind == Kind::Step && k > last {
            break;
        }
        let msg = ControlMsg {
            thrust: (kind == Kind::Step).then_some(trim),
            ..ControlMsg::bare(run, &welcome.nonce, kind, k, k as f64 * 1e-3)
        };
        publisher.put(encode(&msg).unwrap()).wait().unwrap();
    }
    if drop_token {
        drop(token);
        std::thread::sleep(Duration::from_secs(2));
    } else {
        std::thread::sleep(Duration::from_secs(2));
        drop(token);
    }
}

#[test]
fn a_silent_or_dead_peer_aborts_the_run_within_the_timeout_naming_it() {
    let sc = scenario("hover", 5.0);
    for (run, dead) in [("silent", false), ("dead", true)] {
        let s = local();
        let st = setup(&sc, 1, EstimatorKind::None);
        let mut copts = CoordinatorOptions::new(run);
        copts.timeout = Duration::from_millis(500);
        // No replacement is waited for (tests/handover.rs in the CLI covers that).
        copts.grace = Duration::ZERO;
        let mut n = 0u64;
        let started = Instant::now();
        let o = peers_opts(run);
        let (o, sr) = (&o, &s);
        let err = std::thread::scope(|scope| {
            let e = scope.spawn(move || bridge::serve_estimator(sr, o, make_est));
            scope.spawn(move || faulty_controller(sr, run, 20, dead));
            let r = bridge::coordinate(sr, fmu_dir(), &Mapping::default(), &st, &copts, |_| n += 1);
            // The estimator learns that the coordinator left and stops too.
            let e = e.join().unwrap();
            assert!(e.is_err(), "{:?}", e.as_ref().map(|r| r.steps));
            r.unwrap_err()
        });
        match &err {
            BridgeError::Aborted { role, k, .. } => {
                assert_eq!(*role, Role::Controller);
                assert_eq!(*k, 21);
            }
            other => panic!("{other}"),
        }
        let text = err.to_string();
        assert!(
            text.contains("controller") && text.contains("step 21") && text.contains("t = 0.021"),
            "{text}"
        );
        if dead {
            assert!(text.contains("liveliness"), "{text}");
        } else {
            assert!(text.contains("no u within"), "{text}");
        }
        // Everything decided before the fault was handed over.
        assert_eq!(n, 21);
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "{run}: {:?}",
            started.elapsed()
        );
    }
}

/// Our controller, except that from step `from` on its thrust is NaN.
struct NanFrom {
    inner: ControllerSlot,
    from: u64,
}

impl sim::ControllerComponent for NanFrom {
    fn control(&mut self, k: u64, t: f64, sp: &controller::Setpoint, x: &plant::State) -> sim::Decision {
        let mut d = self.inner.control(k, t, sp, x);
        if k >= self.from {
            d.thrust[2] = f64::NAN;
        }
        d
    }
}

#[test]
fn a_controller_that_emits_nan_ends_the_run_at_once_saying_so() {
    let sc = scenario("hover", 5.0);
    let s = local();
    let run = "nan";
    let st = setup(&sc, 1, EstimatorKind::None);
    let copts = CoordinatorOptions::new(run);
    let o = peers_opts(run);
    let (o, sr) = (&o, &s);
    let started = Instant::now();
    let (err, ctl) = std::thread::scope(|scope| {
        let e = scope.spawn(move || bridge::serve_estimator(sr, o, make_est));
        let c = scope.spawn(move || {
            bridge::serve_controller(sr, o, |s: &Setup| {
                Ok(NanFrom {
                    inner: make_ctl(s)?,
                    from: 30,
                })
            })
        });
        let r = bridge::coordinate(sr, fmu_dir(), &Mapping::default(), &st, &copts, |_| {});
        let _ = e.join().unwrap();
        (r.unwrap_err(), c.join().unwrap())
    });
    // The coordinator names the value, the step and the role, and does not wait for its 5 s
    // time-out; the controller peer refused to send the NaN (as a null) and failed saying why.
    let text = err.to_string();
    assert!(
        matches!(
            err,
            BridgeError::Aborted {
                role: Role::Controller,
                k: 30,
                ..
            }
        ),
        "{text}"
    );
    assert!(
        text.contains("non-finite value in u_30 (thrust 2 = NaN)"),
        "{text}"
    );
    assert!(
        started.elapsed() < Duration::from_secs(4),
        "{:?}",
        started.elapsed()
    );
    let ctl = ctl.unwrap_err().to_string();
    assert!(ctl.contains("non-finite value in u_30"), "{ctl}");
}

//! The zenoh lockstep across processes: the coordinator and the peers as separate processes on
//! tcp/127.0.0.1, a run failing before step 0 or a peer killed mid-run, the Python peers of
//! examples/python, and tracing. The tuner as a lockstep peer is in `lockstep_tuning.rs`, the
//! secured runs in `security.rs`.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use support::{
    bridge_and_peers, fly_in_process, free_port, ok, pida, python, root, short, spawn, tempdir, wait,
    wait_three,
};

#[test]
fn a_controller_peer_started_with_its_own_controller_flies_it_in_the_run() {
    let dir = tempdir("own-controller");
    let sc = short("spiral", 3.0, &dir);
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    bridge_and_peers(
        &sc,
        "own",
        &ep,
        &["--listen", &ep],
        &["--controller", "se3"],
        &dir.join("zenoh"),
    );
    let b = fly_in_process(
        &sc,
        &["--controller", "se3"],
        &dir.join("direct"),
        "spiral_se3.csv",
    );
    let a = std::fs::read(dir.join("zenoh").join("spiral.csv")).unwrap();
    assert!(
        a == b,
        "the peer's own SE(3) run differs from the in-process SE(3) run"
    );
}

#[test]
fn bridge_and_peers_in_three_processes_over_tcp_equal_the_in_process_run() {
    let dir = tempdir("three");
    let sc = short("spiral", 3.0, &dir);
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    // The bridge takes zenoh's own configuration file (JSON5) as it is.
    let conf = dir.join("bridge.json5");
    std::fs::write(
        &conf,
        format!(
            "{{ mode: \"peer\", listen: {{ endpoints: [\"{ep}\"] }}, scouting: {{ multicast: {{ enabled: false }} }} }}"
        ),
    )
    .unwrap();
    let conf_s = conf.to_str().unwrap();
    let (_, e, c) = bridge_and_peers(
        &sc,
        "three",
        &ep,
        &["--estimator", "gf", "--zenoh-config", conf_s],
        &[],
        &dir.join("zenoh"),
    );
    assert!(e.contains("3001 steps") && c.contains("3001 steps"), "{e}\n{c}");
    let b = fly_in_process(&sc, &["--estimator", "gf"], &dir.join("direct"), "spiral_gf.csv");
    let a = std::fs::read(dir.join("zenoh").join("spiral_gf.csv")).unwrap();
    assert!(a == b, "the three-process GF run differs from the in-process one");
}

/// zenoh's low-latency transport and unix sockets change how the bytes travel, never which bytes:
/// three processes over tcp in low-latency mode, and over a unix socket in either mode (one of them
/// with the Python estimator), each give the in-process CSV byte for byte. The unix runs listen
/// where a killed run left its socket file (zenoh's listener would fail on it; the bridge clears a
/// socket no process listens on), and a path that holds a plain file is refused, the file kept.
#[test]
fn low_latency_and_unix_socket_runs_equal_the_in_process_run() {
    let dir = tempdir("ll-unix");
    let sc = short("spiral", 3.0, &dir);
    let direct = fly_in_process(&sc, &[], &dir.join("direct"), "spiral.csv");
    let stale = dir.join("stale.sock");
    drop(std::os::unix::net::UnixListener::bind(&stale).unwrap());
    assert!(stale.exists());
    let stale_ep = format!("unixsock-stream/{}", stale.display());
    let fresh_ep = format!("unixsock-stream/{}", dir.join("fresh.sock").display());
    let tcp_ep = format!("tcp/127.0.0.1:{}", free_port());
    for (i, (ep, ll, python_estimator)) in [
        (tcp_ep.as_str(), true, false),
        (stale_ep.as_str(), false, false),
        (fresh_ep.as_str(), true, true),
    ]
    .into_iter()
    .enumerate()
    {
        let run = format!("llu{i}");
        let mode: &[&str] = if ll { &["--zenoh-low-latency"] } else { &[] };
        let out = dir.join(&run);
        let bridge = spawn(
            pida()
                .arg("bridge")
                .arg(&sc)
                .args(["--run-id", &run, "--listen", ep])
                .args(mode)
                .arg("--out")
                .arg(&out),
        );
        let est = if python_estimator {
            spawn(
                Command::new(python())
                    .arg(root().join("examples/python/estimator.py"))
                    .args(["--run-id", &run, "--connect", ep])
                    .args(mode),
            )
        } else {
            spawn(
                pida()
                    .args(["peer", "estimator", "--run-id", &run, "--connect", ep])
                    .args(mode),
            )
        };
        let ctl = spawn(
            pida()
                .args(["peer", "controller", "--run-id", &run, "--connect", ep])
                .args(mode),
        );
        wait_three(bridge, est, ctl, ep);
        let csv = std::fs::read(out.join("spiral.csv")).unwrap();
        assert!(
            csv == direct,
            "the run over {ep} (low latency {ll}) differs from the in-process one"
        );
    }
    let plain = dir.join("notes.sock");
    std::fs::write(&plain, "not a socket").unwrap();
    let refused = pida()
        .arg("bridge")
        .arg(&sc)
        .args(["--run-id", "plain", "--startup-timeout", "2", "--listen"])
        .arg(format!("unixsock-stream/{}", plain.display()))
        .arg("--out")
        .arg(dir.join("plain"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success(), "{err}");
    assert!(
        err.contains("not a socket") && err.contains("notes.sock"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&plain).unwrap(), "not a socket");
}

/// zenoh connects a low-latency session and a default one over a plain transport without a word,
/// so a run would fly slower than both ends asked for: the coordinator refuses a peer whose mode
/// differs from the run's, naming both modes, in either direction.
#[test]
fn a_peer_in_the_other_transport_mode_is_refused_naming_both_modes() {
    let dir = tempdir("ll-mismatch");
    let sc = short("step", 0.5, &dir);
    for (bridge_ll, peer_ll) in [(true, false), (false, true)] {
        let ep = format!("tcp/127.0.0.1:{}", free_port());
        let run = format!("mix{}", u8::from(bridge_ll));
        let flag = |on: bool| -> &'static [&'static str] { if on { &["--zenoh-low-latency"] } else { &[] } };
        let bridge = spawn(
            pida()
                .arg("bridge")
                .arg(&sc)
                .args(["--run-id", &run, "--startup-timeout", "8", "--listen", &ep])
                .args(flag(bridge_ll))
                .arg("--out")
                .arg(dir.join(&run)),
        );
        let est = spawn(
            pida()
                .args([
                    "peer",
                    "estimator",
                    "--run-id",
                    &run,
                    "--startup-timeout",
                    "8",
                    "--connect",
                    &ep,
                ])
                .args(flag(peer_ll)),
        );
        let (e_ok, e) = wait(est, Duration::from_secs(60), "estimator");
        let (b_ok, b) = wait(bridge, Duration::from_secs(60), "bridge");
        assert!(!e_ok && !b_ok, "estimator: {e}\nbridge: {b}");
        assert!(
            e.contains("low-latency (QoS off)")
                && e.contains("default (QoS on)")
                && e.contains("--zenoh-low-latency"),
            "{e}"
        );
        assert!(
            b.contains("refused: run") && b.contains("--zenoh-low-latency"),
            "{b}"
        );
        assert!(!dir.join(&run).join("step.csv").exists());
    }
}

/// A run that fails before its first step (a missing zenoh configuration, no peers within the
/// start-up time-out) is an error that writes nothing and touches no earlier result. On the main
/// before this fix both deleted the earlier `step.csv` and wrote a header-only `step.incomplete.csv`.
#[test]
fn a_run_that_fails_before_step_0_touches_no_earlier_result() {
    let dir = tempdir("before-step-0");
    let sc = short("step", 0.5, &dir);
    let out = dir.join("out");
    ok(pida()
        .arg("fly")
        .arg(&sc)
        .args(["--transport", "in-process", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    let snapshot = |d: &Path| -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| {
                let e = e.unwrap();
                (
                    e.file_name().to_string_lossy().into_owned(),
                    std::fs::read(e.path()).unwrap(),
                )
            })
            .collect();
        v.sort();
        v
    };
    let before = snapshot(&out);
    assert!(
        before.iter().any(|(n, _)| n == "step.csv"),
        "{:?}",
        before.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    let missing = pida()
        .arg("fly")
        .arg(&sc)
        .arg("--zenoh-config")
        .arg(dir.join("missing.json5"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!missing.status.success());
    let lonely = pida()
        .arg("bridge")
        .arg(&sc)
        .args(["--run-id", "nobody", "--startup-timeout", "1", "--listen"])
        .arg(format!("tcp/127.0.0.1:{}", free_port()))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!lonely.status.success());
    let err = String::from_utf8_lossy(&lonely.stderr);
    assert!(err.contains("within"), "{err}");
    assert!(
        before == snapshot(&out),
        "an earlier result was touched by a run that never started"
    );
}

#[test]
fn a_peer_killed_mid_run_aborts_within_the_timeout_and_the_partial_csv_is_kept_and_marked() {
    let dir = tempdir("kill");
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let out = dir.join("out");
    // An earlier complete result of the same name stays whole beside the aborted run's partial one
    // (the rule: a failure never destroys a good result; the aborted run's files say incomplete).
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("spiral.csv"), "old").unwrap();
    let bridge = spawn(
        pida()
            .args([
                "bridge",
                "spiral",
                "--run-id",
                "kill",
                "--timeout",
                "2",
                // Abort at once, as before replacements existed (tests/handover.rs waits for one).
                "--grace",
                "0",
                "--listen",
                &ep,
                "--out",
            ])
            .arg(&out),
    );
    let est = spawn(pida().args(["peer", "estimator", "--run-id", "kill", "--connect", &ep]));
    let mut ctl = spawn(pida().args(["peer", "controller", "--run-id", "kill", "--connect", &ep]));
    // Kill the controller once stepping began: the run's telemetry shows step 1,000.
    support::wait_step("kill", &ep, 1000, Duration::from_secs(60));
    ctl.kill().unwrap();
    let killed = Instant::now();
    let (b_ok, b) = wait(bridge, Duration::from_secs(30), "bridge");
    let took = killed.elapsed();
    assert!(!b_ok, "{b}");
    assert!(
        took < Duration::from_secs(10),
        "the bridge took {took:?} to notice"
    );
    assert!(b.contains("controller") && b.contains("aborted at step"), "{b}");
    let (e_ok, e) = wait(est, Duration::from_secs(30), "estimator");
    assert!(!e_ok && e.contains("coordinator"), "{e}");
    let _ = ctl.wait();
    assert_eq!(
        std::fs::read_to_string(out.join("spiral.csv")).unwrap(),
        "old",
        "the earlier result was touched"
    );
    assert!(b.contains("is untouched"), "{b}");
    let why = std::fs::read_to_string(out.join("spiral.incomplete.txt")).unwrap();
    assert!(
        why.starts_with("incomplete") && why.contains("controller"),
        "{why}"
    );
    let rows = csv::Reader::from_path(out.join("spiral.incomplete.csv"))
        .unwrap()
        .records()
        .count();
    assert!(rows > 100 && rows < 60_001, "{rows} rows");
    assert!(why.contains(&format!("{rows} of 60001")), "{why}");
}

/// The Python estimator stands in for ours while a rogue (tests/support/rogue.py) injects five bad
/// messages on its input: it refuses and counts them exactly as the Rust peers do (the same four
/// reasons; a stranger's `end` without the session nonce ends nothing), and the run stays
/// byte-identical to the in-process one.
#[test]
fn the_python_estimator_stands_in_refuses_a_rogue_and_the_run_stays_byte_identical() {
    let dir = tempdir("py-est");
    let sc = short("spiral", 10.0, &dir);
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let bridge = spawn(
        pida()
            .args(["bridge"])
            .arg(&sc)
            .args(["--run-id", "pyest", "--listen", &ep, "--out"])
            .arg(dir.join("zenoh")),
    );
    let rogue = spawn(
        Command::new(python())
            .arg(root().join("tests/support/rogue.py"))
            .args(["pyest", &ep]),
    );
    let est = spawn(
        Command::new(python())
            .arg(root().join("examples/python/estimator.py"))
            .args(["--run-id", "pyest", "--connect", &ep]),
    );
    let ctl = spawn(pida().args(["peer", "controller", "--run-id", "pyest", "--connect", &ep]));
    let limit = Duration::from_secs(180);
    let (b_ok, b) = wait(bridge, limit, "bridge");
    let (e_ok, e) = wait(est, limit, "python estimator");
    let (c_ok, c) = wait(ctl, limit, "controller");
    let (r_ok, r) = wait(rogue, limit, "rogue");
    assert!(
        b_ok && e_ok && c_ok && r_ok,
        "bridge: {b}\nestimator: {e}\ncontroller: {c}\nrogue: {r}"
    );
    assert!(r.contains("rogue: fired at k="), "{r}");
    assert!(e.contains("10001 steps"), "{e}");
    let counts: serde_json::Value = serde_json::from_str(
        e.lines()
            .find_map(|l| l.strip_prefix("refused: "))
            .unwrap_or_else(|| panic!("no refusal counts in: {e}")),
    )
    .unwrap();
    assert_eq!(
        counts,
        serde_json::json!({"malformed": 1, "version": 1, "foreign_run": 2, "stale": 1}),
        "{e}"
    );
    let b = fly_in_process(&sc, &[], &dir.join("direct"), "spiral.csv");
    let a = std::fs::read(dir.join("zenoh").join("spiral.csv")).unwrap();
    assert!(a == b, "the Python pass-through differs from the Rust one");
}

#[test]
fn the_python_controller_flies_the_spiral_with_bounded_position_error() {
    let dir = tempdir("py-ctl");
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let out = dir.join("zenoh");
    let bridge = spawn(
        pida()
            .args(["bridge", "spiral", "--run-id", "pyctl", "--listen", &ep, "--out"])
            .arg(&out),
    );
    let ctl = spawn(
        Command::new(python())
            .arg(root().join("examples/python/controller.py"))
            .args(["--run-id", "pyctl", "--connect", &ep]),
    );
    let est = spawn(pida().args(["peer", "estimator", "--run-id", "pyctl", "--connect", &ep]));
    let limit = Duration::from_secs(300);
    let (b_ok, b) = wait(bridge, limit, "bridge");
    let (c_ok, c) = wait(ctl, limit, "python controller");
    let (e_ok, e) = wait(est, limit, "estimator");
    assert!(
        b_ok && e_ok && c_ok,
        "bridge: {b}\nestimator: {e}\ncontroller: {c}"
    );
    assert!(c.contains("60001 steps"), "{c}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("spiral_metrics.json")).unwrap()).unwrap();
    let rmse = m["position_rmse"].as_f64().unwrap();
    let max = m["position_max_error"].as_f64().unwrap();
    // The spiral's radius grows to about 8 m; a controller that lost it would be metres off.
    assert!(rmse < 0.5 && max < 2.0, "position RMSE {rmse} m, max {max} m");
}

/// `PIDA_TRACE` (what `pida bench lockstep --trace` sets): each of the three processes writes its
/// marks of every step, the seven marks of a step follow the chain on the one clock they share
/// (y sent → y received → x̂ sent → x̂ received → u sent → u received → u taken → the next y sent),
/// and tracing changes no byte of the run.
#[test]
fn a_traced_run_marks_every_step_along_the_chain_and_changes_nothing() {
    let dir = tempdir("trace");
    let sc = short("spiral", 1.0, &dir);
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let trace = dir.join("trace");
    let run = "traced";
    let bridge = spawn(
        pida()
            .env("PIDA_TRACE", &trace)
            .arg("bridge")
            .arg(&sc)
            .args(["--run-id", run, "--listen", &ep, "--encoding", "binary", "--out"])
            .arg(dir.join("zenoh")),
    );
    let peer = |role: &str| {
        spawn(
            pida()
                .env("PIDA_TRACE", &trace)
                .args(["peer", role, "--run-id", run, "--connect", &ep]),
        )
    };
    let (e, c) = (peer("estimator"), peer("controller"));
    wait_three(bridge, e, c, run);
    let steps = 1001u64;
    let mut marks = vec![[None::<u64>; 7]; steps as usize];
    for (name, own) in [
        ("coordinator", [0u8, 5, 6].as_slice()),
        ("estimator", &[1, 2]),
        ("controller", &[3, 4]),
    ] {
        let text = std::fs::read_to_string(trace.join(format!("{name}.csv"))).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("k,mark,ns"), "{name}");
        for line in lines {
            let v: Vec<u64> = line.split(',').map(|f| f.parse().unwrap()).collect();
            let (k, m) = (v[0], v[1] as u8);
            assert!(own.contains(&m), "{name} wrote mark {m}");
            assert!(k < steps, "{name}: step {k}");
            assert!(
                marks[k as usize][m as usize].replace(v[2]).is_none(),
                "{name}: mark {m} of step {k} twice"
            );
        }
    }
    let mut in_order = 0;
    for k in 0..steps as usize {
        let m: Vec<u64> = marks[k]
            .iter()
            .map(|v| v.unwrap_or_else(|| panic!("step {k}: {:?}", marks[k])))
            .collect();
        let next = marks.get(k + 1).and_then(|n| n[0]).unwrap_or(u64::MAX);
        if m.windows(2).all(|w| w[0] <= w[1]) && m[6] <= next {
            in_order += 1;
        }
    }
    // The realtime clock may be stepped by a time daemon mid-run: allow a handful of steps.
    assert!(
        in_order >= steps - 5,
        "{in_order} of {steps} steps in the chain's order"
    );
    let b = fly_in_process(&sc, &[], &dir.join("direct"), "spiral.csv");
    let a = std::fs::read(dir.join("zenoh").join("spiral.csv")).unwrap();
    assert!(a == b, "the traced run differs from the in-process one");
}

//! Hot swap, unplanned: a peer killed (SIGKILL) mid-run is replaced by a new `pida peer` process,
//! the coordinator hands it the dead peer's last checkpoint and the inputs since, and the run goes
//! on. With the state handed over, the final CSV must equal the uninterrupted in-process run's byte
//! for byte: any step answered from a wrong state (a checkpoint restored wrongly, an input missed or
//! replayed twice, a step answered twice) changes the flight after it. Kills land mid-run:
//! once the run's telemetry shows step 4,000 of the 30 s spiral (`support/wait_step.py`);
//! each test checks from the bridge's report that a handover did happen mid-run.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use support::{free_port, ok, pida, python, root, short, spawn, tempdir, wait};

const LIMIT: Duration = Duration::from_secs(180);

struct Run {
    dir: support::TempDir,
    ep: String,
    id: String,
    sc: PathBuf,
}

impl Run {
    fn new(tag: &str) -> Self {
        let dir = tempdir(tag);
        let sc = short("spiral", 30.0, &dir);
        Self {
            ep: format!("tcp/127.0.0.1:{}", free_port()),
            id: format!("hs-{tag}"),
            dir,
            sc,
        }
    }

    fn bridge(&self, extra: &[&str]) -> Child {
        spawn(
            pida()
                .arg("bridge")
                .arg(&self.sc)
                .args(["--estimator", "gf", "--run-id", &self.id, "--listen", &self.ep])
                .args(extra)
                .arg("--out")
                .arg(self.dir.join("zenoh")),
        )
    }

    fn peer(&self, role: &str, extra: &[&str]) -> Child {
        spawn(
            pida()
                .args(["peer", role, "--run-id", &self.id, "--connect", &self.ep])
                .args(extra),
        )
    }

    /// The uninterrupted run, in process.
    fn direct(&self) -> Vec<u8> {
        ok(pida()
            .arg("fly")
            .arg(&self.sc)
            .args(["--estimator", "gf", "--transport", "in-process", "--out"])
            .arg(self.dir.join("direct"))
            .output()
            .unwrap());
        std::fs::read(self.dir.join("direct").join("spiral_gf.csv")).unwrap()
    }

    fn zenoh_csv(&self) -> Vec<u8> {
        std::fs::read(self.dir.join("zenoh").join("spiral_gf.csv")).unwrap()
    }

    /// Returns once the run's telemetry shows step `k` (so a kill lands mid-run on any machine).
    fn wait_step(&self, k: u64) {
        support::wait_step(&self.id, &self.ep, k, LIMIT);
    }

    fn handovers(&self) -> Vec<serde_json::Value> {
        let j: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(self.dir.join("zenoh").join("spiral_gf_lockstep.json")).unwrap(),
        )
        .unwrap();
        j["handovers"].as_array().cloned().unwrap_or_default()
    }
}

fn kill9(c: &mut Child) {
    // SIGKILL: no goodbye, the liveliness token goes when zenoh notices the dead link.
    c.kill().unwrap();
    let _ = c.wait();
}

/// Kills `who` 3 s after the start, starts the replacements at once, and checks the CSV.
fn replaced_bit_for_bit(tag: &str, who: &[&str]) {
    let r = Run::new(tag);
    let bridge = r.bridge(&[]);
    let mut first: Vec<(&str, Child)> = ["estimator", "controller"]
        .into_iter()
        .map(|role| (role, r.peer(role, &[])))
        .collect();
    r.wait_step(4000);
    for (role, c) in first.iter_mut() {
        if who.contains(role) {
            kill9(c);
        }
    }
    let mut peers: Vec<Child> = who.iter().map(|w| r.peer(w, &[])).collect();
    peers.extend(
        first
            .into_iter()
            .filter(|(role, _)| !who.contains(role))
            .map(|(_, c)| c),
    );
    let (b_ok, b) = wait(bridge, LIMIT, "bridge");
    let peers: Vec<(bool, String)> = peers.into_iter().map(|c| wait(c, LIMIT, "peer")).collect();
    assert!(b_ok && peers.iter().all(|p| p.0), "bridge: {b}\npeers: {peers:?}");
    let h = r.handovers();
    assert_eq!(h.len(), who.len(), "{b}");
    for rec in &h {
        let k = rec["k"].as_u64().unwrap();
        // The kill came after the telemetry showed step 4,000: the handover is at or after it.
        assert!(
            (4000..30_000).contains(&k),
            "the handover was not after the kill: {rec}"
        );
        assert_eq!(rec["with_state"], true, "{rec}");
        // The replacement restored the dead peer's last checkpoint, taken before a step that is a
        // multiple of the peer's interval (1,000) and no earlier than the kill's step, and replayed
        // exactly the inputs since (a replacement that replayed none would start at k, which is a
        // multiple of 1,000 for one kill in 1,000).
        let replayed = rec["replayed"].as_u64().unwrap();
        let from = k
            .checked_sub(replayed)
            .unwrap_or_else(|| panic!("replayed more than k: {rec}"));
        assert!(
            from % bridge::peer::DEFAULT_CHECKPOINT_EVERY == 0 && from >= 4000,
            "the replay does not start at a checkpoint after the kill: {rec}"
        );
    }
    let roles: std::collections::BTreeSet<&str> = h.iter().map(|x| x["role"].as_str().unwrap()).collect();
    assert_eq!(roles, who.iter().copied().collect(), "{b}");
    assert!(b.contains("handover at step"), "{b}");
    assert!(
        r.zenoh_csv() == r.direct(),
        "the run with the {who:?} replaced differs from the uninterrupted in-process run\n{b}"
    );
}

#[test]
fn a_killed_controller_replaced_mid_run_gives_the_uninterrupted_csv_byte_for_byte() {
    replaced_bit_for_bit("ctl", &["controller"]);
}

#[test]
fn a_killed_gf_estimator_replaced_mid_run_gives_the_uninterrupted_csv_byte_for_byte() {
    replaced_bit_for_bit("est", &["estimator"]);
}

#[test]
fn both_peers_killed_at_once_and_replaced_give_the_uninterrupted_csv_byte_for_byte() {
    replaced_bit_for_bit("both", &["estimator", "controller"]);
}

/// A replacement that cannot restore the checkpoint (here the SE(3) controller offered the PIDA
/// law's memory) is refused with the reason and the role posted again; of two replacements that
/// then come at once the first wins and the second is refused; the run completes bit for bit.
#[test]
fn a_replacement_that_cannot_restore_is_refused_the_next_one_wins_and_a_second_is_refused() {
    let r = Run::new("refuse");
    let bridge = r.bridge(&["--timeout", "2"]);
    let est = r.peer("estimator", &[]);
    let mut ctl = r.peer("controller", &[]);
    r.wait_step(4000);
    kill9(&mut ctl);
    let (bad_ok, bad) = wait(
        r.peer("controller", &["--controller", "se3"]),
        LIMIT,
        "wrong replacement",
    );
    assert!(!bad_ok, "{bad}");
    assert!(
        bad.contains("handover") && bad.contains("se3") && bad.contains("pida"),
        "{bad}"
    );
    // The coordinator posts the role again once the wrong one has not become ready within --timeout.
    std::thread::sleep(Duration::from_secs(3));
    let a = r.peer("controller", &[]);
    let b2 = r.peer("controller", &[]);
    let (b_ok, b) = wait(bridge, LIMIT, "bridge");
    let (a_ok, a_out) = wait(a, LIMIT, "replacement a");
    let (c_ok, c_out) = wait(b2, LIMIT, "replacement b");
    let (e_ok, e) = wait(est, LIMIT, "estimator");
    assert!(b_ok && e_ok, "bridge: {b}\nestimator: {e}");
    assert!(a_ok != c_ok, "exactly one replacement wins:\n{a_out}\n{c_out}");
    let loser = if a_ok { &c_out } else { &a_out };
    assert!(loser.contains("already has a controller"), "{loser}");
    assert_eq!(r.handovers().len(), 1, "{b}");
    assert!(r.zenoh_csv() == r.direct(), "{b}");
}

/// Without a replacement the run waits the grace period and aborts as before, naming the role;
/// the samples so far are kept and marked.
#[test]
fn without_a_replacement_the_run_aborts_after_the_grace_period_and_keeps_its_partial_csv() {
    let r = Run::new("grace");
    let bridge = r.bridge(&["--grace", "2"]);
    let est = r.peer("estimator", &[]);
    let mut ctl = r.peer("controller", &[]);
    r.wait_step(4000);
    kill9(&mut ctl);
    let killed = Instant::now();
    let (b_ok, b) = wait(bridge, LIMIT, "bridge");
    let took = killed.elapsed();
    let _ = wait(est, LIMIT, "estimator");
    assert!(!b_ok, "{b}");
    assert!(b.contains("no replacement joined within the grace period"), "{b}");
    assert!(
        took >= Duration::from_secs(2) && took < Duration::from_secs(15),
        "{took:?}\n{b}"
    );
    let why = std::fs::read_to_string(r.dir.join("zenoh").join("spiral_gf.incomplete.txt")).unwrap();
    assert!(why.contains("controller"), "{why}");
    assert!(r.dir.join("zenoh").join("spiral_gf.incomplete.csv").is_file());
}

fn python_controller(r: &Run) -> Child {
    spawn(
        Command::new(python())
            .arg(root().join("examples/python/controller.py"))
            .args(["--run-id", &r.id, "--connect", &r.ep]),
    )
}

/// A Python controller (no snapshots) replaced by another Python controller: the run completes,
/// and the handover is marked "without state" in the `_lockstep.json` and the CSV's companion.
#[test]
fn a_python_controller_without_snapshots_is_replaced_and_the_run_is_marked_without_state() {
    let r = Run::new("py");
    let rec = r.dir.join("run.pidarec");
    let bridge = r.bridge(&["--record", rec.to_str().unwrap()]);
    let est = r.peer("estimator", &[]);
    let mut ctl = python_controller(&r);
    r.wait_step(3000);
    kill9(&mut ctl);
    let next = python_controller(&r);
    let (b_ok, b) = wait(bridge, LIMIT, "bridge");
    let (n_ok, n) = wait(next, LIMIT, "python replacement");
    let (e_ok, e) = wait(est, LIMIT, "estimator");
    assert!(
        b_ok && n_ok && e_ok,
        "bridge: {b}\nreplacement: {n}\nestimator: {e}"
    );
    let h = r.handovers();
    assert_eq!(h.len(), 1, "{b}");
    assert_eq!(h[0]["with_state"], false, "{h:?}");
    assert_eq!(h[0]["replayed"], 0, "{h:?}");
    let k = h[0]["k"].as_u64().unwrap();
    let marked = std::fs::read_to_string(r.dir.join("zenoh").join("spiral_gf_handovers.txt")).unwrap();
    assert!(
        marked.contains(&format!("handed over without state at step {k}")),
        "{marked}"
    );
    // The recording's end line says so too.
    let text = std::fs::read_to_string(&rec).unwrap();
    let end: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(end["end"]["handovers"][0]["with_state"], false, "{end}");
    assert_eq!(end["end"]["handovers"][0]["k"], k, "{end}");
    let rows = csv::Reader::from_path(r.dir.join("zenoh").join("spiral_gf.csv"))
        .unwrap()
        .records()
        .count();
    assert_eq!(rows, 30_001);
}

/// A copy of the spiral of `duration` s with `swap` (TOML array items) at the top level.
fn swap_scenario(dir: &std::path::Path, name: &str, duration: f64, swap: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("scenarios/spiral.toml")).unwrap();
    let text = text.replacen(
        "duration = 60.0",
        &format!("duration = {duration}\nswap = [{swap}]"),
        1,
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

fn fly_in_process(sc: &std::path::Path, out: &std::path::Path) -> Vec<u8> {
    ok(pida()
        .arg("fly")
        .arg(sc)
        .args(["--estimator", "gf", "--transport", "in-process", "--out"])
        .arg(out)
        .output()
        .unwrap());
    std::fs::read(out.join("spiral_gf.csv")).unwrap()
}

/// The CSV's rows of the steps before `k` (header included).
fn rows_before(csv: &[u8], k: usize) -> Vec<u8> {
    let text = String::from_utf8_lossy(csv);
    text.lines()
        .take(k + 1)
        .collect::<Vec<_>>()
        .join("\n")
        .into_bytes()
}

/// The component-swap experiment across processes: the PIDA controller peer hands over to a standby
/// SE(3) peer at t = 5 s. The zenoh CSV equals the in-process run with the same `swap` field bit for
/// bit, and its rows before 5 s equal the run without a swap.
#[test]
fn a_planned_swap_pida_to_se3_across_processes_equals_the_in_process_swap_bit_for_bit() {
    let dir = tempdir("swap3");
    let sc = swap_scenario(
        &dir,
        "spiral",
        10.0,
        r#"{ at = 5.0, role = "controller", controller = "se3" }"#,
    );
    let plain = swap_scenario(&dir, "plain", 10.0, "");
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let bridge = spawn(
        pida()
            .arg("bridge")
            .arg(&sc)
            .args(["--estimator", "gf", "--run-id", "swap3", "--listen", &ep, "--out"])
            .arg(dir.join("zenoh")),
    );
    let peer = |extra: &[&str]| {
        spawn(
            pida()
                .args([
                    "peer",
                    "--run-id",
                    "swap3",
                    "--connect",
                    &ep,
                    "--startup-timeout",
                    "120",
                ])
                .args(extra),
        )
    };
    let est = peer(&["estimator"]);
    let ctl = peer(&["controller"]);
    let standby = peer(&["controller", "--standby", "--controller", "se3"]);
    let (b_ok, b) = wait(bridge, LIMIT, "bridge");
    let (e_ok, e) = wait(est, LIMIT, "estimator");
    let (c_ok, c) = wait(ctl, LIMIT, "controller");
    let (s_ok, s) = wait(standby, LIMIT, "standby");
    assert!(
        b_ok && e_ok && c_ok && s_ok,
        "bridge: {b}\nestimator: {e}\nold: {c}\nstandby: {s}"
    );
    assert!(b.contains("planned swap at step 5000"), "{b}");
    // The old controller left at the swap; the standby answered the rest.
    assert!(c.contains("ended after 5000 steps"), "{c}");
    assert!(s.contains("ended after 10001 steps"), "{s}");
    let zenoh = std::fs::read(dir.join("zenoh").join("spiral_gf.csv")).unwrap();
    let swapped = fly_in_process(&sc, &dir.join("direct"));
    assert!(
        zenoh == swapped,
        "the zenoh swap differs from the in-process swap"
    );
    let unswapped = fly_in_process(&plain, &dir.join("plain"));
    assert_eq!(rows_before(&zenoh, 5000), rows_before(&unswapped, 5000));
    assert!(
        zenoh != unswapped,
        "the swap to SE(3) changed nothing: the test proves nothing"
    );
}

/// In one process (`pida fly`, standbys in process): a swap to the same controller carries its
/// memory over, so the flight is the one without a swap, then a swap to the cascade starts it afresh;
/// both equal the in-process loop's swaps.
#[test]
fn planned_swaps_in_one_process_carry_the_state_to_the_same_controller_and_equal_the_in_process_loop() {
    let dir = tempdir("swap1");
    let sc = swap_scenario(
        &dir,
        "spiral",
        6.0,
        r#"{ at = 2.5, role = "controller", controller = "pida" }, { at = 4.0, role = "controller", controller = "cascade" }"#,
    );
    let plain = swap_scenario(&dir, "plain", 6.0, "");
    let out = ok(pida()
        .arg("fly")
        .arg(&sc)
        .args(["--estimator", "gf", "--out"])
        .arg(dir.join("zenoh"))
        .output()
        .unwrap());
    assert!(
        out.contains("planned swap at step 2500") && out.contains("with state"),
        "{out}"
    );
    assert!(
        out.contains("planned swap at step 4000") && out.contains("without state"),
        "{out}"
    );
    let zenoh = std::fs::read(dir.join("zenoh").join("spiral_gf.csv")).unwrap();
    assert!(zenoh == fly_in_process(&sc, &dir.join("direct")));
    let unswapped = fly_in_process(&plain, &dir.join("plain"));
    assert_eq!(rows_before(&zenoh, 4000), rows_before(&unswapped, 4000));
}

/// `pida swap` asks a running run (whose scenario has no `swap`) for the same swap at run time:
/// the CSV equals the in-process run of the scenario with the `swap` field.
#[test]
fn pida_swap_at_run_time_equals_the_scenario_swap_in_process() {
    let dir = tempdir("swaprt");
    let plain = swap_scenario(&dir, "plain", 10.0, "");
    let sc = swap_scenario(
        &dir,
        "spiral",
        10.0,
        r#"{ at = 5.0, role = "controller", controller = "se3" }"#,
    );
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let bridge = spawn(
        pida()
            .arg("bridge")
            .arg(&plain)
            .args([
                "--estimator",
                "gf",
                "--run-id",
                "swaprt",
                "--listen",
                &ep,
                "--out",
            ])
            .arg(dir.join("zenoh")),
    );
    let join = |cmd: &[&str]| spawn(pida().args(cmd).args(["--run-id", "swaprt", "--connect", &ep]));
    let est = join(&["peer", "estimator"]);
    let ctl = join(&["peer", "controller"]);
    let swap = join(&["swap", "--role", "controller", "--at", "5", "--controller", "se3"]);
    let (b_ok, b) = wait(bridge, LIMIT, "bridge");
    let outs: Vec<(bool, String)> = [est, ctl, swap]
        .into_iter()
        .map(|c| wait(c, LIMIT, "peer"))
        .collect();
    assert!(b_ok && outs.iter().all(|o| o.0), "bridge: {b}\npeers: {outs:?}");
    assert!(b.contains("planned swap at step 5000"), "{b}");
    let zenoh = std::fs::read(dir.join("zenoh").join("spiral_gf.csv")).unwrap();
    assert!(zenoh == fly_in_process(&sc, &dir.join("direct")));
}

/// The same for a controller that is an FMU (`pida fmu --component controller`, served by
/// `pida peer controller --fmu`): its checkpoint is its FMU state (fmi2GetFMUstate +
/// fmi2SerializeFMUstate), the replacement FMU is handed it and the inputs since, and the run is
/// the uninterrupted native one byte for byte.
#[test]
fn a_killed_controller_fmu_replaced_mid_run_gives_the_uninterrupted_csv_byte_for_byte() {
    let r = Run::new("fmu");
    let fmu = r.dir.join("controller.fmu");
    ok(pida()
        .args([
            "fmu",
            "--component",
            "controller",
            "--estimator",
            "gf",
            "--scenario",
        ])
        .arg(&r.sc)
        .arg("--out")
        .arg(&fmu)
        .output()
        .unwrap());
    let f = fmu.to_str().unwrap();
    let bridge = r.bridge(&[]);
    let est = r.peer("estimator", &[]);
    let mut ctl = r.peer("controller", &["--fmu", f]);
    r.wait_step(4000);
    kill9(&mut ctl);
    let next = r.peer("controller", &["--fmu", f]);
    let (b_ok, b) = wait(bridge, LIMIT, "bridge");
    let (n_ok, n) = wait(next, LIMIT, "replacement");
    let (e_ok, e) = wait(est, LIMIT, "estimator");
    assert!(
        b_ok && n_ok && e_ok,
        "bridge: {b}\nreplacement: {n}\nestimator: {e}"
    );
    let h = r.handovers();
    assert_eq!(h.len(), 1, "{b}");
    assert_eq!(h[0]["role"], "controller", "{b}");
    assert_eq!(h[0]["with_state"], true, "{b}");
    assert!(
        r.zenoh_csv() == r.direct(),
        "the FMU controller's replacement changed the flight\n{b}"
    );
}

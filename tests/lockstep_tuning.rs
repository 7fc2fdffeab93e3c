//! The SDSA tuner as a lockstep peer over zenoh, across processes: it scores our controller as the
//! in-process objective does, tunes the external Python controller, and fails fast and clearly when
//! the controller dies. (Split from `lockstep.rs`, the coordinator and peers' own tests.)
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use support::*;

/// A short step scenario (3 s, steps at 0.5 s) as a file, for tuning.
fn short_step(dir: &Path, duration: f64) -> PathBuf {
    let p = short("step", duration, dir);
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replace("delay = 2.0", "delay = 0.5");
    std::fs::write(&p, text).unwrap();
    p
}

/// (objective of the controller's own parameters, best objective) from tune_metrics.md.
fn objectives(dir: &Path) -> (f64, f64, String) {
    let text = std::fs::read_to_string(dir.join("tune_metrics.md")).unwrap();
    let num = |prefix: &str| -> f64 {
        let line = text
            .lines()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("{text}"));
        line[prefix.len()..].trim().parse().unwrap()
    };
    (
        num("Objective of the controller's own parameters:"),
        num("Best objective:"),
        text,
    )
}

#[test]
fn the_lockstep_tuner_scores_our_controller_exactly_as_the_in_process_objective() {
    let dir = tempdir("tune-rust");
    let sc = short_step(&dir, 3.0);
    let out = dir.join("out");
    let o = pida()
        .arg("tune")
        .arg(&sc)
        .args(["--transport", "zenoh", "--iters", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let text = ok(o);
    let (initial, best, _) = objectives(&out);
    // Both numbers the lockstep tuner scored from the FMU's telemetry are, to the bit, the objective
    // computed here in process by the library (the paper's gains, and the tuned gains read back from
    // tuned.toml, on the scenario's seed): every episode really started from the FMU's initial state
    // with the peers reset, and the scoring over zenoh is the in-process scoring.
    let scenario = scenario::Scenario::load(sc.to_str().unwrap()).unwrap();
    let problem = sim::tuning::TuningProblem {
        scenario: scenario.clone(),
        extra: Vec::new(),
        weights: sim::tuning::Weights::from_toml_str(sim::tuning::DEFAULT_WEIGHTS, "weights").unwrap(),
        base: controller::ControllerGains::shipped(controller::ControllerKind::Pida),
        bounds: sim::tuning::Bounds::from_toml_str(sim::tuning::DEFAULT_BOUNDS, "bounds").unwrap(),
        kind: tuner::objective::ObjectiveKind::Paper,
        estimator: sim::EstimatorKind::None,
    };
    let paper = problem.cost(&problem.base, scenario.seed);
    let tuned = controller::ControllerGains::from_toml_str(
        &std::fs::read_to_string(out.join("tuned.toml")).unwrap(),
        "tuned.toml",
    )
    .unwrap();
    let direct = problem.cost(&tuned, scenario.seed);
    assert_eq!(initial.to_bits(), paper.to_bits(), "{initial} vs {paper}: {text}");
    assert_eq!(best.to_bits(), direct.to_bits(), "{best} vs {direct}: {text}");
    assert!(out.join("tuned.json").is_file());
}

#[test]
fn tuning_the_external_python_controller_over_zenoh_lowers_its_objective() {
    let dir = tempdir("tune-py");
    let sc = short_step(&dir, 2.0);
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let out = dir.join("out");
    let tuner = spawn(
        pida()
            .arg("tune")
            .arg(&sc)
            .args([
                "--transport",
                "zenoh",
                "--external-controller",
                "--run-id",
                "pytune",
            ])
            .args(["--iters", "2", "--listen", &ep, "--out"])
            .arg(&out),
    );
    // Deliberately soft attitude and altitude loops: there is something to tune.
    let ctl = spawn(
        Command::new(python())
            .arg(root().join("examples/python/controller.py"))
            .args(["--run-id", "pytune", "--connect", &ep])
            .args(["--gains", r#"{"att_wn": 5, "alt_kd": 1}"#]),
    );
    let limit = Duration::from_secs(300);
    let (t_ok, t) = wait(tuner, limit, "tuner");
    let (c_ok, c) = wait(ctl, limit, "python controller");
    assert!(t_ok && c_ok, "tuner: {t}\ncontroller: {c}");
    assert!(
        t.contains("att_wn = 5 in [2, 40]"),
        "the tuner did not read the Python parameters: {t}"
    );
    let (initial, best, table) = objectives(&out);
    assert!(best < initial, "the objective did not fall: {table}");
    let tuned: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("tuned.json")).unwrap()).unwrap();
    assert_eq!(tuned.as_object().unwrap().len(), 6, "{tuned}");
}

#[test]
fn tuning_across_four_processes_fails_fast_and_clearly_when_the_controller_dies() {
    let dir = tempdir("tune-kill");
    let sc = short_step(&dir, 2.0);
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let run = "tunekill";
    let bridge = spawn(
        pida()
            .arg("bridge")
            .arg(&sc)
            .args(["--episodes", "--run-id", run, "--listen", &ep]),
    );
    let est = spawn(pida().args(["peer", "estimator", "--run-id", run, "--connect", &ep]));
    let mut ctl = spawn(pida().args(["peer", "controller", "--run-id", run, "--connect", &ep]));
    let tuner = spawn(
        pida()
            .arg("tune")
            .arg(&sc)
            .args([
                "--transport",
                "zenoh",
                "--external-bridge",
                "--run-id",
                run,
                "--connect",
                &ep,
            ])
            .args(["--iters", "500", "--out"])
            .arg(dir.join("out")),
    );
    // Kill the controller once an episode is under way: its telemetry shows step 500.
    support::wait_step(run, &ep, 500, Duration::from_secs(60));
    ctl.kill().unwrap();
    let killed = Instant::now();
    let limit = Duration::from_secs(30);
    let (t_ok, t) = wait(tuner, limit, "tuner");
    let (b_ok, b) = wait(bridge, limit, "bridge");
    let (_, e) = wait(est, limit, "estimator");
    let _ = ctl.wait();
    let all = format!("tuner: {t}\nbridge: {b}\nestimator: {e}");
    assert!(!t_ok && !b_ok, "{all}");
    assert!(killed.elapsed() < Duration::from_secs(20), "{all}");
    assert!(
        b.contains("controller `controller@pid"),
        "the bridge does not name the controller: {all}"
    );
    // The tuner hears why from the bridge, not only that something went away.
    assert!(t.contains("tuning over zenoh failed after"), "{all}");
    assert!(
        t.contains("controller `controller@pid"),
        "the tuner does not say why: {all}"
    );
    assert!(
        !dir.join("out").join("tuned.json").exists(),
        "a failed tuning wrote results: {all}"
    );
}

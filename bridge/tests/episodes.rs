#![allow(clippy::unwrap_used, missing_docs)]
//! Episode mode: the FMU's initial state restored with fmi2SetFMUstate and the peers reset, so an
//! episode replays bit for bit, and the tuner's parameters reach the controller.

use std::time::Duration;

use std::collections::BTreeMap;

use bridge::protocol::ParamSpec;
use bridge::tuning::{EpisodeTrace, Tuner};
use bridge::{BridgeError, ControllerFactory, CoordinatorOptions, Mapping, PeerOptions, Setup};
use controller::PidaGains;
use scenario::Scenario;
use sim::{ControllerSlot, Episode, EstimatorKind, EstimatorSlot};

mod support;
use support::*;

fn truth_bits(e: &EpisodeTrace) -> Vec<u64> {
    e.records
        .iter()
        .flat_map(|r| {
            r.truth
                .unwrap()
                .into_iter()
                .chain(r.estimate.unwrap())
                .chain(r.thrust.unwrap())
        })
        .map(f64::to_bits)
        .collect()
}

#[test]
fn episodes_replay_bit_for_bit_and_the_tuners_parameters_reach_the_controller() {
    let mut sc = Scenario::load("step").unwrap();
    sc.duration = 0.6;
    let seed = 5;
    let kind = EstimatorKind::Gf;
    let setup = setup(&sc, seed, kind);
    let session = local();
    let run = "episodes-1";
    let mut copts = CoordinatorOptions::new(run);
    copts.episodes = true;
    copts.startup_timeout = Duration::from_secs(10);
    let mut popts = PeerOptions::new(run, "test");
    popts.startup_timeout = Duration::from_secs(10);
    let (report, traces, refusal, peers) = std::thread::scope(|scope| {
        let (s, o) = (session.clone(), popts.clone());
        let est = scope.spawn(move || {
            bridge::serve_estimator(&s, &o, |st: &Setup| {
                Ok(EstimatorSlot::new(&st.scenario, st.seed, st.estimator))
            })
        });
        let (s, o) = (session.clone(), popts.clone());
        let ctl = scope.spawn(move || bridge::serve_tunable_controller(&s, &o, RollKp { kp: None }));
        let (s, c, st) = (session.clone(), copts.clone(), setup.clone());
        let coord =
            scope.spawn(move || bridge::coordinate(&s, fmu_dir(), &Mapping::default(), &st, &c, |_| {}));
        let mut topts = popts.clone();
        topts.name = "tuner".into();
        let mut tuner = Tuner::join(&session, &topts, Duration::from_secs(60)).unwrap();
        let params = tuner.describe().unwrap();
        assert_eq!(params.len(), 1);
        assert_eq!(params[0].value, PidaGains::paper().roll.kp);
        let a = tuner.episode().unwrap();
        let b = tuner.episode().unwrap();
        let set = |v: f64| tuner.set(BTreeMap::from([("roll.kp".to_owned(), v)]));
        let refusal = set(1e6).unwrap_err();
        set(60.0).unwrap();
        let mut tuner = tuner;
        let c = tuner.episode().unwrap();
        tuner
            .set(BTreeMap::from([(
                "roll.kp".to_owned(),
                PidaGains::paper().roll.kp,
            )]))
            .unwrap();
        let d = tuner.episode().unwrap();
        tuner.finish().unwrap();
        let report = coord.join().unwrap();
        (
            report,
            [a, b, c, d],
            refusal,
            [est.join().unwrap(), ctl.join().unwrap()],
        )
    });
    let report = report.unwrap();
    assert_eq!(report.episodes, 4);
    for p in peers {
        p.unwrap();
    }
    let [a, b, c, d] = &traces;
    assert!(a.completed() && a.records.len() as u64 == sc.steps() + 1);
    assert_eq!(
        truth_bits(a),
        truth_bits(b),
        "a second episode differs from the first"
    );
    assert_ne!(truth_bits(a), truth_bits(c), "the new roll kp changed nothing");
    assert_eq!(
        truth_bits(a),
        truth_bits(d),
        "back to the first gains, not back to the first episode"
    );
    assert!(
        matches!(&refusal, BridgeError::Refused(m) if m.contains("outside")),
        "{refusal}"
    );
    // And each episode is the in-process run with the same seed.
    let mut ep = Episode::with_estimator(&sc, &PidaGains::paper(), seed, kind).unwrap();
    let mut inproc = Vec::new();
    ep.run(|s| inproc.push(s.truth.x.iter().map(|v| v.to_bits()).collect::<Vec<_>>()));
    let lock: Vec<Vec<u64>> = a
        .records
        .iter()
        .map(|r| r.truth.unwrap().iter().map(|v| v.to_bits()).collect())
        .collect();
    assert_eq!(lock, inproc);
}

/// The PIDA controller with one tunable parameter, the roll kp.
struct RollKp {
    kp: Option<f64>,
}

impl ControllerFactory for RollKp {
    type Component = ControllerSlot;
    fn build(&mut self, setup: &Setup) -> Result<ControllerSlot, bridge::BuildError> {
        let Some(mut g) = setup.gains.pida().cloned() else {
            return Err("this test's controller tunes PIDA gains".into());
        };
        g.roll.kp = *self.kp.get_or_insert(g.roll.kp);
        Ok(ControllerSlot::new(&setup.scenario, &g.into(), setup.estimator))
    }
    fn parameters(&self) -> Vec<ParamSpec> {
        vec![ParamSpec {
            name: "roll.kp".into(),
            value: self.kp.unwrap_or(f64::NAN),
            lo: 0.0,
            hi: 400.0,
        }]
    }
    fn set_parameters(&mut self, values: &BTreeMap<String, f64>) -> Result<(), String> {
        for (n, v) in values {
            if n != "roll.kp" {
                return Err(format!("no parameter `{n}`"));
            }
            if !(0.0..=400.0).contains(v) {
                return Err(format!("`{n}` = {v} is outside [0, 400]"));
            }
            self.kp = Some(*v);
        }
        Ok(())
    }
}

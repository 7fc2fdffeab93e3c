//! What the lockstep tests share: the packaged FMU, short scenarios, the in-process reference run,
//! our peers and one-session lockstep runs.
#![allow(dead_code, clippy::unwrap_used)] // each test binary uses part of it

use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Duration;

use bridge::protocol::Encoding;
use bridge::{BridgeError, CoordinatorOptions, Mapping, PeerOptions, Setup, ZenohOptions};
use controller::PidaGains;
use scenario::Scenario;
use sim::{ControllerSlot, Episode, EstimatorKind, EstimatorSlot, Sample};

pub fn fmu_dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
        let dir = std::env::temp_dir().join(format!("pida-bridge-test-{}", std::process::id()));
        fmu_host::package::write_dir(&lib, &dir).unwrap();
        dir
    })
}

pub fn scenario(name: &str, duration: f64) -> Scenario {
    let mut s = Scenario::load(name).unwrap();
    s.duration = duration;
    s
}

pub fn setup(sc: &Scenario, seed: u64, kind: EstimatorKind) -> Setup {
    Setup::new(sc, &PidaGains::paper().into(), seed, kind)
}

pub fn in_process(sc: &Scenario, seed: u64, kind: EstimatorKind) -> Vec<Sample> {
    let mut e = Episode::with_estimator(sc, &PidaGains::paper(), seed, kind).unwrap();
    let mut v = Vec::new();
    e.run(|s| v.push(*s));
    v
}

pub fn peers_opts(run: &str) -> PeerOptions {
    let mut o = PeerOptions::new(run, "test");
    o.startup_timeout = Duration::from_secs(10);
    o
}

pub fn make_est(s: &Setup) -> Result<EstimatorSlot, bridge::BuildError> {
    Ok(EstimatorSlot::new(&s.scenario, s.seed, s.estimator))
}

pub fn make_ctl(s: &Setup) -> Result<ControllerSlot, bridge::BuildError> {
    Ok(ControllerSlot::new(&s.scenario, &s.gains, s.estimator))
}

/// Runs coordinator + both peers of `run`: coordinator on `cs`, peers on `ps`.
pub fn lockstep(
    cs: &zenoh::Session,
    ps: &zenoh::Session,
    run: &str,
    setup: &Setup,
) -> (
    Result<bridge::Report, BridgeError>,
    Vec<Sample>,
    [bridge::PeerReport; 2],
) {
    lockstep_in(cs, ps, run, setup, Encoding::Json)
}

/// As [`lockstep`], the step messages in `encoding`.
pub fn lockstep_in(
    cs: &zenoh::Session,
    ps: &zenoh::Session,
    run: &str,
    setup: &Setup,
    encoding: Encoding,
) -> (
    Result<bridge::Report, BridgeError>,
    Vec<Sample>,
    [bridge::PeerReport; 2],
) {
    let mut samples = Vec::new();
    let mut copts = CoordinatorOptions::new(run);
    copts.startup_timeout = Duration::from_secs(10);
    copts.encoding = encoding;
    let o = peers_opts(run);
    let o = &o;
    std::thread::scope(|s| {
        let e = s.spawn(move || bridge::serve_estimator(ps, o, make_est));
        let c = s.spawn(move || bridge::serve_controller(ps, o, make_ctl));
        let r = bridge::coordinate(cs, fmu_dir(), &Mapping::default(), setup, &copts, |x| {
            samples.push(*x)
        });
        let e = e.join().unwrap().unwrap();
        let c = c.join().unwrap().unwrap();
        (r, samples, [e, c])
    })
}

pub fn same(a: &[Sample], b: &[Sample]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        // Debug prints every f64 exactly (and tells -0 from 0).
        assert_eq!(format!("{x:?}"), format!("{y:?}"), "step {}", x.k);
    }
}

pub fn local() -> zenoh::Session {
    ZenohOptions::default().open().unwrap()
}

//! Heap allocations per lockstep step over zenoh, all peers in one process on one session, with
//! zenoh's own share measured apart: the same number of puts through the same session's routing
//! with payloads made once (a `ZBytes` clone is a reference count), so what they allocate is
//! zenoh's. Printed for the benchmark note; asserted against a bound so that a new allocation on the
//! step path fails here.
//!
//! A process-wide counting allocator rather than `allocation-counter` (which the in-process test
//! uses): that one counts the measuring thread only, and zenoh works on its own threads too.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use bridge::protocol::Encoding;
use bridge::{CoordinatorOptions, Mapping, PeerOptions, Setup, ZenohOptions};
use controller::PidaGains;
use scenario::Scenario;
use sim::{ControllerSlot, EstimatorSlot};
use zenoh::Wait;

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is forwarded to the system allocator unchanged; only a counter is added.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's contract is passed on as is.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn fmu_dir() -> PathBuf {
    let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
    let dir = std::env::temp_dir().join(format!("pida-alloc-fmu-{}", std::process::id()));
    fmu_host::package::write_dir(&lib, &dir).unwrap();
    dir
}

fn setup(sc: &Scenario) -> Setup {
    Setup::new(sc, &PidaGains::paper().into(), 1, sim::EstimatorKind::None)
}

/// Allocations of one whole lockstep run of the spiral cut to `seconds` (start-up included).
fn run(s: &zenoh::Session, fmu: &std::path::Path, seconds: f64, encoding: Encoding, run: &str) -> u64 {
    let mut sc = Scenario::load("spiral").unwrap();
    sc.duration = seconds;
    let st = setup(&sc);
    let mut copts = CoordinatorOptions::new(run);
    copts.encoding = encoding;
    // No telemetry subscriber exists here, so none is encoded; the samples go nowhere.
    let o = PeerOptions::new(run, "alloc");
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    std::thread::scope(|scope| {
        let (o1, o2) = (o.clone(), o.clone());
        let e = scope.spawn(move || {
            bridge::serve_estimator(s, &o1, |s: &Setup| {
                Ok(EstimatorSlot::new(&s.scenario, s.seed, s.estimator))
            })
        });
        let c = scope.spawn(move || {
            bridge::serve_controller(s, &o2, |s: &Setup| {
                Ok(ControllerSlot::new(&s.scenario, &s.gains, s.estimator))
            })
        });
        let r = bridge::coordinate(s, fmu, &Mapping::default(), &st, &copts, |_| {}).unwrap();
        assert_eq!(r.samples, sc.steps() + 1);
        e.join().unwrap().unwrap();
        c.join().unwrap().unwrap();
    });
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

/// Allocations per round of zenoh alone: four puts along the lockstep's chain (two from this
/// thread, two from subscriber callbacks) and the last one handed over a channel, as the
/// coordinator's x̂/u callbacks do, with payloads allocated once.
fn raw_per_round(s: &zenoh::Session, rounds: u64) -> f64 {
    let payload = zenoh::bytes::ZBytes::from(vec![7u8; 300]);
    let key = |k: &str| format!("pida/alloc-raw/{k}");
    let (tx, rx) = std::sync::mpsc::channel::<zenoh::bytes::ZBytes>();
    let pub_x = s.declare_publisher(key("x")).wait().unwrap();
    let pub_u = s.declare_publisher(key("u")).wait().unwrap();
    let p = payload.clone();
    let _y = s
        .declare_subscriber(key("y"))
        .callback(move |_| {
            pub_x.put(p.clone()).wait().unwrap();
        })
        .wait()
        .unwrap();
    let p = payload.clone();
    let _x = s
        .declare_subscriber(key("x"))
        .callback(move |_| {
            pub_u.put(p.clone()).wait().unwrap();
        })
        .wait()
        .unwrap();
    let _u = s
        .declare_subscriber(key("u"))
        .callback(move |sample| {
            let _ = tx.send(sample.payload().clone());
        })
        .wait()
        .unwrap();
    let _r = s.declare_subscriber(key("r")).callback(|_| {}).wait().unwrap();
    let pub_r = s.declare_publisher(key("r")).wait().unwrap();
    let pub_y = s.declare_publisher(key("y")).wait().unwrap();
    let round = || {
        pub_r.put(payload.clone()).wait().unwrap();
        pub_y.put(payload.clone()).wait().unwrap();
        rx.recv_timeout(Duration::from_secs(5)).unwrap();
    };
    for _ in 0..200 {
        round();
    }
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..rounds {
        round();
    }
    (ALLOCATIONS.load(Ordering::Relaxed) - before) as f64 / rounds as f64
}

#[test]
fn allocations_per_lockstep_step_over_zenoh_ours_and_zenohs() {
    let fmu = fmu_dir();
    let s = ZenohOptions::default().open().unwrap();
    let zenoh_share = raw_per_round(&s, 4000);
    let mut lines = Vec::new();
    for encoding in [Encoding::Json, Encoding::Binary] {
        let e = encoding.name();
        // The difference of a 1 s and a 3 s run: 2,000 steps, start-up and end cancel out.
        let short = run(&s, &fmu, 1.0, encoding, &format!("alloc-short-{e}"));
        let long = run(&s, &fmu, 3.0, encoding, &format!("alloc-long-{e}"));
        let per_step = (long as f64 - short as f64) / 2000.0;
        let ours = per_step - zenoh_share;
        lines.push(format!(
            "{e}: {per_step:.1} allocations per step, of which zenoh's routing {zenoh_share:.1} and ours {ours:.1}"
        ));
        // Ours, counted by hand on the path (binary; JSON adds serde_json's output growth):
        // coordinator: run id and nonce of r and y (4), their encode buffers (2), x̂ and u copied
        // out of their callbacks (2), x̂ and u decoded (run and nonce each: 4); estimator: y decoded
        // (2), x̂ built and encoded (3); controller: r and x̂ decoded (4), u built and encoded (3);
        // the put payloads' ZBytes (4). 28 by hand; 29.0 measured in binary (the 29th not yet
        // identified), 36.9 in JSON. The bounds are those counts plus half an allocation (the
        // difference of two runs is not always a whole number: zenoh's background tasks), so one
        // new allocation per step on the path fails here.
        let bound = match encoding {
            Encoding::Json => 37.5,
            Encoding::Binary => 29.5,
        };
        assert!(ours <= bound, "{}", lines.join("\n"));
    }
    println!("{}", lines.join("\n"));
    let _ = std::fs::remove_dir_all(&fmu);
}

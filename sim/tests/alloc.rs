//! The in-process step allocates nothing after warm-up, for every estimator and every controller:
//! the allocations of 1,000 steps of the spiral counted on this thread (allocation-counter, which
//! installs a counting global allocator in this test binary), after 2,000 steps of warm-up (the
//! GF's parameter window fills in 200 and it evaluates every 100, so the measured steps include
//! ten evaluations).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use controller::{ControllerGains, ControllerKind};
use scenario::Scenario;
use sim::{Episode, EstimatorKind};

#[test]
fn a_step_allocates_nothing_after_warm_up_for_every_estimator_and_controller() {
    let spiral = Scenario::load("spiral").unwrap();
    let mut failures = Vec::new();
    for controller in ControllerKind::ALL {
        for kind in EstimatorKind::ALL {
            let gains = ControllerGains::shipped(controller);
            let mut e = Episode::flying(&spiral, &gains, 1, kind).unwrap();
            for _ in 0..2000 {
                assert!(e.step().1.is_ok());
            }
            let mut ok = true;
            let info = allocation_counter::measure(|| {
                for _ in 0..1000 {
                    ok &= e.step().1.is_ok();
                }
            });
            assert!(
                ok,
                "{} + {}: the plant refused a step",
                controller.name(),
                kind.name()
            );
            if info.count_total != 0 {
                failures.push(format!(
                    "{} + {}: {} allocations ({} bytes) in 1,000 steps",
                    controller.name(),
                    kind.name(),
                    info.count_total,
                    info.bytes_total
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    // The counter counts: one boxed value is one allocation.
    let info = allocation_counter::measure(|| {
        std::hint::black_box(Box::new(1_u64));
    });
    assert_eq!(info.count_total, 1);
}

/// The air costs no allocation either: the spiral in wind (steady, Dryden, drag, a battery) with
/// a gust blowing and 20 ms motor lag, 1,000 steps after warm-up, the cascade and the EKF.
#[test]
fn a_step_in_wind_with_motors_and_a_battery_allocates_nothing() {
    let mut sc = Scenario::load("spiral-wind").unwrap();
    sc.plant.motor_time_constant = 0.02;
    sc.wind.gusts.push(plant::wind::Gust {
        start: 2.2,
        length: 0.5,
        velocity: [1.0, 0.0, 0.0],
        returns: true,
    });
    let gains = ControllerGains::shipped(ControllerKind::Cascade);
    let mut e = Episode::flying(&sc, &gains, 1, EstimatorKind::Ekf).unwrap();
    for _ in 0..2000 {
        assert!(e.step().1.is_ok());
    }
    let mut ok = true;
    let info = allocation_counter::measure(|| {
        for _ in 0..1000 {
            ok &= e.step().1.is_ok();
        }
    });
    assert!(ok, "the plant refused a step");
    assert_eq!(
        info.count_total, 0,
        "{} allocations in 1,000 steps",
        info.count_total
    );
}

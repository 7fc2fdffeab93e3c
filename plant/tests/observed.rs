//! `Plant::step_observed`: the observer sees every RK4 sub-step, changes nothing when it lets the
//! step finish, and an early return leaves the plant where that many sub-steps of 1 ms would.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use plant::{Params, Plant, State, hover_trim};

/// Times and steps that are powers of two, so the sub-steps fall where the arithmetic says without
/// rounding: sub-steps of at most 2^-10 s, disturbance holds of 2^-6 s from 1 s, starting 2^-6 s
/// before it.
const SUB: f64 = 0.000_976_562_5;
const START: f64 = 0.984_375;

fn plant() -> Plant {
    let params = Params {
        max_internal_step: SUB,
        disturbance_hold: 0.015_625,
        ..Params::default()
    };
    let mut s = State::hover(0.0, 0.0, 50.0, 0.1);
    s.x[9] = 0.3; // a roll rate, so the states move
    Plant::new(params, s, 9).unwrap().starting_at(START).unwrap()
}

#[test]
fn an_observer_sees_every_sub_step_and_changes_nothing() {
    let f = {
        let t = hover_trim(&Params::default());
        [t[0] * 1.05, t[1], t[2] * 0.97, t[3]]
    };
    // 2^-5 s from 1 - 2^-6 s: across the disturbance's start (1 s) to the end of its first hold.
    let (mut a, mut b) = (plant(), plant());
    a.step(f, 0.031_25).unwrap();
    let mut seen = Vec::new();
    let early = b
        .step_observed(f, 0.031_25, &mut |t, x| {
            seen.push((t, x[6]));
            false
        })
        .unwrap();
    assert_eq!(early, None);
    assert_eq!(a, b, "an observer that never stops changes nothing");
    // 16 sub-steps before the disturbance starts and 16 in its first hold, each 2^-10 s, the last at
    // the step's end.
    assert_eq!(seen.len(), 32, "{seen:?}");
    for (k, (t, _)) in seen.iter().enumerate() {
        assert_eq!(*t, START + (k + 1) as f64 * SUB);
    }
    assert_eq!(seen.last().unwrap().0, a.time());
    assert_eq!(seen.last().unwrap().1, a.state().x[6]);
}

#[test]
fn an_early_return_leaves_the_plant_where_the_sub_steps_reached() {
    let f = hover_trim(&Params::default());
    let mut a = plant();
    let mut k = 0;
    let early = a
        .step_observed(f, 8.0 * SUB, &mut |_, _| {
            k += 1;
            k == 3
        })
        .unwrap();
    // Stopped after the third of eight sub-steps.
    let t = early.unwrap();
    assert_eq!(t, START + 3.0 * SUB);
    assert_eq!(a.time(), t);
    let mut b = plant();
    for _ in 0..3 {
        b.step(f, SUB).unwrap();
    }
    assert_eq!(a.state(), b.state(), "the state of three single sub-steps");
    // Going on from there is an ordinary step.
    a.step(f, 2.0 * SUB).unwrap();
    b.step(f, 2.0 * SUB).unwrap();
    assert_eq!(a.state(), b.state());
    // Asking to stop at the last sub-step is no early return.
    let mut c = plant();
    assert_eq!(c.step_observed(f, SUB, &mut |_, _| true).unwrap(), None);
}

/// Found by the FMU's call-sequence fuzzer: a disturbance hold far shorter than the internal step
/// made one step take unbounded work (each hold is a sub-step), and one below the time resolution
/// never advanced. Both are refused at once and change nothing.
#[test]
fn a_tiny_disturbance_hold_is_refused_not_a_hang() {
    let f = hover_trim(&Params::default());
    for hold in [f64::MIN_POSITIVE, 1e-20] {
        let params = Params {
            disturbance_hold: hold,
            ..Params::default()
        };
        let mut p = Plant::new(params, State::hover(0.0, 0.0, 50.0, 0.0), 1)
            .unwrap()
            .starting_at(10.0)
            .unwrap();
        let before = p.clone();
        let started = std::time::Instant::now();
        assert!(p.step(f, 1e-3).is_err(), "hold {hold}");
        assert_eq!(p, before);
        // Within the bound on work: it ends, whatever it says (a hold below the time resolution
        // at t = 10 s is refused as no progress).
        let r = p.step(f, p.params().max_step().min(1e-14));
        if hold == 1e-20 {
            assert!(matches!(r, Err(plant::PlantError::NoProgress { .. })), "{r:?}");
        }
        assert!(started.elapsed().as_secs() < 5, "took {:?}", started.elapsed());
    }
}

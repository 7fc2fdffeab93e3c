//! A component's snapshot continues it bit for bit: for every estimator and every controller of the
//! line-up, one copy runs through a flight's inputs uninterrupted, a second is built afresh from the
//! same setup at step 1,237 and restored from the first's snapshot, and from there both get the
//! same inputs: every output must be equal to the bit. A third, built afresh and not restored,
//! must differ (so the equality is the snapshot's doing, not a component without memory).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use controller::{ControllerGains, ControllerKind};
use scenario::Scenario;
use sim::{ControllerComponent, ControllerSlot, EstimatorComponent, EstimatorKind, EstimatorSlot, Sample};

const CUT: usize = 1237;

/// The inputs of a 2.5 s flight (y_k, the commanded thrust as the applied one, r_k, x̂_k).
fn flight(sc: &Scenario, kind: EstimatorKind) -> Vec<Sample> {
    let mut sc = sc.clone();
    sc.duration = 2.5;
    let gains = ControllerGains::shipped(ControllerKind::Pida);
    let mut e = sim::Episode::flying(&sc, &gains, 7, kind).unwrap();
    let mut out = Vec::new();
    e.run(|s| out.push(*s));
    assert!(out.len() > CUT + 1000);
    out
}

fn bits(x: &plant::State) -> Vec<u64> {
    x.x.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn every_estimator_restored_from_a_snapshot_continues_bit_for_bit() {
    for kind in EstimatorKind::ALL {
        let sc = Scenario::load(if kind == EstimatorKind::GfParams {
            "step-payload"
        } else {
            "step_dropout"
        })
        .unwrap();
        let inputs = flight(&sc, kind);
        let mut a = EstimatorSlot::new(&sc, 3, kind);
        let mut fresh = EstimatorSlot::new(&sc, 3, kind);
        let mut prev = [0.0; 4];
        for s in &inputs[..CUT] {
            a.estimate(s.k, &s.measurement, &prev);
            prev = s.thrust;
        }
        let snap = a.snapshot().unwrap();
        let mut b = EstimatorSlot::new(&sc, 3, kind);
        b.restore(&snap).unwrap();
        let mut differs = false;
        for s in &inputs[CUT..] {
            let xa = a.estimate(s.k, &s.measurement, &prev);
            let xb = b.estimate(s.k, &s.measurement, &prev);
            let xf = fresh.estimate(s.k, &s.measurement, &prev);
            assert_eq!(
                bits(&xa),
                bits(&xb),
                "{}: restored estimate differs at step {}",
                kind.name(),
                s.k
            );
            assert_eq!(
                a.parameters().map(|p| (p.mass.to_bits(), p.roll_bias.to_bits())),
                b.parameters().map(|p| (p.mass.to_bits(), p.roll_bias.to_bits())),
                "{}: restored parameters differ at step {}",
                kind.name(),
                s.k
            );
            differs |= bits(&xa) != bits(&xf);
            prev = s.thrust;
        }
        assert!(
            differs,
            "{}: a fresh estimator gives the same estimates: the test proves nothing",
            kind.name()
        );
        // A snapshot is of one estimator: another refuses it, naming both.
        let other = if kind == EstimatorKind::Gf {
            EstimatorKind::Pf
        } else {
            EstimatorKind::Gf
        };
        let err = EstimatorSlot::new(&sc, 3, other).restore(&snap).unwrap_err();
        assert!(
            format!("{err:#?}").contains(kind.name()),
            "{}: {err:?}",
            kind.name()
        );
    }
}

#[test]
fn every_controller_restored_from_a_snapshot_continues_bit_for_bit() {
    let sc = Scenario::load("spiral").unwrap();
    for estimator in [EstimatorKind::None, EstimatorKind::GfParams] {
        let inputs = flight(&sc, estimator);
        for controller in ControllerKind::ALL {
            let gains = ControllerGains::shipped(controller);
            let step = |c: &mut ControllerSlot, s: &Sample| {
                if let Some(p) = &s.parameters {
                    c.adapt(p);
                }
                let d = c.control(s.k, s.t, &s.setpoint, &s.estimate);
                d.thrust.map(f64::to_bits)
            };
            let mut a = ControllerSlot::new(&sc, &gains, estimator);
            let mut fresh = ControllerSlot::new(&sc, &gains, estimator);
            for s in &inputs[..CUT] {
                step(&mut a, s);
            }
            let snap = a.snapshot().unwrap();
            let mut b = ControllerSlot::new(&sc, &gains, estimator);
            b.restore(&snap).unwrap();
            let mut differs = false;
            for s in &inputs[CUT..] {
                let (ua, ub, uf) = (step(&mut a, s), step(&mut b, s), step(&mut fresh, s));
                assert_eq!(
                    ua,
                    ub,
                    "{}: restored thrust differs at step {}",
                    controller.name(),
                    s.k
                );
                differs |= ua != uf;
            }
            assert!(
                differs,
                "{}: a fresh controller gives the same thrusts",
                controller.name()
            );
        }
    }
    // A snapshot of the PIDA law does not restore the SE(3) law.
    let mut pida = ControllerSlot::new(
        &sc,
        &ControllerGains::shipped(ControllerKind::Pida),
        EstimatorKind::None,
    );
    let s = flight(&sc, EstimatorKind::None)[10];
    pida.control(s.k, s.t, &s.setpoint, &s.estimate);
    let snap = pida.snapshot().unwrap();
    let mut se3 = ControllerSlot::new(
        &sc,
        &ControllerGains::shipped(ControllerKind::Se3),
        EstimatorKind::None,
    );
    assert!(se3.restore(&snap).is_err());
    // Cut short or altered, a snapshot is refused.
    assert!(pida.restore(&snap[..snap.len() - 3]).is_err());
    assert!(pida.restore(b"garbage").is_err());
}

//! The binary layout against the JSON messages: the same values both ways, every refusal.
#![allow(clippy::unwrap_used)] // a failed unwrap is a failed test
use super::*;
use crate::protocol::{VERSION, decode, encode};
use proptest::prelude::*;

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>().prop_filter("finite", |x| x.is_finite()),
        Just(-0.0),
        Just(f64::MIN_POSITIVE),
        Just(5e-324),
    ]
}

fn control(thrust: [f64; 4], record: [f64; 7], error: Option<String>) -> ControlMsg {
    ControlMsg {
        v: VERSION,
        run: "run-1".into(),
        nonce: "0123456789abcdef".into(),
        kind: Kind::Step,
        k: 12_345,
        t: 12.345,
        thrust: Some(thrust),
        command: Some(CommandRecord {
            wrench: [record[0], record[1], record[2], record[3]],
            attitude_ref: [record[4], record[5], record[6]],
            saturated: true,
        }),
        error,
    }
}

/// Every value read back is the one written, to the bit, and the same as through JSON.
fn both_ways<T: Binary + serde::Serialize + serde::de::DeserializeOwned + std::fmt::Debug>(m: &T) {
    let mut b = Vec::new();
    m.write(&mut b).unwrap();
    let back = T::read(&b).unwrap();
    assert_eq!(format!("{back:?}"), format!("{m:?}"));
    let json: T = serde_json::from_slice(&encode(m).unwrap()).unwrap();
    assert_eq!(format!("{json:?}"), format!("{back:?}"));
    // Any truncation and any trailing byte are refused.
    for n in 0..b.len() {
        assert!(T::read(&b[..n]).is_err(), "read {n} of {} bytes", b.len());
    }
    b.push(0);
    assert!(T::read(&b).unwrap_err().contains("after the message"));
}

proptest! {
    #[test]
    fn every_step_message_round_trips_to_the_bit(
        v in proptest::collection::vec(finite(), 30),
        flags in any::<[bool; 8]>(),
        k in any::<u64>(),
    ) {
        let a = |i: usize| v[i];
        let r = ReferenceMsg {
            v: VERSION, run: "r".into(), nonce: "n".into(), kind: Kind::Step, k, t: a(0),
            setpoint: flags[0].then(|| Setpoint {
                attitude: [a(1), a(2), a(3)],
                altitude: a(4),
                position: flags[1].then(|| [a(5), a(6)]),
                acceleration: flags[2].then(|| [a(7), a(8)]),
                velocity: flags[3].then(|| [a(9), a(10), a(11)]),
            }),
        };
        both_ways(&r);
        let y = MeasurementMsg {
            v: VERSION, run: "r".into(), nonce: "n".into(), kind: Kind::Probe, k, t: a(0),
            measurement: flags[0].then(|| Measurement {
                attitude: flags[1].then(|| [a(1), a(2), a(3)]),
                rates: flags[2].then(|| [a(4), a(5), a(6)]),
                altitude: flags[3].then(|| a(7)),
                position: flags[4].then(|| [a(8), a(9), a(10)]),
                taken: flags[6].then(|| a(15)),
            }),
            applied_thrust: flags[5].then(|| [a(11), a(12), a(13), a(14)]),
        };
        both_ways(&y);
        let mut x12 = [0.0; 12];
        x12.copy_from_slice(&v[0..12]);
        let x = EstimateMsg {
            v: VERSION, run: "r".into(), nonce: "n".into(), kind: Kind::Reset, k, t: a(0),
            estimate: flags[0].then_some(x12),
            parameters: flags[1].then(|| [a(12), a(13)]),
            sigma: flags[3].then(|| std::array::from_fn(|i| v[i + 14].abs())),
            health: flags[4].then_some(if flags[5] { component::Health::Diverged } else { component::Health::Consistent }),
            error: flags[2].then(|| "non-finite value in x̂_3 (element 0 = NaN)".to_owned()),
        };
        both_ways(&x);
        let mut u = control([a(0), a(1), a(2), a(3)], [a(4), a(5), a(6), a(7), a(8), a(9), a(10)], None);
        u.kind = Kind::End;
        if !flags[0] { u.thrust = None; }
        if !flags[1] { u.command = None; }
        both_ways(&u);
    }
}

#[test]
fn what_json_refuses_binary_refuses_and_it_says_why() {
    let m = control([1.0; 4], [0.0; 7], Some("why".into()));
    let mut b = Vec::new();
    m.write(&mut b).unwrap();
    // Through the protocol's decode: the envelope is checked as for JSON.
    assert_eq!(decode::<ControlMsg>(&b, "run-1").unwrap(), m);
    assert!(matches!(
        decode::<ControlMsg>(&b, "other"),
        Err(crate::protocol::Reject::ForeignRun { .. })
    ));
    // On the wrong key.
    let e = decode::<EstimateMsg>(&b, "run-1").unwrap_err().to_string();
    assert!(e.contains("binary `u` message where `x` belongs"), "{e}");
    // A non-finite float, written by a sender that did not check.
    let at = b.len() - (2 + 3) - 1 - 7 * 8 - 4 * 8;
    let mut nan = b.clone();
    nan[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    assert!(
        ControlMsg::read(&nan)
            .unwrap_err()
            .contains("non-finite value in thrust[0]")
    );
    // The writer refuses one too.
    let bad = control([f64::INFINITY, 1.0, 1.0, 1.0], [0.0; 7], None);
    assert!(bad.write(&mut Vec::new()).unwrap_err().contains("thrust[0]"));
    // Presence bits this message does not have; a bool that is not 0 or 1; an unknown kind.
    let mut p = b.clone();
    let presence = 2 + 4 + 1 + 5 + 1 + 16 + 1 + 8 + 8;
    p[presence] |= 0x80;
    assert!(ControlMsg::read(&p).unwrap_err().contains("presence byte"));
    let mut s = b.clone();
    let saturated = b.len() - (2 + 3) - 1;
    s[saturated] = 2;
    assert!(ControlMsg::read(&s).unwrap_err().contains("saturated is 2"));
    let mut k = b.clone();
    k[presence - 17] = 9;
    assert!(ControlMsg::read(&k).unwrap_err().contains("unknown kind 9"));
    // A JSON message is not binary, and a binary message on a JSON-only key is refused.
    assert!(!is_binary(&encode(&m).unwrap()));
    assert!(
        decode::<crate::protocol::TelemetryMsg>(&b, "run-1")
            .unwrap_err()
            .to_string()
            .contains("JSON only")
    );
}

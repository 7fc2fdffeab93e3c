//! The protocol's messages and keys: encodings, refusals, key layout.
#![allow(clippy::unwrap_used)]
use super::*;

fn control(k: u64, thrust: [f64; 4]) -> ControlMsg {
    ControlMsg {
        v: VERSION,
        run: "a".into(),
        nonce: "n".into(),
        kind: Kind::Step,
        k,
        t: k as f64 * 1e-3,
        thrust: Some(thrust),
        command: None,
        error: None,
    }
}

#[test]
fn floats_round_trip_exactly() {
    let awkward = [0.1 + 0.2, f64::MIN_POSITIVE, 1.0 / 3.0, -2.220446049250313e-16];
    let m = control(7, awkward);
    let back: ControlMsg = decode(&encode(&m).unwrap(), "a").unwrap();
    for (a, b) in back.thrust.unwrap().iter().zip(awkward) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
}

#[test]
fn refusals_name_their_reason() {
    let ok = encode(&control(1, [1.0; 4])).unwrap();
    assert!(decode::<ControlMsg>(&ok, "a").is_ok());
    assert!(matches!(
        decode::<ControlMsg>(b"{not json", "a"),
        Err(Reject::Malformed(_))
    ));
    assert!(matches!(
        decode::<ControlMsg>(&ok, "b"),
        Err(Reject::ForeignRun { .. })
    ));
    let v2 = String::from_utf8(ok.clone())
        .unwrap()
        .replace("\"v\":2", "\"v\":3");
    let e = decode::<ControlMsg>(v2.as_bytes(), "a").unwrap_err();
    assert_eq!(e, Reject::Version { theirs: 3 });
    assert!(e.to_string().contains("version 3") && e.to_string().contains("speaks 2"));
    // Right envelope, wrong shape.
    let bad = br#"{"v":2,"run":"a","kind":"step","k":"three","t":0}"#;
    assert!(matches!(
        decode::<ControlMsg>(bad, "a"),
        Err(Reject::Malformed(_))
    ));
    // NaN cannot travel: JSON has no NaN, so a NaN thrust arrives as null and is refused.
    let nan = String::from_utf8(encode(&control(1, [f64::NAN, 1.0, 1.0, 1.0])).unwrap()).unwrap();
    assert!(nan.contains("null"));
    assert!(matches!(
        decode::<ControlMsg>(nan.as_bytes(), "a"),
        Err(Reject::Malformed(_))
    ));
}

#[test]
fn a_message_without_the_session_nonce_is_a_strangers() {
    let ok = encode(&control(1, [1.0; 4])).unwrap();
    assert!(decode_in::<ControlMsg>(&ok, "a", "n").is_ok());
    let e = decode_in::<ControlMsg>(&ok, "a", "other").unwrap_err();
    assert_eq!(e, Reject::Stranger { run: "a".into() });
    // An end without any nonce (what a version-1 sender or a naive stranger writes).
    let bare = br#"{"v":2,"run":"a","kind":"end","k":5,"t":0.005}"#;
    let e = decode_in::<ReferenceMsg>(bare, "a", "n").unwrap_err();
    let mut counts = Rejected::default();
    counts.count(&e);
    assert_eq!((counts.foreign_run, counts.total()), (1, 1));
    assert_ne!(new_nonce(), new_nonce());
    assert_eq!(new_nonce().len(), 16);
}

#[test]
fn run_ids_are_single_key_chunks() {
    assert!(check_run_id("run-1.a_b").is_ok());
    for bad in ["", "a/b", "a*", "$x", "a b", "#"] {
        assert!(check_run_id(bad).is_err(), "{bad}");
    }
    let k = Keys::new("r1");
    assert_eq!(k.alive(Role::Controller), "pida/r1/alive/controller");
    assert_eq!(k.control, "pida/r1/u");
}

#[test]
fn a_setup_carries_its_estimator_by_name_and_refuses_an_unknown_one() {
    let sc = scenario::Scenario::load("step").unwrap();
    let gains = controller::ControllerGains::shipped(controller::ControllerKind::Pida);
    let setup = Setup::new(&sc, &gains, 3, component::EstimatorKind::GfParams);
    setup.validate().unwrap();
    let json = serde_json::to_string(&setup).unwrap();
    assert!(json.contains(r#""estimator":"gf-params""#), "{json}");
    let back: Setup = serde_json::from_str(&json).unwrap();
    assert_eq!(back.estimator, component::EstimatorKind::GfParams);
    let forged = json.replace(r#""estimator":"gf-params""#, r#""estimator":"magic""#);
    let err = serde_json::from_str::<Setup>(&forged).unwrap_err().to_string();
    assert!(err.contains("unknown estimator `magic`"), "{err}");
}

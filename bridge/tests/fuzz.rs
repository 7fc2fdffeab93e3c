//! Property tests of every parser that reads outside input: `protocol::decode` for the message of
//! every key (arbitrary bytes, mangled valid messages, arbitrary JSON in a valid envelope), the
//! scenario and gains TOML parsers (mangled shipped files), `Setup::validate` on mangled welcomes, and
//! the recording reader (mangled recordings). Each must answer Ok or a refusal, never panic, and what
//! it accepts must be valid (re-encoded messages decode to the same value; accepted scenarios and
//! gains pass their validation; accepted scenarios respect the step limit).
//! Cases per property: `PROPTEST_CASES` (default 4,096; the recordings a quarter of that).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use bridge::protocol::{
    ControlMsg, EpisodeReply, EpisodeRequest, EstimateMsg, HasEnvelope, Join, MeasurementMsg, ParamsReply,
    ParamsRequest, ReferenceMsg, TelemetryMsg, Welcome, decode, encode, encode_step,
};
use controller::{ControllerGains, PidaGains};
use proptest::prelude::*;
use scenario::Scenario;
use serde::Serialize;
use serde::de::DeserializeOwned;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(4096),
        ..ProptestConfig::default()
    }
}

/// One edit of a byte string.
#[derive(Debug, Clone)]
enum Edit {
    Set(usize, u8),
    Delete(usize),
    Insert(usize, u8),
    Truncate(usize),
}

/// Bytes that matter to JSON and TOML, and any byte.
fn byte() -> impl Strategy<Value = u8> {
    prop_oneof![
        proptest::sample::select(b"{}[]\":,.-+0123456789eEnulltrfasN=#'\n \\".to_vec()),
        any::<u8>(),
    ]
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    let e = prop_oneof![
        (any::<usize>(), byte()).prop_map(|(i, b)| Edit::Set(i, b)),
        any::<usize>().prop_map(Edit::Delete),
        (any::<usize>(), byte()).prop_map(|(i, b)| Edit::Insert(i, b)),
        any::<usize>().prop_map(Edit::Truncate),
    ];
    proptest::collection::vec(e, 1..8)
}

fn mangle(bytes: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut v = bytes.to_vec();
    for e in edits {
        let n = v.len().max(1);
        match *e {
            Edit::Set(i, b) if !v.is_empty() => v[i % n] = b,
            Edit::Delete(i) if !v.is_empty() => {
                v.remove(i % n);
            }
            Edit::Insert(i, b) => v.insert(i % (v.len() + 1), b),
            Edit::Truncate(i) => v.truncate(i % (v.len() + 1)),
            _ => {}
        }
    }
    v
}

fn setup() -> bridge::Setup {
    let sc = Scenario::load("step").unwrap();
    bridge::Setup::new(&sc, &PidaGains::paper().into(), 7, sim::EstimatorKind::Gf)
}

/// One valid message of every key, as on the wire.
fn samples() -> Vec<(&'static str, Vec<u8>)> {
    let st = setup();
    let sp = st.scenario.reference.setpoint(2.0, &st.scenario.initial);
    let mut r = ReferenceMsg::bare("run", "n0nce", bridge::protocol::Kind::Step, 3, 0.003);
    r.setpoint = Some(sp);
    let mut y = MeasurementMsg::bare("run", "n0nce", bridge::protocol::Kind::Step, 3, 0.003);
    y.measurement = Some(plant::Measurement {
        attitude: Some([0.1, -0.2, 0.3]),
        rates: None,
        altitude: Some(50.0),
        position: Some([1.0, 2.0, -50.0]),
        taken: Some(0.002),
    });
    y.applied_thrust = Some([1.9; 4]);
    let mut x = EstimateMsg::bare("run", "n0nce", bridge::protocol::Kind::Step, 3, 0.003);
    x.estimate = Some([0.5; 12]);
    x.sigma = Some([0.01; 12]);
    x.health = Some(component::Health::Consistent);
    let mut u = ControlMsg::bare("run", "n0nce", bridge::protocol::Kind::Step, 3, 0.003);
    u.thrust = Some([1.9, 2.0, 1.95, 2.01]);
    u.command = Some(sim::CommandRecord {
        wrench: [0.01, -0.02, 0.0, 7.8],
        attitude_ref: [0.0; 3],
        saturated: true,
    });
    let welcome = Welcome {
        v: bridge::VERSION,
        run: "run".into(),
        role: bridge::Role::Controller,
        nonce: "n0nce".into(),
        encoding: bridge::protocol::Encoding::Binary,
        setup: st,
        handover: None,
    };
    let e = |b: Result<Vec<u8>, serde_json::Error>| b.unwrap();
    let bin = bridge::protocol::Encoding::Binary;
    let mut u_err = u.clone();
    u_err.error = Some("non-finite value in u_3 (thrust 0 = NaN)".into());
    x.parameters = Some([0.8, 0.01]);
    vec![
        ("r-binary", encode_step(&r, bin).unwrap()),
        ("y-binary", encode_step(&y, bin).unwrap()),
        ("xhat-binary", encode_step(&x, bin).unwrap()),
        ("u-binary", encode_step(&u, bin).unwrap()),
        ("u-error-binary", encode_step(&u_err, bin).unwrap()),
        ("r", e(encode(&r))),
        ("y", e(encode(&y))),
        ("xhat", e(encode(&x))),
        ("u", e(encode(&u))),
        ("welcome", e(encode(&welcome))),
        (
            "join",
            br#"{"v":2,"run":"run","role":"estimator","name":"a"}"#.to_vec(),
        ),
        (
            "telemetry",
            br#"{"v":2,"run":"run","nonce":"n0nce","kind":"step","k":1,"t":0.001,"truth":[0,0,0,0,0,0,0,0,0,0,0,0],"saturated":true,"episode":3}"#.to_vec(),
        ),
        (
            "params",
            br#"{"v":2,"run":"run","nonce":"n0nce","op":"set","values":{"roll.kp":98.5}}"#.to_vec(),
        ),
        (
            "params-reply",
            br#"{"v":2,"run":"run","params":[{"name":"roll.kp","value":1.0,"lo":0.0,"hi":2.0}]}"#.to_vec(),
        ),
        (
            "episode",
            br#"{"v":2,"run":"run","nonce":"n0nce","op":"run","episode":4}"#.to_vec(),
        ),
        (
            "episode-reply",
            br#"{"v":2,"run":"run","episode":4,"samples":3001,"status":"completed"}"#.to_vec(),
        ),
    ]
}

/// Decodes as `T`; what is accepted re-encodes to a message that decodes to the same value.
fn round_trip<T>(bytes: &[u8]) -> bool
where
    T: DeserializeOwned + Serialize + HasEnvelope + PartialEq + std::fmt::Debug,
{
    match decode::<T>(bytes, "run") {
        Ok(m) => {
            // A value with a non-finite float cannot be encoded (JSON has no NaN): refused, not sent.
            if let Ok(again) = encode(&m) {
                let back: T = decode(&again, "run").unwrap();
                assert_eq!(back, m);
            }
            true
        }
        Err(_) => false,
    }
}

/// A step message accepted from either encoding re-encodes in the binary one to the same value.
fn step_round_trip<T>(bytes: &[u8])
where
    T: DeserializeOwned + Serialize + HasEnvelope + bridge::binary::Binary + PartialEq + std::fmt::Debug,
{
    if round_trip::<T>(bytes) {
        let m: T = decode(bytes, "run").unwrap();
        if let Ok(again) = encode_step(&m, bridge::protocol::Encoding::Binary) {
            assert_eq!(decode::<T>(&again, "run").unwrap(), m);
        }
    }
}

/// What an accepted scenario and gains must be good for, checked by using them rather than by the
/// validator that accepted them: the step count is what duration and period say, within the
/// bound; a plant built from the scenario, flown 20 steps of its reference by the gains' law, gets
/// finite commands and stays finite, or refuses a step saying why.
fn usable(sc: &Scenario, gains: &ControllerGains) -> Result<(), String> {
    let (h, d) = (sc.period, sc.duration);
    if !(h.is_finite() && h > 0.0 && d.is_finite() && d >= h) {
        return Err(format!("period {h}, duration {d}"));
    }
    if sc.steps() > scenario::MAX_STEPS || sc.steps() != (d / h).round() as u64 {
        return Err(format!("{} steps for {d} s at {h} s", sc.steps()));
    }
    let mut plant = plant::Plant::new(sc.plant_params(), sc.initial_state(), 1).map_err(|e| e.to_string())?;
    let mut law = controller::FlightController::new(gains, &sc.model_params(), true);
    for k in 0..20 {
        let t = k as f64 * h;
        let sp = sc.reference.setpoint(t, &sc.initial);
        let cmd = law.step(&sp, plant.state(), h);
        if !cmd.thrust.iter().all(|f| f.is_finite()) {
            return Err(format!("step {k}: thrust {:?}", cmd.thrust));
        }
        // A step the plant refuses (a 10 s control period lets the vehicle pitch through 90°) is
        // its designed answer, a named error with nothing changed: valid, not silently wrong.
        let refused = plant.step(cmd.thrust, h).err();
        if !plant.state().x.iter().all(|v| v.is_finite()) {
            return Err(format!("step {k}: state {:?}", plant.state().x));
        }
        if let Some(e) = refused {
            return if e.to_string().is_empty() {
                Err(format!("step {k}: refused without a reason"))
            } else {
                Ok(())
            };
        }
    }
    Ok(())
}

/// Every key's parser on `bytes`; a Welcome that decodes has a setup that validates or is refused
/// with a reason, and a setup that validates can be flown.
fn every_parser(bytes: &[u8]) {
    step_round_trip::<ReferenceMsg>(bytes);
    step_round_trip::<MeasurementMsg>(bytes);
    step_round_trip::<EstimateMsg>(bytes);
    step_round_trip::<ControlMsg>(bytes);
    round_trip::<TelemetryMsg>(bytes);
    round_trip::<Join>(bytes);
    round_trip::<ParamsRequest>(bytes);
    round_trip::<ParamsReply>(bytes);
    round_trip::<EpisodeRequest>(bytes);
    round_trip::<EpisodeReply>(bytes);
    if let Ok(w) = decode::<Welcome>(bytes, "run") {
        match w.setup.validate() {
            Ok(()) => {
                if let Err(e) = usable(&w.setup.scenario, &w.setup.gains) {
                    panic!("a Welcome's setup validated but cannot be flown: {e}");
                }
            }
            Err(e) => assert!(!e.is_empty(), "a refusal without a reason"),
        }
    }
    let _ = bridge::protocol::decode_in::<ControlMsg>(bytes, "run", "n0nce");
    let _ = bridge::protocol::decode_in::<MeasurementMsg>(bytes, "run", "n0nce");
}

fn json_value() -> impl Strategy<Value = serde_json::Value> {
    let leaf = prop_oneof![
        Just(serde_json::Value::Null),
        any::<bool>().prop_map(serde_json::Value::Bool),
        any::<i64>().prop_map(|i| serde_json::json!(i)),
        any::<f64>().prop_map(|f| serde_json::json!(f)),
        "[a-z]{0,6}".prop_map(serde_json::Value::String),
    ];
    leaf.prop_recursive(4, 32, 6, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..6).prop_map(serde_json::Value::Array),
            proptest::collection::btree_map(
                proptest::sample::select(vec![
                    "kind",
                    "k",
                    "t",
                    "setpoint",
                    "measurement",
                    "estimate",
                    "thrust",
                    "command",
                    "attitude",
                    "rates",
                    "altitude",
                    "position",
                    "applied_thrust",
                    "error",
                    "op",
                    "values",
                    "episode",
                    "samples",
                    "status",
                    "setup",
                    "role",
                    "name",
                    "nonce",
                ])
                .prop_map(str::to_owned),
                inner,
                0..6
            )
            .prop_map(|m| serde_json::Value::Object(m.into_iter().collect())),
        ]
    })
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn arbitrary_bytes_never_panic_a_decoder(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        every_parser(&bytes);
    }

    #[test]
    fn arbitrary_binary_bodies_never_panic_a_decoder(
        tag in proptest::sample::select(vec![b'r', b'y', b'x', b'u', b'z']),
        body in proptest::collection::vec(any::<u8>(), 0..256),
    ) {
        let mut bytes = vec![bridge::binary::MAGIC, tag];
        bytes.extend(body);
        every_parser(&bytes);
    }

    #[test]
    fn mangled_messages_of_every_key_never_panic_and_what_decodes_round_trips(
        which in 0usize..64, e in edits()
    ) {
        let all = samples();
        let (_, good) = &all[which % all.len()];
        every_parser(&mangle(good, &e));
    }

    #[test]
    fn arbitrary_json_in_a_valid_envelope_never_panics(fields in json_value()) {
        let mut msg = serde_json::json!({"v": 2, "run": "run", "nonce": "n0nce"});
        if let (Some(m), serde_json::Value::Object(extra)) = (msg.as_object_mut(), fields) {
            m.extend(extra);
        }
        every_parser(&serde_json::to_vec(&msg).unwrap());
    }

    #[test]
    fn mangled_scenario_files_are_refused_or_valid(which in 0usize..4, e in edits()) {
        let (name, text) = scenario::BUILTIN[which];
        let bad = String::from_utf8_lossy(&mangle(text.as_bytes(), &e)).into_owned();
        if let Ok(sc) = Scenario::from_toml_str(&bad, name) {
            let flown = usable(&sc, &ControllerGains::Pida(PidaGains::paper()));
            prop_assert!(flown.is_ok(), "accepted but not usable: {:?}\n{}", flown, bad);
        }
    }

    #[test]
    fn mangled_gains_files_are_refused_or_valid(which in 0usize..6, e in edits()) {
        let texts = [
            controller::lineup::PIDA_TUNED_GAINS,
            controller::lineup::CASCADE_GAINS,
            controller::lineup::SE3_GAINS,
            controller::lineup::CASCADE_TUNED_GAINS,
            controller::lineup::SE3_TUNED_GAINS,
            include_str!("../../gains/paper.toml"),
        ];
        let bad = String::from_utf8_lossy(&mangle(texts[which].as_bytes(), &e)).into_owned();
        if let Ok(g) = ControllerGains::from_toml_str(&bad, "fuzz") {
            let hover = Scenario::load("hover").unwrap();
            let flown = usable(&hover, &g);
            prop_assert!(flown.is_ok(), "accepted but not usable: {:?}\n{}", flown, bad);
        }
    }
}

/// A small valid recording, as bytes.
fn recording() -> Vec<u8> {
    let dir = std::env::temp_dir().join(format!("pida-fuzz-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("base.pidarec");
    let header = bridge::record::Header {
        format: "pidarec".into(),
        version: bridge::record::FORMAT_VERSION,
        protocol: bridge::VERSION,
        run: "run".into(),
        fmu_guid: "{g}".into(),
        setup: setup(),
    };
    let mut rec = bridge::record::Recorder::create(&path, &header).unwrap();
    use bridge::protocol::Channel;
    let channels = [
        Channel::Reference,
        Channel::Measurement,
        Channel::Estimate,
        Channel::Control,
    ];
    for (channel, (_, bytes)) in channels.into_iter().zip(samples()) {
        rec.message(3, channel, &bytes);
    }
    rec.finish(
        &bridge::record::End {
            samples: 4,
            status: "completed".into(),
            handovers: Vec::new(),
        },
        true,
    )
    .unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(
        bridge::record::Recording::load(&path).is_ok(),
        "the base recording must load"
    );
    bytes
}

proptest! {
    #![proptest_config(ProptestConfig { cases: config().cases / 4, ..config() })]

    #[test]
    fn mangled_recordings_are_refused_or_read(e in edits()) {
        static BASE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
        let base = BASE.get_or_init(recording);
        let dir = std::env::temp_dir().join(format!("pida-fuzz-rec-{}", std::process::id()));
        let path = dir.join(format!("case-{:?}.pidarec", std::thread::current().id()));
        std::fs::write(&path, mangle(base, &e)).unwrap();
        let _ = bridge::record::Recording::load(&path);
    }
}

//! The sensor model's missing-measurement and latency parameters through the C ABI: exposed in the
//! model description, refused out of range by fmi2SetReal / fmi2SetInteger with fmi2Error and a log
//! line naming the parameter (nothing set), refused in combination at initialisation, and in effect
//! once set (the FMU's outputs are the delayed samples of the native plant).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::path::PathBuf;
use std::sync::OnceLock;

use fmu_host::Fmu;
use plant::{Measurement, Params, Plant, State, hover_trim};

fn fmu() -> &'static Fmu {
    static FMU: OnceLock<Fmu> = OnceLock::new();
    FMU.get_or_init(|| {
        let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
        let dir: PathBuf = std::env::temp_dir().join(format!("pida-fmu-sensors-{}", std::process::id()));
        fmu_host::package::write_dir(&lib, &dir).unwrap();
        Fmu::open(&dir).unwrap()
    })
}

const NEW: [&str; 6] = [
    "param.dropout_attitude",
    "param.dropout_rates",
    "param.dropout_altitude",
    "param.dropout_position",
    "param.dropout_burst_length",
    "param.latency_periods",
];

#[test]
fn the_model_description_declares_every_sensor_parameter() {
    let xml = std::fs::read_to_string(fmu().dir().join("modelDescription.xml")).unwrap();
    for name in NEW {
        assert!(
            xml.contains(&format!("name=\"{name}\"")),
            "{name} missing from modelDescription.xml"
        );
    }
    assert!(
        !xml.contains("dropout_probability"),
        "the old single dropout parameter is gone"
    );
}

#[test]
fn out_of_range_values_are_refused_with_the_parameters_name_and_nothing_is_set() {
    let real_cases: [(&str, f64); 5] = [
        ("param.dropout_attitude", 1.0),
        ("param.dropout_rates", -0.1),
        ("param.dropout_altitude", 1.5),
        ("param.dropout_position", 7.0),
        ("param.dropout_burst_length", 0.5),
    ];
    for (name, value) in real_cases {
        let mut inst = fmu().instantiate("refuse").unwrap();
        let vr = fmu().vr(name).unwrap();
        let mut before = [0.0];
        let err = inst.initialize(0.0, None, |i| {
            i.get_real(&[vr], &mut before)?;
            i.set_real(&[vr], &[value]).map(|_| ())
        });
        assert!(err.is_err(), "{name} = {value} was accepted");
        let mut after = [0.0];
        inst.get_real(&[vr], &mut after).unwrap();
        assert_eq!(after, before, "{name}: a refused value must change nothing");
        let field = name.trim_start_matches("param.");
        assert!(
            inst.log_lines()
                .iter()
                .any(|l| l.contains(field) && l.contains("fmi2SetReal")),
            "{name}: no log line names it: {:?}",
            inst.log_lines()
        );
    }
    for value in [-1, -100, 100_001] {
        let mut inst = fmu().instantiate("refuse-latency").unwrap();
        let vr = fmu().vr("param.latency_periods").unwrap();
        let err = inst.initialize(0.0, None, |i| i.set_integer(&[vr], &[value]));
        assert!(err.is_err(), "latency {value} was accepted");
        assert!(
            inst.log_lines().iter().any(|l| l.contains("latency_periods")),
            "latency {value}: {:?}",
            inst.log_lines()
        );
    }
    // Each value fine on its own, impossible together: 60 % missing needs bursts of 1.5 samples.
    let mut inst = fmu().instantiate("refuse-combination").unwrap();
    let vr = fmu().vr("param.dropout_attitude").unwrap();
    let err = inst.initialize(0.0, None, |i| i.set_real(&[vr], &[0.6]).map(|_| ()));
    assert!(err.is_err(), "0.6 with bursts of 1 was accepted");
    assert!(
        inst.log_lines()
            .iter()
            .any(|l| l.contains("dropout_attitude") && l.contains("dropout_burst_length")),
        "{:?}",
        inst.log_lines()
    );
}

#[test]
fn the_fmu_delivers_the_delayed_samples_with_the_bursts_of_the_native_plant() {
    let mut params = Params {
        dropout_burst_length: 4.0,
        latency_periods: 7,
        ..Params::default()
    };
    params.dropout_attitude = 0.2;
    params.dropout_rates = 0.1;
    params.dropout_altitude = 0.3;
    params.dropout_position = 0.0;
    let mut plant = Plant::new(params.clone(), State::hover(0.0, 0.0, 50.0, 0.0), 1).unwrap();
    let first = plant.measure();
    assert_eq!(first.validity(), [false; 4], "nothing has arrived at t = 0");
    let mut inst = fmu().instantiate("delayed").unwrap();
    let names = NEW.map(|n| fmu().vr(n).unwrap());
    inst.initialize(0.0, None, |i| {
        i.set_real(&names[..5], &[0.2, 0.1, 0.3, 0.0, 4.0])?;
        i.set_integer(&names[5..], &[7])
    })
    .unwrap();
    let valid = [
        "meas.attitude_valid",
        "meas.rates_valid",
        "meas.altitude_valid",
        "meas.position_valid",
    ]
    .map(|n| fmu().vr(n).unwrap());
    let meas = ["meas.phi", "meas.p", "meas.altitude", "meas.x"].map(|n| fmu().vr(n).unwrap());
    assert_eq!(inst.get_booleans(&valid).unwrap(), [false; 4]);
    let f = ["F1", "F2", "F3", "F4"].map(|n| fmu().vr(n).unwrap());
    let trim = hover_trim(&params);
    let u = [trim[0] + 0.05, trim[1] - 0.05, trim[2] - 0.05, trim[3] + 0.05];
    let mut t = 0.0;
    let mut missing = [0usize; 4];
    for k in 0..5_000 {
        inst.set_real(&f, &u).unwrap();
        inst.do_step(t, 1e-3).unwrap();
        t += 1e-3;
        plant.step(u, 1e-3).unwrap();
        let m: Measurement = plant.measure();
        let flags = inst.get_booleans(&valid).unwrap();
        assert_eq!(flags, m.validity(), "step {k}");
        let mut got = [0.0; 4];
        inst.get_real(&meas, &mut got).unwrap();
        for (g, (value, want)) in got
            .iter()
            .zip([
                m.attitude.map(|a| a[0]),
                m.rates.map(|r| r[0]),
                m.altitude,
                m.position.map(|p| p[0]),
            ])
            .enumerate()
        {
            match want {
                Some(w) => assert_eq!(value.to_bits(), w.to_bits(), "step {k} group {g}"),
                None => missing[g] += 1,
            }
        }
    }
    // Each group dropped about as often as configured (loose: this is the plumbing, the
    // statistics are tested on the plant).
    for (g, p) in [0.2, 0.1, 0.3, 0.0].into_iter().enumerate() {
        let frac = (missing[g] as f64 - 7.0) / 5_000.0;
        assert!(
            (frac - p).abs() < 0.1,
            "group {g}: {frac} missing, configured {p}"
        );
    }
}

//! The FMU through the C ABI, driven by our host: bit-identity with the native plant, the standard's
//! state machine, Instantiate's checks, FMU state, instances and threads, non-finite inputs.
//!
//! One test binary, by concern: this file the shared helpers and the bit-identity run; `calls` the
//! state machine and its refusals; `description` what the FMU declares and exports; `air` the seed,
//! wind and airframe parameters.

#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod air;
mod calls;
mod description;

use std::path::PathBuf;
use std::sync::OnceLock;

use fmu::sys::*;
use fmu_host::{Fmu, Instance};
use plant::{Params, Plant, State};

/// The FMU unpacked once per test process.
fn fmu() -> &'static Fmu {
    static FMU: OnceLock<Fmu> = OnceLock::new();
    FMU.get_or_init(|| {
        let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
        let dir: PathBuf = std::env::temp_dir().join(format!("pida-fmu-test-{}", std::process::id()));
        fmu_host::package::write_dir(&lib, &dir).unwrap();
        Fmu::open(&dir).unwrap()
    })
}

const OUTPUTS: [&str; 27] = [
    "x",
    "y",
    "z",
    "u",
    "v",
    "w",
    "phi",
    "theta",
    "psi",
    "p",
    "q",
    "r",
    "altitude",
    "meas.phi",
    "meas.theta",
    "meas.psi",
    "meas.p",
    "meas.q",
    "meas.r",
    "meas.altitude",
    "meas.x",
    "meas.y",
    "meas.z",
    "applied.F1",
    "applied.F2",
    "applied.F3",
    "applied.F4",
];

fn vrs(names: &[&str]) -> Vec<u32> {
    names.iter().map(|n| fmu().vr(n).unwrap()).collect()
}

/// A time-varying thrust profile that moves every state.
fn thrust_at(k: usize) -> [f64; 4] {
    let t = k as f64 * 1e-3;
    let h = 1.962;
    [
        h + 0.02 * (t * 1.3).sin(),
        h + 0.03 * (t * 0.7).cos(),
        h - 0.01 * t.sin(),
        h + 0.015 * (t * 2.1).sin(),
    ]
}

fn native_outputs(plant: &Plant, meas: &[f64; 10]) -> Vec<f64> {
    let s = plant.state();
    let mut v: Vec<f64> = s.x.iter().copied().collect();
    v.push(s.altitude());
    v.extend_from_slice(meas);
    v.extend_from_slice(&plant.applied_thrust());
    v
}

/// Which sensor groups delivered this sample (attitude, rates, altitude, position): the FMU's
/// `meas.*_valid` outputs.
fn validity(m: &plant::Measurement) -> [bool; 4] {
    [
        m.attitude.is_some(),
        m.rates.is_some(),
        m.altitude.is_some(),
        m.position.is_some(),
    ]
}

fn store(meas: &mut [f64; 10], m: &plant::Measurement) {
    if let Some(a) = m.attitude {
        meas[0..3].copy_from_slice(&a);
    }
    if let Some(r) = m.rates {
        meas[3..6].copy_from_slice(&r);
    }
    if let Some(h) = m.altitude {
        meas[6] = h;
    }
    if let Some(p) = m.position {
        meas[7..10].copy_from_slice(&p);
    }
}

fn started(name: &str) -> Instance<'static> {
    let mut inst = fmu().instantiate(name).unwrap();
    inst.initialize(0.0, None, |i| {
        // Dropout in bursts and a latency, so the held-value logic and the samples in flight are
        // exercised too.
        i.set_real(
            &vrs(&[
                "param.dropout_attitude",
                "param.dropout_rates",
                "param.dropout_altitude",
                "param.dropout_position",
                "param.dropout_burst_length",
            ]),
            &[0.05, 0.05, 0.05, 0.05, 3.0],
        )?;
        i.set_integer(&vrs(&["param.latency_periods"]), &[2]).map(|_| ())
    })
    .unwrap();
    inst
}

#[test]
fn sixty_seconds_through_the_c_abi_match_the_native_plant_bit_for_bit() {
    let mut params = Params {
        dropout_burst_length: 3.0,
        latency_periods: 2,
        ..Params::default()
    };
    params.set_dropout(0.05);
    let mut plant = Plant::new(params, State::hover(0.0, 0.0, 50.0, 0.0), 1).unwrap();
    // Before a sample arrives (the latency) the FMU's sensor outputs hold their initial reading.
    let mut meas = [0.0; 10];
    plant::Measurement::noiseless(plant.state()).store_into(&mut meas);
    store(&mut meas, &plant.measure());
    let mut inst = started("bit-identity");
    let (out_vrs, in_vrs) = (vrs(&OUTPUTS), vrs(&["F1", "F2", "F3", "F4"]));
    let valid_vrs = vrs(&[
        "meas.attitude_valid",
        "meas.rates_valid",
        "meas.altitude_valid",
        "meas.position_valid",
    ]);
    let mut got = vec![0.0; OUTPUTS.len()];
    let mut t = 0.0;
    let mut dropped = 0usize;
    // Every step, every real output and every validity flag.
    for k in 0..60_000 {
        let u = thrust_at(k);
        inst.set_real(&in_vrs, &u).unwrap();
        assert_eq!(inst.do_step(t, 1e-3).unwrap(), fmi2OK, "step {k}");
        plant.step(u, 1e-3).unwrap();
        let m = plant.measure();
        store(&mut meas, &m);
        t += 1e-3;
        inst.get_real(&out_vrs, &mut got).unwrap();
        let want = native_outputs(&plant, &meas);
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(
                g.to_bits(),
                w.to_bits(),
                "step {k}: {} is {g}, native {w}",
                OUTPUTS[i]
            );
        }
        let flags = inst.get_boolean(&valid_vrs).unwrap();
        assert_eq!(flags, validity(&m), "step {k}: validity flags");
        dropped += flags.iter().filter(|v| !**v).count();
    }
    // 5 % dropout per group over 60,000 samples: the flags really were exercised both ways.
    assert!((8_000..16_000).contains(&dropped), "{dropped} groups dropped");
}

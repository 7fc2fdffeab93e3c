//! The Model Exchange interface through our host: the directional derivatives against central
//! differences of the FMU's own fmi2GetDerivatives and against the plant's central-difference
//! Jacobian (what `pida stability` linearises with), at hover and at a tilted spinning state;
//! time events at the disturbance holds and the sensor samples; the refusals the standard asks for.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use std::path::PathBuf;
use std::sync::OnceLock;

use fmu_host::{Fmu, HostVar, Instance};

mod common;
use plant::{Params, State, hover_trim};

fn fmu() -> &'static Fmu {
    static FMU: OnceLock<Fmu> = OnceLock::new();
    FMU.get_or_init(|| {
        let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
        let dir: PathBuf = std::env::temp_dir().join(format!("pida-fmu-me-test-{}", std::process::id()));
        fmu_host::package::write_dir(&lib, &dir).unwrap();
        Fmu::open(&dir).unwrap()
    })
}

const STATES: [&str; 12] = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"];
const INITIAL: [&str; 12] = [
    "initial.north",
    "initial.east",
    "initial.altitude",
    "initial.phi",
    "initial.theta",
    "initial.psi",
    "initial.u",
    "initial.v",
    "initial.w",
    "initial.p",
    "initial.q",
    "initial.r",
];

fn vrs(names: &[&str]) -> Vec<u32> {
    names.iter().map(|n| fmu().vr(n).unwrap()).collect()
}

/// An ME instance initialised at `x` (as the state vector: z down) with thrusts `f`, in
/// continuous-time mode.
fn at(x: &[f64; 12], f: &[f64; 4]) -> Instance<'static> {
    let mut inst = fmu().instantiate_me("me").unwrap();
    let mut initial = *x;
    initial[2] = -x[2]; // initial.altitude is h = -z
    // initial.* is north, east, altitude, φ, θ, ψ, u, v, w, p, q, r; the state x, y, z, u, v, w, φ, θ, ψ, …
    let order = [0, 1, 2, 6, 7, 8, 3, 4, 5, 9, 10, 11];
    let values: Vec<f64> = order.iter().map(|i| initial[*i]).collect();
    inst.initialize(0.0, None, |i| {
        i.set_real(&vrs(&INITIAL), &values)?;
        i.set_real(&vrs(&["F1", "F2", "F3", "F4"]), f).map(|_| ())
    })
    .unwrap();
    inst.event_iteration().unwrap();
    inst.enter_continuous_time_mode().unwrap();
    let mut got = [0.0; 12];
    inst.get_continuous_states(&mut got).unwrap();
    assert_eq!(&got, x, "the states start where the parameters put them");
    inst
}

fn tilted_spinning() -> [f64; 12] {
    [3.0, -2.0, -40.0, 1.5, -0.8, 0.4, 0.35, -0.25, 0.7, 0.9, -0.6, 1.4]
}

/// The Jacobians from directional derivatives with unit seeds, one column per known.
fn by_directional_derivatives(inst: &Instance<'_>) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let der: Vec<u32> = STATES
        .iter()
        .map(|s| fmu().vr(&format!("der({s})")).unwrap())
        .collect();
    let column = |known: u32| inst.directional_derivative(&der, &[known], &[1.0]).unwrap();
    let a = vrs(&STATES).into_iter().map(column).collect();
    let b = vrs(&["F1", "F2", "F3", "F4"]).into_iter().map(column).collect();
    (a, b)
}

/// Central differences of the FMU's own derivatives, moving its states and inputs.
fn by_differences(inst: &mut Instance<'_>, x: &[f64; 12], f: &[f64; 4]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let inputs = vrs(&["F1", "F2", "F3", "F4"]);
    let eval = |inst: &mut Instance<'_>, x: &[f64; 12], f: &[f64; 4]| {
        inst.set_continuous_states(x).unwrap();
        inst.set_real(&inputs, f).unwrap();
        let mut dx = [0.0; 12];
        inst.get_derivatives(&mut dx).unwrap();
        dx
    };
    let mut a = Vec::new();
    for j in 0..12 {
        let d = 1e-5 * x[j].abs().max(1.0);
        let (mut xp, mut xm) = (*x, *x);
        xp[j] += d;
        xm[j] -= d;
        let (p, m) = (eval(inst, &xp, f), eval(inst, &xm, f));
        a.push((0..12).map(|i| (p[i] - m[i]) / (2.0 * d)).collect());
    }
    let mut b = Vec::new();
    for j in 0..4 {
        let d = 1e-5 * f[j].abs().max(1.0);
        let (mut fp, mut fm) = (*f, *f);
        fp[j] += d;
        fm[j] -= d;
        let (p, m) = (eval(inst, x, &fp), eval(inst, x, &fm));
        b.push((0..12).map(|i| (p[i] - m[i]) / (2.0 * d)).collect());
    }
    eval(inst, x, f);
    (a, b)
}

/// Column by column, within 1e-6 of the larger of 1 and the column's scale.
fn agree(what: &str, got: &[Vec<f64>], want: &[Vec<f64>]) {
    for (j, (g, w)) in got.iter().zip(want).enumerate() {
        let scale = w.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        for (i, (g, w)) in g.iter().zip(w).enumerate() {
            assert!((g - w).abs() <= 1e-6 * scale, "{what}[{i},{j}]: {g} vs {w}");
        }
    }
}

#[test]
fn directional_derivatives_equal_differences_and_the_plants_jacobian() {
    let params = Params::default();
    let trim = hover_trim(&params);
    let hover = State::hover(0.0, 0.0, 50.0, 0.0).x;
    let points = [
        ("hover", <[f64; 12]>::try_from(hover.as_slice()).unwrap(), trim),
        (
            "tilted spinning",
            tilted_spinning(),
            [trim[0] * 1.1, trim[1] * 0.9, trim[2] * 1.05, trim[3] * 0.97],
        ),
    ];
    for (name, x, f) in points {
        let mut inst = at(&x, &f);
        let (a, b) = by_directional_derivatives(&inst);
        let (na, nb) = by_differences(&mut inst, &x, &f);
        agree(&format!("{name}: A vs the FMU's differences"), &a, &na);
        agree(&format!("{name}: B vs the FMU's differences"), &b, &nb);
        let mut s = State::hover(0.0, 0.0, 0.0, 0.0);
        s.x.copy_from_slice(&x);
        let (_, pb) = plant::jacobians(&params, &s, &f).unwrap();
        let cols = |m: &dyn Fn(usize, usize) -> f64, n: usize| -> Vec<Vec<f64>> {
            (0..n).map(|j| (0..12).map(|i| m(i, j)).collect()).collect()
        };
        // `pida stability`'s open loop (central differences of the plant).
        let open = sim::stability::open_loop(&params, &s, &f).unwrap();
        agree(
            &format!("{name}: A vs pida stability's open loop"),
            &a,
            &cols(&|i, j| open[(i, j)], 12),
        );
        agree(
            &format!("{name}: B vs plant::jacobians"),
            &b,
            &cols(&|i, j| pb[(i, j)], 4),
        );
        // A combination is the same combination of columns (the seeds are linear).
        let der: Vec<u32> = STATES
            .iter()
            .map(|s| fmu().vr(&format!("der({s})")).unwrap())
            .collect();
        let knowns = vrs(&["phi", "q", "F2"]);
        let mixed = inst
            .directional_derivative(&der, &knowns, &[0.5, -2.0, 3.0])
            .unwrap();
        for i in 0..12 {
            let want = 0.5 * a[6][i] - 2.0 * a[10][i] + 3.0 * b[1][i];
            assert!(
                (mixed[i] - want).abs() <= 1e-12 * want.abs().max(1.0),
                "mixed seed [{i}]"
            );
        }
        // Outputs: a state output is its state, the altitude is -z, an applied thrust its input.
        let outs = vrs(&["z", "altitude", "applied.F3"]);
        let d = inst
            .directional_derivative(&outs, &vrs(&["z", "F3"]), &[1.0, 10.0])
            .unwrap();
        assert_eq!(d, vec![1.0, -1.0, 10.0], "{name}");
    }
}

#[test]
fn time_events_fall_on_the_sensor_samples_and_the_disturbance_holds() {
    let mut inst = fmu().instantiate_me("events").unwrap();
    let period = fmu().vr("param.sample_period").unwrap();
    inst.initialize(0.0, None, |i| i.set_real(&[period], &[0.004]).map(|_| ()))
        .unwrap();
    // Sampling every 4 ms from 0; the disturbance (start 1 s, hold 10 ms) adds events from 1 s.
    assert_eq!(inst.event_iteration().unwrap(), Some(0.004));
    let mut events = Vec::new();
    let mut t = 0.0;
    let mut disturbance = Vec::new();
    let rd = fmu().vr("roll_disturbance").unwrap();
    while events.len() < 400 {
        let Some(next) = ({
            inst.enter_continuous_time_mode().unwrap();
            inst.set_time(t).unwrap();
            inst.enter_event_mode().unwrap();
            inst.event_iteration().unwrap()
        }) else {
            panic!("no next event")
        };
        assert!(next > t, "events move forward: {next} after {t}");
        t = next;
        events.push(t);
        inst.enter_continuous_time_mode().unwrap();
        inst.set_time(t).unwrap();
        inst.enter_event_mode().unwrap();
        let mut d = [0.0];
        inst.event_iteration().unwrap();
        inst.get_real(&[rd], &mut d).unwrap();
        disturbance.push((t, d[0]));
    }
    let before: Vec<f64> = events.iter().copied().filter(|t| *t < 1.0 - 1e-9).collect();
    assert_eq!(before.len(), 249, "every 4 ms up to 1 s");
    for (k, t) in before.iter().enumerate() {
        assert!((t - 0.004 * (k + 1) as f64).abs() < 1e-12, "sample {k} at {t}");
    }
    // From 1 s: the union of the 4 ms samples and the 10 ms holds, each time once.
    let after: Vec<f64> = events.iter().copied().filter(|t| *t >= 1.0 - 1e-9).collect();
    for w in after.windows(2) {
        let gap = w[1] - w[0];
        assert!(gap > 1e-6 && gap <= 0.004 + 1e-12, "gap {gap} after {}", w[0]);
    }
    for t in &after {
        let (s, h) = (t / 0.004, (t - 1.0) / 0.01);
        assert!(
            (s - s.round()).abs() < 1e-6 || (h - h.round()).abs() < 1e-6,
            "{t} is neither a sample nor a hold"
        );
    }
    // The disturbance is zero before 1 s, changes only at the holds, and is not constant after.
    assert!(
        disturbance
            .iter()
            .filter(|(t, _)| *t < 1.0 - 1e-9)
            .all(|(_, d)| *d == 0.0)
    );
    let held: Vec<(f64, f64)> = disturbance
        .iter()
        .copied()
        .filter(|(t, _)| *t >= 1.0 - 1e-9)
        .collect();
    for w in held.windows(2) {
        let h = (w[1].0 - 1.0) / 0.01;
        if (h - h.round()).abs() > 1e-6 {
            assert_eq!(w[0].1, w[1].1, "the disturbance changed off a hold at {}", w[1].0);
        }
    }
    assert!(
        held.iter().any(|(_, d)| *d != held[0].1),
        "the disturbance never changed"
    );
}

#[test]
fn bad_requests_are_refused_with_a_reason() {
    let params = Params::default();
    let trim = hover_trim(&params);
    let hover: [f64; 12] = State::hover(0.0, 0.0, 50.0, 0.0).x.as_slice().try_into().unwrap();
    let mut inst = at(&hover, &trim);
    let der = fmu().vr("der(p)").unwrap();
    let q = fmu().vr("q").unwrap();
    let cases: [(&[u32], &[u32], &str); 4] = [
        (&[9999], &[q], "unknown value reference 9999"),
        (&[fmu().vr("meas.phi").unwrap()], &[q], "discrete-time output"),
        (
            &[der],
            &[fmu().vr("param.mass").unwrap()],
            "not a continuous state or a Real input",
        ),
        (
            &[der],
            &[fmu().vr("disturbance_enabled").unwrap()],
            "not a continuous state or a Real input",
        ),
    ];
    for (unknowns, knowns, why) in cases {
        let e = inst
            .directional_derivative(unknowns, knowns, &vec![1.0; knowns.len()])
            .unwrap_err();
        assert!(e.to_string().contains(why), "{why}: {e}");
    }
    // A saturation corner has no derivative.
    let f = fmu().vr("F1").unwrap();
    inst.set_real(&[f], &[0.0]).unwrap();
    let e = inst.directional_derivative(&[der], &[q], &[1.0]).unwrap_err();
    assert!(e.to_string().contains("corner of the saturation"), "{e}");
    // States: the wrong count is an error, a non-finite or singular state is discarded and changes nothing.
    assert!(inst.set_continuous_states(&hover[..11]).is_err());
    let mut bad = hover;
    bad[3] = f64::NAN;
    assert_eq!(inst.set_continuous_states(&bad).unwrap(), fmu::sys::fmi2Discard);
    bad = hover;
    bad[7] = std::f64::consts::FRAC_PI_2;
    assert_eq!(inst.set_continuous_states(&bad).unwrap(), fmu::sys::fmi2Discard);
    let mut now = [0.0; 12];
    inst.get_continuous_states(&mut now).unwrap();
    assert_eq!(now, hover);
    // A discrete input is set in event mode only.
    let e = inst
        .set_boolean(&[fmu().vr("disturbance_enabled").unwrap()], &[false])
        .unwrap_err();
    assert!(e.to_string().contains("event mode"), "{e}");
    // The standard's state machine: before initialisation, derivatives are an illegal call.
    let fresh = fmu().instantiate_me("fresh").unwrap();
    let mut dx = [0.0; 12];
    let e = fresh.get_derivatives(&mut dx).unwrap_err();
    assert!(e.to_string().contains("illegal call sequence"), "{e}");
    let e = fresh.directional_derivative(&[der], &[q], &[1.0]).unwrap_err();
    assert!(e.to_string().contains("illegal call sequence"), "{e}");
    // A Co-Simulation instance offers neither the ME functions nor directional derivatives.
    let mut cs = fmu().instantiate("cs").unwrap();
    cs.initialize(0.0, None, |_| Ok(())).unwrap();
    let e = cs.get_derivatives(&mut dx).unwrap_err();
    assert!(e.to_string().contains("Model Exchange function"), "{e}");
    let e = cs.directional_derivative(&[der], &[q], &[1.0]).unwrap_err();
    assert!(e.to_string().contains("Co-Simulation"), "{e}");
    // An ME instance refuses Co-Simulation's step.
    let e = inst.do_step(0.0, 0.001).unwrap_err();
    assert!(e.to_string().contains("illegal call sequence"), "{e}");
}

/// FMPy (a host we did not write): its validation, its own ME simulation with CVode against the
/// Co-Simulation run, and the directional derivatives through its low-level ME API
/// (`tests/me_fmpy.py`). Fails, never skips, when the venv is missing.
#[test]
fn fmpy_validates_simulates_and_differentiates_the_model_exchange_interface() {
    let lib = fmu_host::package::built_library().unwrap();
    let archive = std::env::temp_dir().join(format!("pida-fmu-me-fmpy-{}.fmu", std::process::id()));
    fmu_host::package::write_fmu(&lib, &archive).unwrap();
    let text = common::run_script("me_fmpy.py", &[&archive]);
    let _ = std::fs::remove_file(&archive);
    for line in [
        "validate: ok",
        "simulate: ok",
        "directional derivatives at hover: ok",
        "directional derivatives at tilted spinning: ok",
    ] {
        assert!(text.contains(line), "{line} missing:\n{text}");
    }
    println!("{text}");
}

/// Motor lag and a battery need states a Model Exchange host does not integrate here, and Dryden
/// turbulence is sampled inside Co-Simulation steps: an ME instance refuses them at initialisation
/// (an error, not a silently different model); drag in a steady wind it takes.
#[test]
fn model_exchange_refuses_the_powertrain_and_turbulence_and_takes_drag() {
    for (what, reals) in [
        ("motor lag", vec![("param.motor_time_constant", 0.02)]),
        (
            "turbulence",
            vec![("param.drag_x", 0.01), ("param.dryden_wind_at_6m", 7.7)],
        ),
    ] {
        let mut inst = fmu().instantiate_me("refused").unwrap();
        let r = inst.initialize(0.0, None, |i| {
            for (n, v) in &reals {
                i.set_real(&vrs(&[n]), &[*v])?;
            }
            Ok(())
        });
        assert!(r.is_err(), "{what}: Model Exchange initialised");
    }
    let mut inst = fmu().instantiate_me("drag").unwrap();
    inst.initialize(0.0, None, |i| {
        i.set_real(&vrs(&["param.drag_x", "param.wind_north"]), &[0.05, 4.0])
            .map(|_| ())
    })
    .unwrap();
    inst.event_iteration().unwrap();
    inst.enter_continuous_time_mode().unwrap();
    let mut der = [0.0; 12];
    inst.get_derivatives(&mut der).unwrap();
    // At rest in a 4 m/s north wind: du/dt = c |e| e / m = 0.05 · 16 / 0.8 = 1 m/s².
    assert!((der[3] - 1.0).abs() < 1e-12, "du/dt = {}", der[3]);
}

/// Every continuous Real input the description declares is a known a master may differentiate
/// with respect to (FMI 2.0, fmi2GetDirectionalDerivative), and the derivatives' `dependencies`
/// name the wind inputs, which act through the air's drag. Without drag the wind changes nothing
/// (exactly zero); with frame drag c at rest in a north wind W the north body acceleration is
/// u̇ = c |v_a| v_a,x / m with v_a = −W: ∂u̇/∂W_north = 2 c W / m (analytic), and the other inputs'
/// columns agree with central differences of fmi2GetDerivatives.
#[test]
fn every_declared_input_has_directional_derivatives_and_the_wind_acts_through_drag() {
    let inputs: Vec<&HostVar> = fmu()
        .variables
        .iter()
        .filter(|v| v.causality == "input" && v.ty == "Real")
        .collect();
    let names: Vec<&str> = inputs.iter().map(|v| v.name.as_str()).collect();
    assert!(
        names.contains(&"wind.north") && names.contains(&"F1"),
        "{names:?}"
    );
    let der: Vec<u32> = (0..12)
        .map(|i| fmu().vr(&format!("der({})", STATES[i])).unwrap())
        .collect();
    let u_dot = fmu().vr("der(u)").unwrap();
    // Without the air: every input answers; the wind's columns are exactly zero.
    let params = Params::default();
    let hover: [f64; 12] = State::hover(0.0, 0.0, 50.0, 0.0).x.as_slice().try_into().unwrap();
    let inst = at(&hover, &hover_trim(&params));
    for v in &inputs {
        let col = inst.directional_derivative(&der, &[v.vr], &[1.0]).unwrap();
        if v.name.starts_with("wind.") {
            assert!(col.iter().all(|x| *x == 0.0), "{}: {col:?}", v.name);
        }
    }
    // With frame drag in a steady north wind, at rest.
    let (c, w, m) = (0.05, 4.0, params.mass);
    let mut inst = fmu().instantiate_me("drag-dd").unwrap();
    inst.initialize(0.0, None, |i| {
        i.set_real(&vrs(&["param.drag_x"]), &[c]).map(|_| ())?;
        i.set_real(&vrs(&["F1", "F2", "F3", "F4"]), &hover_trim(&params))
            .map(|_| ())?;
        i.set_real(&vrs(&["wind.north"]), &[w]).map(|_| ())
    })
    .unwrap();
    inst.event_iteration().unwrap();
    inst.enter_continuous_time_mode().unwrap();
    let wn = fmu().vr("wind.north").unwrap();
    let d = inst.directional_derivative(&[u_dot], &[wn], &[1.0]).unwrap()[0];
    assert!(
        (d - 2.0 * c * w / m).abs() < 1e-6 * (2.0 * c * w / m),
        "∂u̇/∂W_north = {d}, want {}",
        2.0 * c * w / m
    );
    // Every input's column against central differences of the derivatives the FMU reports.
    for v in &inputs {
        let col = inst.directional_derivative(&der, &[v.vr], &[1.0]).unwrap();
        let base = {
            let mut x = [0.0; 1];
            inst.get_real(&[v.vr], &mut x).unwrap();
            x[0]
        };
        let h = 1e-5 * base.abs().max(1.0);
        let mut derivs = |val: f64| {
            inst.set_real(&[v.vr], &[val]).unwrap();
            let mut out = [0.0; 12];
            inst.get_derivatives(&mut out).unwrap();
            out
        };
        let (up, down) = (derivs(base + h), derivs(base - h));
        derivs(base);
        for i in 0..12 {
            let want = (up[i] - down[i]) / (2.0 * h);
            assert!(
                (col[i] - want).abs() <= 1e-6 * want.abs().max(1.0),
                "∂der({})/∂{}: {} by fmi2GetDirectionalDerivative, {want} by differences",
                STATES[i],
                v.name,
                col[i]
            );
        }
    }
    // The description says so: der(u) depends on wind.north.
    let md = std::fs::read_to_string(fmu().dir().join("modelDescription.xml")).unwrap();
    let index = |vr: u32| (vr + 1).to_string();
    let line = md
        .lines()
        .skip_while(|l| !l.contains("<Derivatives>"))
        .find(|l| l.contains(&format!("index=\"{}\"", index(u_dot))))
        .unwrap()
        .to_owned();
    let deps: Vec<&str> = line
        .split("dependencies=\"")
        .nth(1)
        .unwrap()
        .split('"')
        .next()
        .unwrap()
        .split(' ')
        .collect();
    assert!(
        deps.contains(&index(wn).as_str()),
        "der(u)'s dependencies {deps:?} lack wind.north"
    );
}

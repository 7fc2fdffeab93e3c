//! Our controllers and estimators as FMUs (`pida fmu --component`), hosted as the loop's
//! components: the same flight, byte for byte, as the native components, in process and over zenoh;
//! a mapping that names a missing or mistyped variable refused naming it; an FMU that fails ends
//! the run with its error and keeps the earlier results; the FMU state continues a run bit for bit.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};

use controller::{ControllerGains, ControllerKind, Setpoint};
use flight::fmu_component::{ComponentFmus, ComponentMap, FmuController, write_component_fmu_as};
use flight::{LockstepArgs, Transport};
use fmu_component::{ComponentConfig, Role};
use fmu_host::package::FmiVersion;
use scenario::Scenario;
use sim::{ControllerComponent, EstimatorKind};
use support::{Fly, Scratch, root, shipped, short};

/// Packages a component FMU of `role` built for `scenario` into `dir`.
fn package(
    dir: &Path,
    role: Role,
    scenario: &str,
    gains: Option<&ControllerGains>,
    estimator: EstimatorKind,
) -> PathBuf {
    package_as(dir, role, scenario, gains, estimator, FmiVersion::Two)
}

/// [`package`] as the FMI version asked for (the FMI 3 twin's archive ends in -fmi3.fmu).
fn package_as(
    dir: &Path,
    role: Role,
    scenario: &str,
    gains: Option<&ControllerGains>,
    estimator: EstimatorKind,
    version: FmiVersion,
) -> PathBuf {
    let lib = flight::fmu_component::built_library().expect(
        "libcomponent_fmu.so: `cargo build --release -p component-fmu` (scripts/test.sh builds it first)",
    );
    let config = ComponentConfig {
        format: fmu_component::config::FORMAT,
        role,
        scenario: Scenario::load(scenario).unwrap(),
        gains: gains.map(ControllerGains::to_toml_string),
        estimator,
    };
    let name = format!("{}-{}.fmu", role.model_identifier(), estimator.name());
    let name = match version {
        FmiVersion::Two => name,
        FmiVersion::Three => fmu_component::xml::fmi3_archive(&name),
    };
    let out = dir.join(name);
    write_component_fmu_as(&lib, &out, &config, version).unwrap();
    out
}

fn fly(
    out: &Path,
    scenario: &str,
    gains: &(ControllerGains, String),
    estimator: EstimatorKind,
    lockstep: &LockstepArgs,
) {
    Fly {
        gains: gains.clone(),
        estimator,
        seed: None,
        lockstep,
    }
    .fly_into(&[scenario], out);
}

/// Flies `scenario` natively in process, then with the component FMUs asked for, in process and
/// over zenoh, and asserts the three CSVs are the same bytes.
fn same_csv_with_fmus(
    tag: &str,
    scenario: &str,
    kind: ControllerKind,
    estimator: EstimatorKind,
    controller_fmu: bool,
    estimator_fmu: bool,
    csv: &str,
) {
    same_csv_with_fmus_as(
        tag,
        scenario,
        kind,
        estimator,
        (controller_fmu, estimator_fmu),
        csv,
        FmiVersion::Two,
    );
}

/// [`same_csv_with_fmus`] with the FMUs of one FMI version.
fn same_csv_with_fmus_as(
    tag: &str,
    scenario: &str,
    kind: ControllerKind,
    estimator: EstimatorKind,
    (controller_fmu, estimator_fmu): (bool, bool),
    csv: &str,
    version: FmiVersion,
) {
    let scratch = Scratch::new(&format!("components-{tag}"));
    let gains = shipped(kind);
    let c = controller_fmu.then(|| {
        package_as(
            &scratch.0,
            Role::Controller,
            scenario,
            Some(&gains.0),
            estimator,
            version,
        )
    });
    let e =
        estimator_fmu.then(|| package_as(&scratch.0, Role::Estimator, scenario, None, estimator, version));
    let native = scratch.join("native");
    fly(
        &native,
        scenario,
        &gains,
        estimator,
        &LockstepArgs {
            transport: Transport::InProcess,
            ..Default::default()
        },
    );
    let reference = std::fs::read(native.join(csv)).unwrap();
    assert!(reference.len() > 100_000, "{tag}: {} bytes", reference.len());
    for transport in [Transport::InProcess, Transport::Zenoh] {
        let dir = scratch.join(format!("{transport:?}"));
        let lockstep = LockstepArgs {
            transport,
            controller_fmu: c.clone(),
            estimator_fmu: e.clone(),
            ..Default::default()
        };
        fly(&dir, scenario, &gains, estimator, &lockstep);
        let got = std::fs::read(dir.join(csv)).unwrap();
        assert!(
            got == reference,
            "{tag}: {csv} with the FMU(s) over {transport:?} differs from the native flight"
        );
    }
}

#[test]
fn a_pida_controller_fmu_flies_the_step_byte_identically() {
    same_csv_with_fmus(
        "pida-step",
        "step",
        ControllerKind::Pida,
        EstimatorKind::None,
        true,
        false,
        "step.csv",
    );
}

#[test]
fn cascade_and_ekf_fmus_fly_the_spiral_byte_identically() {
    same_csv_with_fmus(
        "cascade-spiral",
        "spiral",
        ControllerKind::Cascade,
        EstimatorKind::Ekf,
        true,
        true,
        "spiral_cascade_ekf.csv",
    );
}

/// 30 % dropout in bursts and a 20 ms latency: the validity flags and the sample stamps cross the
/// FMU boundary exactly (the EKF fuses each sample at its stamp).
#[test]
fn an_se3_and_an_ekf_fmu_fly_step_dropout_with_latency_byte_identically() {
    same_csv_with_fmus(
        "se3-dropout",
        "step_dropout",
        ControllerKind::Se3,
        EstimatorKind::Ekf,
        true,
        true,
        "step_dropout_se3_ekf.csv",
    );
}

/// The GF estimating the mass and roll bias: its random draws seeded through the FMU's seed
/// parameters, its parameters handed to the controller FMU through `param.*` and `param.valid`.
/// The FMI 3.0 twins (`pida fmu --component … --fmi 3`), hosted through the FMI 3 API: the same
/// bytes as the native components on the flight that crosses the most of the interface (the
/// validity flags as C `bool`s, the sample stamps, the command record).
#[test]
fn fmi3_twins_of_an_se3_and_an_ekf_fly_step_dropout_byte_identically() {
    same_csv_with_fmus_as(
        "fmi3-se3-dropout",
        "step_dropout",
        ControllerKind::Se3,
        EstimatorKind::Ekf,
        (true, true),
        "step_dropout_se3_ekf.csv",
        FmiVersion::Three,
    );
}

#[test]
fn gf_params_fmus_fly_the_payload_step_byte_identically() {
    let scratch = Scratch::new("components-gf-short");
    let scenario = short("step-payload", 2.0, &scratch.0);
    same_csv_with_fmus(
        "gf-params",
        &scenario,
        ControllerKind::Pida,
        EstimatorKind::GfParams,
        true,
        true,
        "step-payload_gf-params.csv",
    );
}

/// A mapping file that names a variable the FMU lacks, one of the wrong causality or the wrong type:
/// each refused before the run, naming the variable.
#[test]
fn a_mapping_naming_a_missing_or_mistyped_variable_is_refused_naming_it() {
    let scratch = Scratch::new("components-mapping");
    let gains = shipped(ControllerKind::Pida);
    let c = package(
        &scratch.0,
        Role::Controller,
        "step",
        Some(&gains.0),
        EstimatorKind::None,
    );
    let scenario = Scenario::load("step").unwrap();
    for (toml, says) in [
        (
            "[controller]\nthrust = [\"F1\", \"F2\", \"F3\", \"rotor4\"]\n",
            "no variable `rotor4`",
        ),
        (
            "[controller]\nthrust = [\"F1\", \"F2\", \"F3\", \"ref.phi\"]\n",
            "`ref.phi` has causality input",
        ),
        (
            "[controller]\nref_position_valid = \"ref.north\"\n",
            "`ref.north` is a Real",
        ),
        ("[controller]\nthrusts = []\n", "thrusts"),
    ] {
        let map = scratch.join("map.toml");
        std::fs::write(&map, toml).unwrap();
        let err = match ComponentMap::load(&map) {
            Err(e) => e.to_string(),
            Ok(m) => match FmuController::open(&c, &m.controller, &scenario) {
                Err(e) => e.to_string(),
                Ok(_) => panic!("{toml} accepted"),
            },
        };
        assert!(err.contains(says), "{toml}: {err}");
    }
}

/// A controller FMU built for another period refuses the run's first step (fmi2Error): the flight
/// ends naming the FMU and the call, leaves `.incomplete` files, and the complete CSV flown before
/// into the same folder is untouched.
#[test]
fn an_fmu_that_fails_ends_the_run_with_its_error_and_keeps_earlier_results() {
    let scratch = Scratch::new("components-fail");
    let gains = shipped(ControllerKind::Pida);
    // The same scenario at another period.
    let text = std::fs::read_to_string(root().join("scenarios/step.toml")).unwrap();
    let other = scratch.join("step2ms.toml");
    let mut patched = String::new();
    for line in text.lines() {
        if line.starts_with("period") {
            patched.push_str("period = 0.002\n");
        } else {
            patched.push_str(line);
            patched.push('\n');
        }
    }
    std::fs::write(&other, patched).unwrap();
    let c = package(
        &scratch.0,
        Role::Controller,
        other.to_str().unwrap(),
        Some(&gains.0),
        EstimatorKind::None,
    );
    let out = scratch.join("out");
    fly(
        &out,
        "step",
        &gains,
        EstimatorKind::None,
        &LockstepArgs {
            transport: Transport::InProcess,
            ..Default::default()
        },
    );
    let good = std::fs::read(out.join("step.csv")).unwrap();
    for transport in [Transport::InProcess, Transport::Zenoh] {
        let lockstep = LockstepArgs {
            transport,
            controller_fmu: Some(c.clone()),
            timeout: 2.0,
            ..Default::default()
        };
        let folder = flight::results::ResultsFolder::create(&out, &lockstep, None).unwrap();
        let who = flight::results::Who::new(&gains.0, &gains.1);
        let r = folder.fly(&["step".to_owned()], who, None, EstimatorKind::None, &[]);
        let why = std::fs::read_to_string(out.join("step.incomplete.txt")).unwrap_or_default();
        let all = format!("{r:?} {why}");
        assert!(
            all.contains("controller FMU") && all.contains("fmi2DoStep"),
            "{transport:?}: {all}"
        );
        assert!(all.contains("period"), "{transport:?}: {all}");
        assert_eq!(
            std::fs::read(out.join("step.csv")).unwrap(),
            good,
            "{transport:?}: the earlier CSV changed"
        );
    }
}

/// The FMU state is the component's checkpoint: a controller FMU restored from the snapshot of
/// another instance at step 500 answers the next 500 steps as the uninterrupted one does, to the bit.
#[test]
fn a_controller_fmus_state_continues_it_bit_for_bit() {
    state_continues(FmiVersion::Two);
}

#[test]
fn an_fmi3_controller_fmus_state_continues_it_bit_for_bit() {
    state_continues(FmiVersion::Three);
}

fn state_continues(version: FmiVersion) {
    let scratch = Scratch::new(&format!("components-state-{version:?}"));
    let gains = shipped(ControllerKind::Cascade);
    let c = package_as(
        &scratch.0,
        Role::Controller,
        "spiral",
        Some(&gains.0),
        EstimatorKind::Ekf,
        version,
    );
    let scenario = Scenario::load("spiral").unwrap();
    let map = ComponentMap::default();
    let (mut a, mut b) = (
        FmuController::open(&c, &map.controller, &scenario).unwrap(),
        FmuController::open(&c, &map.controller, &scenario).unwrap(),
    );
    let h = scenario.period;
    let input = |k: u64| {
        let t = k as f64 * h;
        let sp: Setpoint = scenario.reference.setpoint(t, &scenario.initial);
        let mut x = scenario.initial_state();
        x.x[0] = 0.3 * (t * 0.7).sin();
        x.x[7] = 0.01 * (t * 3.0).cos();
        (t, sp, x)
    };
    for k in 0..500 {
        let (t, sp, x) = input(k);
        a.control(k, t, &sp, &x);
    }
    let snap = a.snapshot().expect("a controller FMU's snapshot");
    b.restore(&snap).unwrap();
    for k in 500..1000 {
        let (t, sp, x) = input(k);
        let (da, db) = (a.control(k, t, &sp, &x), b.control(k, t, &sp, &x));
        assert_eq!(
            da.thrust.map(f64::to_bits),
            db.thrust.map(f64::to_bits),
            "step {k}"
        );
        assert_eq!(da.command, db.command, "step {k}");
    }
    assert!(a.fault().is_none() && b.fault().is_none());
    // Another FMU's state is refused naming the GUIDs.
    let e = package_as(
        &scratch.0,
        Role::Controller,
        "step",
        Some(&gains.0),
        EstimatorKind::None,
        version,
    );
    let mut other = FmuController::open(&e, &map.controller, &Scenario::load("step").unwrap()).unwrap();
    let err = other.restore(&snap).unwrap_err().to_string();
    assert!(err.contains("a state of the FMU"), "{err}");
    let _ = ComponentFmus::default();
}

/// FMPy, an independent FMI 2 and 3 host: `validate_fmu` finds no problem in either component FMU
/// nor in their FMI 3 twins, and `simulate_fmu` runs each with an input signal (the controller on
/// a constant hover estimate returns its hover thrust; the estimator on a constant, noiseless
/// level reading holds it).
#[test]
fn fmpy_validates_and_simulates_the_component_fmus() {
    let scratch = Scratch::new("components-fmpy");
    let gains = shipped(ControllerKind::Pida);
    let c = package(
        &scratch.0,
        Role::Controller,
        "step",
        Some(&gains.0),
        EstimatorKind::Ekf,
    );
    let e = package(&scratch.0, Role::Estimator, "step", None, EstimatorKind::Ekf);
    let three = FmiVersion::Three;
    let c3 = package_as(
        &scratch.0,
        Role::Controller,
        "step",
        Some(&gains.0),
        EstimatorKind::Ekf,
        three,
    );
    let e3 = package_as(
        &scratch.0,
        Role::Estimator,
        "step",
        None,
        EstimatorKind::Ekf,
        three,
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/component_fmpy.py");
    let out = std::process::Command::new(support::python())
        .arg(&script)
        .args([&c, &e, &c3, &e3])
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    for what in ["controller", "estimator"] {
        for version in ["2.0", "3.0"] {
            assert!(text.contains(&format!("FMI {version} {what} ok")), "{text}");
        }
    }
}

/// The FMI 3 twin keeps the FMI 2 one's checks, in FMI 3's terms: a wrong instantiation token is
/// refused naming both tokens, a step before initialisation is an error naming fmi3DoStep (not
/// fmi2DoStep), and `time` (the independent variable, after the table) reads the last
/// communication point and cannot be set.
#[test]
fn an_fmi3_twin_refuses_what_its_fmi2_twin_refuses_in_fmi3_terms() {
    let scratch = Scratch::new("components-fmi3-checks");
    let gains = shipped(ControllerKind::Pida);
    let c = package_as(
        &scratch.0,
        Role::Controller,
        "step",
        Some(&gains.0),
        EstimatorKind::None,
        FmiVersion::Three,
    );
    let fmu = fmu_host::Fmu::open(&c).unwrap();
    assert_eq!(fmu.fmi_version(), 3);
    let err = fmu
        .instantiate_with("wrong", "{00000000-0000-0000-0000-000000000000}", 1)
        .err()
        .expect("a wrong instantiation token is refused")
        .to_string();
    assert!(
        err.contains("fmi3InstantiateCoSimulation: wrong instantiation token") && err.contains(&fmu.guid),
        "{err}"
    );
    let mut inst = fmu.instantiate("early").unwrap();
    let err = inst.do_step(0.0, 0.001).unwrap_err().to_string();
    assert!(err.contains("fmi3DoStep: only after initialisation"), "{err}");
    assert!(!err.contains("fmi2"), "{err}");
    drop(inst);

    let mut inst = fmu.instantiate("timed").unwrap();
    inst.initialize(0.0, Some(1.0), |_| Ok(())).unwrap();
    let time = fmu.vr("time").unwrap();
    assert_eq!(time as usize, fmu.variables.len() - 1, "time after the table");
    for k in 0..3 {
        inst.do_step(f64::from(k) * 0.001, 0.001).unwrap();
    }
    let mut t = [0.0];
    inst.get_real(&[time], &mut t).unwrap();
    assert!((t[0] - 0.003).abs() < 1e-15, "time = {}", t[0]);
    let err = inst.set_real(&[time], &[5.0]).unwrap_err().to_string();
    assert!(err.contains("is `time`, the independent variable"), "{err}");
}

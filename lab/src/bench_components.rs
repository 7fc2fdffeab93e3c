//! `pida bench components`: what a component costs as an FMU. Each controller of the line-up and
//! a few estimators, native and as our own component FMU hosted through `fmu-host`, answer the same
//! inputs (the 60 s spiral's r_k, x̂_k, y_k and applied thrusts, recorded from one native flight);
//! the native component and its FMU alternate in blocks of 2,000 steps within one run (the machine
//! is shared: a ratio measured side by side), and every FMU answer is checked equal to the native
//! one to the bit (a faster but different FMU fails the benchmark).

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use controller::{ControllerGains, ControllerKind, Setpoint};
use flight::fmu_component::{ComponentMap, FmuController, FmuEstimator, write_component_fmu};
use flight::fmu_watch::WatchedController;
use flight::{Result, bail};
use fmu_component::{ComponentConfig, Role};
use plant::{Measurement, State};
use scenario::Scenario;
use sim::{ControllerComponent, ControllerSlot, Episode, EstimatorComponent, EstimatorKind, EstimatorSlot};

/// Steps per block.
const BLOCK: usize = 2_000;

/// One row: native and FMU µs per step, the overhead and the ratio.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Row {
    /// `controller pida`, `estimator ekf`.
    pub component: String,
    /// The native component, µs a step (median of the blocks).
    pub native_us: f64,
    /// The FMU, µs a step.
    pub fmu_us: f64,
    /// FMU − native, µs a step.
    pub overhead_us: f64,
    /// FMU / native.
    pub ratio: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Recorded {
    t: Vec<f64>,
    setpoints: Vec<Setpoint>,
    estimates: Vec<State>,
    measurements: Vec<Measurement>,
    applied: Vec<[f64; 4]>,
}

fn record(sc: &Scenario) -> Result<Recorded> {
    let gains = ControllerGains::shipped(ControllerKind::Cascade);
    let mut e = Episode::flying(sc, &gains, sc.seed, EstimatorKind::Ekf)?;
    let mut r = Recorded {
        t: Vec::new(),
        setpoints: Vec::new(),
        estimates: Vec::new(),
        measurements: Vec::new(),
        applied: Vec::new(),
    };
    let mut last = [0.0; 4];
    e.run(|s| {
        r.t.push(s.t);
        r.setpoints.push(s.setpoint);
        r.estimates.push(s.estimate);
        r.measurements.push(s.measurement);
        r.applied.push(last);
        last = s.thrust;
    });
    Ok(r)
}

fn config(
    sc: &Scenario,
    role: Role,
    gains: Option<&ControllerGains>,
    estimator: EstimatorKind,
) -> ComponentConfig {
    ComponentConfig {
        format: fmu_component::config::FORMAT,
        role,
        scenario: sc.clone(),
        gains: gains.map(ControllerGains::to_toml_string),
        estimator,
    }
}

/// Times `native` and `fmu` on steps 0..n in alternating blocks; `step(which, k)` runs step k of
/// one of them and returns its answer's bits.
fn alternate(n: usize, mut step: impl FnMut(bool, usize) -> Vec<u64>) -> Result<(f64, f64)> {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let mut k0 = 0;
    while k0 < n {
        let k1 = (k0 + BLOCK).min(n);
        let mut answers = [Vec::new(), Vec::new()];
        for (fmu, times, out) in [(false, &mut a, 0), (true, &mut b, 1)] {
            let t = Instant::now();
            for k in k0..k1 {
                let bits = step(fmu, k);
                answers[out].push(bits);
            }
            times.push(t.elapsed().as_secs_f64() * 1e6 / (k1 - k0) as f64);
        }
        if answers[0] != answers[1] {
            bail!("the FMU's answer differs from the native component's in steps {k0}..{k1}");
        }
        k0 = k1;
    }
    Ok((median(a), median(b)))
}

/// Runs the benchmark, prints it, writes `<out>/bench_components.json` and `.md`.
pub fn run(out: &Path) -> Result<Vec<Row>> {
    std::fs::create_dir_all(out)?;
    let sc = Scenario::load("spiral")?;
    let rec = record(&sc)?;
    let n = rec.t.len();
    let lib = flight::fmu_component::built_library().ok_or_else(|| {
        flight::Error::msg("no built libcomponent_fmu.so: cargo build --release -p component-fmu")
    })?;
    let work = std::env::temp_dir().join(format!("pida-bench-components-{}", std::process::id()));
    std::fs::create_dir_all(&work)?;
    let map = ComponentMap::default();
    let mut rows = Vec::new();
    for kind in ControllerKind::ALL {
        let gains = ControllerGains::shipped(kind);
        let path = work.join(format!("controller-{}.fmu", kind.name()));
        write_component_fmu(
            &lib,
            &path,
            &config(&sc, Role::Controller, Some(&gains), EstimatorKind::Ekf),
        )?;
        let mut native = ControllerSlot::new(&sc, &gains, EstimatorKind::Ekf);
        let mut fmu = FmuController::open(&path, &map.controller, &sc)?;
        let (a, b) = alternate(n, |is_fmu, k| {
            let c: &mut dyn ControllerComponent = if is_fmu { &mut fmu } else { &mut native };
            let d = c.control(k as u64, rec.t[k], &rec.setpoints[k], &rec.estimates[k]);
            d.thrust.iter().map(|x| x.to_bits()).collect()
        })?;
        rows.push(row(format!("controller {}", kind.name()), a, b));
        if kind == ControllerKind::Pida {
            // The same FMU as another tool's would run: on a thread of its own, each step bounded
            // by a time-out (flight::fmu_watch): what the hand-over costs on top of the FFI.
            let mut native = ControllerSlot::new(&sc, &gains, EstimatorKind::Ekf);
            let fmu = FmuController::open(&path, &map.controller, &sc)?;
            let mut watched = WatchedController::new(fmu, "bench", std::time::Duration::from_secs(10))?;
            let (a, b) = alternate(n, |is_fmu, k| {
                let c: &mut dyn ControllerComponent = if is_fmu { &mut watched } else { &mut native };
                let d = c.control(k as u64, rec.t[k], &rec.setpoints[k], &rec.estimates[k]);
                d.thrust.iter().map(|x| x.to_bits()).collect()
            })?;
            rows.push(row("controller pida, watched (another tool's FMU)".into(), a, b));
        }
    }
    for kind in [EstimatorKind::None, EstimatorKind::Ekf, EstimatorKind::Pf] {
        let path = work.join(format!("estimator-{}.fmu", kind.name()));
        write_component_fmu(&lib, &path, &config(&sc, Role::Estimator, None, kind))?;
        let mut native = EstimatorSlot::new(&sc, sc.seed, kind);
        let mut fmu = FmuEstimator::open(&path, &map.estimator, &sc, sc.seed)?;
        let (a, b) = alternate(n, |is_fmu, k| {
            let e: &mut dyn EstimatorComponent = if is_fmu { &mut fmu } else { &mut native };
            let x = e.estimate(k as u64, &rec.measurements[k], &rec.applied[k]);
            x.x.iter().map(|v| v.to_bits()).collect()
        })?;
        rows.push(row(format!("estimator {}", kind.name()), a, b));
    }
    let _ = std::fs::remove_dir_all(&work);
    let mut md = String::from(
        "| component | native [µs/step] | FMU [µs/step] | overhead [µs/step] | ratio |\n| --- | --- | --- | --- | --- |\n",
    );
    for r in &rows {
        let _ = writeln!(
            md,
            "| {} | {:.3} | {:.3} | {:.3} | {:.2} |",
            r.component, r.native_us, r.fmu_us, r.overhead_us, r.ratio
        );
    }
    print!("{md}");
    flight::write_atomic(&out.join("bench_components.md"), md.as_bytes())?;
    flight::write_atomic(
        &out.join("bench_components.json"),
        serde_json::to_string_pretty(&rows)?.as_bytes(),
    )?;
    Ok(rows)
}

fn row(component: String, native_us: f64, fmu_us: f64) -> Row {
    Row {
        component,
        native_us,
        fmu_us,
        overhead_us: fmu_us - native_us,
        ratio: fmu_us / native_us,
    }
}

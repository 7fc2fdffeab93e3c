//! Our FMU's doStep through the C ABI vs the native plant step, and the FMI 3 twin's: 60 s at 1 ms
//! each, in one run.
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use fmu_host::Fmu;
use plant::{Params, Plant, State, hover_trim};

fn bench(c: &mut Criterion) {
    let lib = fmu_host::package::built_library().expect("libfmu.so next to the bench binary");
    let dir = std::env::temp_dir().join(format!("pida-fmu-bench-{}", std::process::id()));
    fmu_host::package::write_dir(&lib, &dir).unwrap();
    let fmu = Fmu::open(&dir).unwrap();
    let params = Params::default();
    let thrust = hover_trim(&params);
    let mut g = c.benchmark_group("60 s at 1 ms");
    g.sample_size(10);
    g.bench_function("native plant step + measure", |b| {
        b.iter(|| {
            let mut p = Plant::new(params.clone(), State::hover(0.0, 0.0, 50.0, 0.0), 1).unwrap();
            p.measure();
            for _ in 0..60_000 {
                if p.step(thrust, 1e-3).is_err() {
                    break;
                }
                p.measure();
            }
            std::hint::black_box(p.time())
        })
    });
    let vr_f: Vec<u32> = ["F1", "F2", "F3", "F4"]
        .iter()
        .map(|n| fmu.vr(n).unwrap())
        .collect();
    // 60 s of set-thrusts-then-step through one FMU's C ABI (either version: the host dispatches).
    let set_and_step = |fmu: &Fmu| {
        let mut inst = fmu.instantiate("bench").unwrap();
        inst.initialize(0.0, None, |_| Ok(())).unwrap();
        let mut t = 0.0;
        for k in 0..60_000 {
            inst.set_real(&vr_f, &thrust).unwrap();
            if inst.do_step(t, 1e-3).unwrap() != 0 {
                break;
            }
            t = (k + 1) as f64 * 1e-3;
        }
        std::hint::black_box(t)
    };
    g.bench_function("FMU fmi2SetReal + fmi2DoStep through the C ABI", |b| {
        b.iter(|| set_and_step(&fmu))
    });
    g.bench_function("FMU fmi2DoStep only (inputs set once)", |b| {
        b.iter(|| {
            let mut inst = fmu.instantiate("bench").unwrap();
            inst.initialize(0.0, None, |_| Ok(())).unwrap();
            inst.set_real(&vr_f, &thrust).unwrap();
            let mut t = 0.0;
            for k in 0..60_000 {
                if inst.do_step(t, 1e-3).unwrap() != 0 {
                    break;
                }
                t = (k + 1) as f64 * 1e-3;
            }
            std::hint::black_box(t)
        })
    });
    // The FMI 3 twin: the same library and model behind fmi3SetFloat64 + fmi3DoStep.
    let dir3 = std::env::temp_dir().join(format!("pida-fmu-bench3-{}", std::process::id()));
    fmu_host::package::write_dir_version(&lib, &dir3, fmu_host::package::FmiVersion::Three).unwrap();
    let fmu3 = Fmu::open(&dir3).unwrap();
    g.bench_function("FMU fmi3SetFloat64 + fmi3DoStep through the C ABI", |b| {
        b.iter(|| set_and_step(&fmu3))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

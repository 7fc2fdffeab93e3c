//! Plant benchmarks: one 1 ms step, and a 60 s flight at 1 kHz (with sensors sampled every step).
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use plant::{Params, Plant, State, hover_trim};

fn bench(c: &mut Criterion) {
    let params = Params::default();
    let thrust = hover_trim(&params);
    let start = Plant::new(params, State::hover(0.0, 0.0, 50.0, 0.0), 7).unwrap();

    c.bench_function("step 1 ms (RK4, disturbance on)", |b| {
        let mut plant = start.clone();
        b.iter(|| {
            plant.step(std::hint::black_box(thrust), 1e-3).unwrap();
            if plant.time() > 5.0 {
                plant = start.clone();
            }
        })
    });

    let mut g = c.benchmark_group("flight");
    g.sample_size(10);
    g.bench_function("60 s at 1 kHz (step + measure)", |b| {
        b.iter(|| {
            let mut plant = start.clone();
            let mut acc = 0.0;
            for _ in 0..60_000 {
                // Stop before the uncontrolled vehicle tumbles into the Euler singularity.
                if plant.step(thrust, 1e-3).is_err() {
                    break;
                }
                acc += plant.measure().altitude.unwrap_or(0.0);
            }
            std::hint::black_box(acc)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

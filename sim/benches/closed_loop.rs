//! The 60 s spiral at 1 kHz in process, no estimator: steps per second and the real-time factor.
#![allow(missing_docs, clippy::unwrap_used)]

use controller::Gains;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use scenario::Scenario;
use sim::Episode;

fn bench(c: &mut Criterion) {
    let spiral = Scenario::load("spiral").unwrap();
    let gains = Gains::paper();
    let mut g = c.benchmark_group("closed loop");
    g.sample_size(10);
    g.throughput(Throughput::Elements(spiral.steps()));
    g.bench_function("spiral 60 s at 1 kHz, estimator none", |b| {
        b.iter(|| {
            let mut ep = Episode::new(&spiral, &gains, 1).unwrap();
            let mut acc = 0.0;
            ep.run(|s| acc += s.thrust[0]);
            std::hint::black_box(acc)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

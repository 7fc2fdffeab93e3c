//! The 60 s spiral at 1 kHz in process, no estimator: steps per second and the real-time factor, for
//! every controller of the line-up (their ratios in one run are what to compare: the machine is
//! shared).
#![allow(missing_docs, clippy::unwrap_used)]

use controller::{ControllerGains, ControllerKind};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use scenario::Scenario;
use sim::{Episode, EstimatorKind};

fn bench(c: &mut Criterion) {
    let spiral = Scenario::load("spiral").unwrap();
    let tuned = ControllerGains::from_toml_str(controller::lineup::PIDA_TUNED_GAINS, "pida-tuned").unwrap();
    let mut g = c.benchmark_group("closed loop");
    g.sample_size(10);
    g.throughput(Throughput::Elements(spiral.steps()));
    for (name, gains) in [
        (
            "spiral 60 s at 1 kHz, estimator none",
            ControllerGains::shipped(ControllerKind::Pida),
        ),
        ("spiral, pida-tuned", tuned),
        (
            "spiral, cascade",
            ControllerGains::shipped(ControllerKind::Cascade),
        ),
        ("spiral, se3", ControllerGains::shipped(ControllerKind::Se3)),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut ep = Episode::flying(&spiral, &gains, 1, EstimatorKind::None).unwrap();
                let mut acc = 0.0;
                ep.run(|s| acc += s.thrust[0]);
                std::hint::black_box(acc)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

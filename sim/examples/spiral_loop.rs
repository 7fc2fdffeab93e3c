//! The 60 s spiral in the in-process loop, N times (default 20), with nothing else in the process:
//! what to point a profiler at (`perf record -g target/release/examples/spiral_loop`), since
//! `pida fly` spends most of its time writing the CSV and the figures.
use controller::{ControllerGains, PidaGains};
use scenario::Scenario;
use sim::{Episode, EstimatorKind};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: u32 = std::env::args()
        .nth(1)
        .map(|a| a.parse())
        .transpose()?
        .unwrap_or(20);
    let sc = Scenario::load("spiral")?;
    let gains = ControllerGains::Pida(PidaGains::paper());
    let t0 = std::time::Instant::now();
    let mut steps = 0u64;
    for _ in 0..n {
        let mut e = Episode::flying(&sc, &gains, sc.seed, EstimatorKind::None)?;
        e.run(|_| steps += 1);
    }
    let s = t0.elapsed().as_secs_f64();
    println!(
        "{n} spirals, {steps} steps: {:.3} µs/step, {:.0}x real time",
        s * 1e6 / steps as f64,
        f64::from(n) * sc.duration / s
    );
    Ok(())
}

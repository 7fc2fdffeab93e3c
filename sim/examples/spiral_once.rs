//! One 60 s spiral in process (paper gains, estimator none), for instruction counts.
fn main() {
    let spiral = scenario::Scenario::load("spiral").unwrap();
    let gains = controller::Gains::paper();
    let mut ep = sim::Episode::new(&spiral, &gains, 1).unwrap();
    let mut acc = 0.0;
    let t = std::time::Instant::now();
    ep.run(|s| acc += s.thrust[0]);
    println!("{acc} {:.3} s", t.elapsed().as_secs_f64());
}

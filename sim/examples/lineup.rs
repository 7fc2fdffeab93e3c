//! Flies a gains file on the step and the spiral and prints the bench rows (for tuning by hand).
//! Usage: cargo run --release -p sim --example lineup -- GAINS.toml [estimator] [seeds]
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = &args[1];
    let text = std::fs::read_to_string(path).expect("gains file");
    let g = controller::ControllerGains::from_toml_str(&text, path).expect("gains");
    let est: sim::EstimatorKind = args.get(2).map_or("none", |s| s.as_str()).parse().unwrap();
    let seeds: u64 = args.get(3).map_or(1, |s| s.parse().unwrap());
    for name in [
        "step",
        "spiral",
        "hold-disturbance",
        "hold-noise",
        "step-realistic-c",
    ] {
        let sc = scenario::Scenario::load(name).unwrap();
        let r = sim::lineup::bench_row(&sc, &g, path, est, seeds).unwrap();
        println!(
            "{name:11} rmse {:?} max {:.3} sat {:.4} us {:.2}",
            r.position_rmse_m, r.position_max_m, r.time_saturated_fraction, r.us_per_step
        );
        for c in &r.channels {
            println!(
                "   {:8} os {:?} ts {:?} bound {:?} rms {:.3e}",
                c.channel, c.overshoot_pct, c.settling_s, c.bound_s, c.rms_effort
            );
        }
    }
}

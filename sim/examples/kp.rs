#![allow(missing_docs, clippy::unwrap_used)]
use controller::{DerivativeOn, Gains};
use plant::Params;
use sim::axis::*;
fn main() {
    let g = match std::env::var("GAINS") { Ok(f) => Gains::from_toml_str(&std::fs::read_to_string(&f).unwrap(), &f).unwrap(), Err(_) => Gains::paper() };
    let p = Params::default();
    for mode in [DerivativeOn::Measurement, DerivativeOn::Error] {
        for (n, a, cg, s) in paper_axes(&p, &g) {
            let (kp, f) = choose_kp(&a, cg, mode, s, (0.01, 1000.0));
            let (t, y) = step_response(&a, controller::ChannelGains { kp, ..cg }, mode, s, 30.0, 1e-3);
            let os = tuner::metrics::overshoot_pct(&t, &y, 0.0, s, 0.0);
            let ts = tuner::metrics::settling_time(&t, &y, s, 0.02 * s.abs(), 0.0);
            println!("{mode:?} {n}: kp {kp} f {f:.3} os {os:?} ts {ts:?}");
        }
    }
}

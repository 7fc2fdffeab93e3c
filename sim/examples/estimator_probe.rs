//! Development probe: fly scenarios with an estimator and print its consistency.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use sim::consistency::Consistency;
use sim::{Episode, EstimatorKind};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let est: EstimatorKind = args.get(1).map_or("ekf", |s| s.as_str()).parse().unwrap();
    let scen = args.get(2).map_or("step", |s| s.as_str());
    let gains_file = args.get(3).map_or("gains/pida-tuned.toml", |s| s.as_str());
    let seed: u64 = args.get(4).map_or(1, |s| s.parse().unwrap());
    let text = std::fs::read_to_string(gains_file).unwrap();
    let gains = controller::ControllerGains::from_toml_str(&text, gains_file).unwrap();
    let mut sc = scenario::Scenario::load(scen).unwrap();
    if let Ok(f) = std::env::var("PROBE_MASS") {
        // The plant heavier than the model by the factor.
        let f: f64 = f.parse().unwrap();
        let m = sc.model_params().mass;
        sc.model.mass = Some(m);
        sc.plant.mass = m * f;
    }
    let mut ep = Episode::flying(&sc, &gains, seed, est).unwrap();
    let mut c = Consistency::new(1.0);
    let (mut maxpos, mut sat, mut mass, mut diverged) = (0.0f64, 0u64, f64::NAN, 0u64);
    let t0 = std::time::Instant::now();
    let out = ep.run(|s| {
        c.push(s);
        if std::env::var("PROBE_TRACE").is_ok() && s.k % 2000 == 0 {
            let sg = s.sigma.unwrap_or([f64::NAN; 12]);
            println!(
                "t {:.1} e_u {:.2e} s_u {:.2e} e_v {:.2e} s_v {:.2e} e_x {:.2e} s_x {:.2e} th {:.3}",
                s.t,
                s.estimate.x[3] - s.truth.x[3],
                sg[3],
                s.estimate.x[4] - s.truth.x[4],
                sg[4],
                s.estimate.x[0] - s.truth.x[0],
                sg[0],
                s.truth.x[7]
            );
        }
        let e = (s.truth.x.fixed_rows::<3>(0) - s.estimate.x.fixed_rows::<3>(0)).norm();
        maxpos = maxpos.max(e);
        if s.command.is_some_and(|c| c.saturated) {
            sat += 1;
        }
        if let Some(p) = s.parameters {
            mass = p.mass;
        }
        if s.health == Some(estimator::Health::Diverged) {
            diverged += 1;
        }
    });
    let r = c.report();
    println!(
        "{est:?} {scen} seed {seed}: {} in {:.2}s; est-vs-truth max pos {maxpos:.3e}; saturated {:.3}s; mass {mass:.5}; diverged {:.3}s",
        out.status(),
        t0.elapsed().as_secs_f64(),
        sat as f64 * sc.period,
        diverged as f64 * sc.period
    );
    let names = ["x", "y", "z", "u", "v", "w", "phi", "th", "psi", "p", "q", "r"];
    for i in 0..12 {
        println!(
            "  {:>4} rmse {:.3e}  (e/s)^2 {}",
            names[i],
            r.rmse[i],
            r.normalised.map_or("-".into(), |n| format!("{:.3}", n[i]))
        );
    }
    println!("  NEES {:?} band {:?}", r.nees, r.nees_band);
}

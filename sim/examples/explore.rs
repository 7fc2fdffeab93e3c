#![allow(missing_docs, clippy::unwrap_used)]
use controller::{DerivativeOn, Gains};
use scenario::Scenario;
use sim::Episode;
use tuner::metrics::*;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map(String::as_str).unwrap_or("step");
    let mut gains = match std::env::var("GAINS") { Ok(f) => Gains::from_toml_str(&std::fs::read_to_string(&f).unwrap(), &f).unwrap(), Err(_) => Gains::paper() };
    if args.get(2).map(String::as_str) == Some("error") { gains.derivative_on = DerivativeOn::Error; }
    let mut sc = Scenario::load(name).unwrap();
    if let Some(d) = args.get(3) { sc.duration = d.parse().unwrap(); }
    if args.get(4).map(String::as_str) == Some("quiet") { sc.environment.roll_disturbance=false; sc.environment.sensor_noise=false; }
    if let Ok(v) = std::env::var("NA") { sc.plant.noise_attitude = v.parse().unwrap(); }
    if let Ok(v) = std::env::var("NH") { sc.plant.noise_altitude = v.parse().unwrap(); }
    if let Ok(v) = std::env::var("DIST") { sc.plant.disturbance_std = v.parse().unwrap(); }
    let mut ep = Episode::new(&sc, &gains, 1).unwrap();
    let mut t = vec![]; let mut ys = [vec![], vec![], vec![], vec![]]; let mut pos = vec![]; let mut refp = vec![];
    let out = ep.run(|s| { t.push(s.t); let e=s.truth.euler(); ys[0].push(e[0]); ys[1].push(e[1]); ys[2].push(e[2]); ys[3].push(s.truth.altitude());
        pos.push([s.truth.x[0], s.truth.x[1]]); refp.push(s.setpoint.position.unwrap_or([0.0,0.0])); });
    println!("{out:?}");
    let targets = [(-5f64).to_radians(), 10f64.to_radians(), 30f64.to_radians(), 20.0];
    let y0 = [0.0,0.0,0.0,50.0];
    for c in 0..4 {
        let os = overshoot_pct(&t, &ys[c], y0[c], targets[c], 2.0);
        let st = settling_time(&t, &ys[c], targets[c], 0.02*(targets[c]-y0[c]).abs(), 2.0);
        println!("ch{c}: os {os:?} st {st:?} final {}", ys[c].last().unwrap());
    }
    let err: Vec<f64> = pos.iter().zip(&refp).map(|(p,r)| ((p[0]-r[0]).powi(2)+(p[1]-r[1]).powi(2)).sqrt()).collect();
    println!("pos rmse {} max {}", rms(&err), err.iter().cloned().fold(0.0,f64::max));
}
#[allow(dead_code)]
fn unused() {}

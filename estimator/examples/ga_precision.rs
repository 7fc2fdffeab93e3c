//! Development probe: how precisely the GF's GA finds the posterior mode of a 12-D linear-Gaussian
//! update (the exact answer is the Kalman update), per generation count.
#![allow(clippy::unwrap_used)]
use estimator::model::{Linear, Meas};
use estimator::{Estimator, GeneticConfig, GeneticFilter, Kalman};

fn main() {
    let n = 12;
    // Identity dynamics, every state measured with noise r; prior std p: gain K = p²/(p²+r²).
    let r = 1.0;
    for p in [0.05f64, 0.3, 1.0] {
        for gens in [2usize, 4, 6, 10] {
            let mut f = vec![0.0; n * n];
            for i in 0..n {
                f[i * n + i] = 1.0;
            }
            let m = Linear {
                f: f.clone(),
                h: f.clone(),
                q: vec![1e-9; n],
                r: vec![r; n],
            };
            let (mut err, mut kerr) = (0.0, 0.0);
            let trials = 200;
            for t in 0..trials {
                let cfg = GeneticConfig {
                    generations: gens,
                    ..GeneticConfig::default()
                };
                let mut gf = GeneticFilter::new(m.clone(), cfg, &vec![0.0; n], &vec![p; n], 1e-3, t);
                let mut kf = Kalman::new(m.clone(), "kf", &vec![0.0; n], &vec![p; n]);
                let z: Vec<f64> = (0..n)
                    .map(|i| ((t * 31 + i as u64 * 7) % 13) as f64 / 6.0 - 1.0)
                    .collect();
                let present = vec![true; n];
                gf.predict(&[]);
                kf.predict(&[]);
                gf.update(Some(Meas {
                    z: &z,
                    present: &present,
                }));
                kf.update(Some(Meas {
                    z: &z,
                    present: &present,
                }));
                let post = kf.spread()[0];
                for i in 0..n {
                    err += ((gf.estimate()[i] - kf.estimate()[i]) / post).powi(2);
                    kerr += ((kf.estimate()[i]) / post).powi(2);
                }
            }
            println!(
                "prior {p} gens {gens}: GA error / posterior σ (rms) {:.3}; the KF's correction / σ {:.3}",
                (err / (trials as f64 * n as f64)).sqrt(),
                (kerr / (trials as f64 * n as f64)).sqrt()
            );
        }
    }
}

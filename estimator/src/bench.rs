//! The standard benchmark runs behind `pida bench estimators` and the tests.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::Particle;
use crate::filters::{Estimator, Genetic, GfConfig, Kalman};
use crate::model::{Meas, Model, Ungm};

/// Which filter to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Extended Kalman filter.
    Ekf,
    /// Bootstrap particle filter.
    Pf,
    /// Genetic Filter.
    Gf,
}

/// Particles of the PF on UNGM: the literature's usual 1000.
pub const UNGM_PARTICLES: usize = 1000;
/// GF population on UNGM.
pub const UNGM_GF: GfConfig = GfConfig {
    population: 200,
    generations: 2,
    crossover: 0.8,
    mutation: 0.2,
    mutation_scale: 0.5,
    elites: 2,
    tournament: 2,
};

/// One UNGM run of 100 steps from x0 = 0.1 with prior N(0.1, 2): the truth and the measurements come
/// from `seed`, the filter's own draws from `seed + 1_000_000`. Returns the RMSE.
pub fn ungm_rmse(kind: Kind, seed: u64) -> f64 {
    let model = Ungm::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = [0.1];
    let (x0, s0) = ([0.1], [2f64.sqrt()]);
    let fseed = seed + 1_000_000;
    let mut f: Box<dyn Estimator> = match kind {
        Kind::Ekf => Box::new(Kalman::new(model.clone(), "ekf", &x0, &s0)),
        Kind::Pf => Box::new(Particle::new(model.clone(), UNGM_PARTICLES, &x0, &s0, fseed)),
        Kind::Gf => Box::new(Genetic::new(model.clone(), UNGM_GF, &x0, &s0, fseed)),
    };
    let mut se = 0.0;
    let steps = 100;
    for k in 1..=steps {
        model.propagate(k, &mut x, &[]);
        let w: f64 = StandardNormal.sample(&mut rng);
        x[0] += model.q_std()[0] * w;
        let mut z = [0.0];
        model.measure(&x, &mut z);
        let v: f64 = StandardNormal.sample(&mut rng);
        z[0] += model.r_std()[0] * v;
        f.predict(&[]);
        f.update(Some(Meas {
            z: &z,
            present: &[true],
        }));
        se += (f.estimate()[0] - x[0]).powi(2);
    }
    (se / steps as f64).sqrt()
}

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

/// The samples of a flight and the thrusts applied before each (one a step at 1 ms), with the
/// truth: the default airframe, noisy, held near level by a PD on its true attitude while its roll
/// and yaw follow slow sines and its vertical speed is damped. Why a flight of its own: the tests
/// and the benchmark of the delayed EKF need a trajectory that neither tumbles (an open-loop
/// plant drifts into large angles within seconds) nor depends on the controller crates.
pub fn attitude_held_flight(steps: usize) -> AttitudeHeldFlight {
    use plant::state::{P, PHI, PSI, Q, R, THETA, W};
    let params = plant::Params::default();
    let start = plant::State::hover(0.0, 0.0, 50.0, 0.0);
    let mut plant = match plant::Plant::new(params.clone(), start, 3) {
        Ok(p) => p,
        Err(e) => unreachable!("the default airframe is valid: {e}"),
    };
    let (l, c) = (params.arm_length, params.yaw_coefficient);
    let mut flight = AttitudeHeldFlight {
        params: params.clone(),
        start: start.x.iter().copied().collect(),
        samples: Vec::with_capacity(steps),
        truth: Vec::with_capacity(steps),
    };
    for k in 0..steps {
        let m = plant.measure();
        flight.samples.push((m, plant.applied_thrust()));
        let x = plant.state().x;
        flight.truth.push(std::array::from_fn(|i| x[i]));
        let t = k as f64 * 1e-3;
        let (w, zeta) = (12.0, 0.8);
        let pd = |inertia: f64, err: f64, rate: f64| inertia * (w * w * err - 2.0 * zeta * w * rate);
        let roll = pd(params.ixx, 0.1 * (2.0 * t).sin() - x[PHI], x[P]);
        let pitch = pd(params.iyy, -x[THETA], x[Q]);
        let yaw = pd(params.izz, 0.3 * (0.5 * t).sin() - x[PSI], x[R]);
        let thrust = params.mass * (params.gravity + 5.0 * x[W]) / (x[PHI].cos() * x[THETA].cos());
        // The mixer inverted: roll = l(f1 − f3), pitch = l(f2 − f0), yaw = c(f1 + f3 − f0 − f2).
        let (a, b) = ((thrust + yaw / c) / 2.0, (thrust - yaw / c) / 2.0);
        let u = [
            (b - pitch / l) / 2.0,
            (a + roll / l) / 2.0,
            (b + pitch / l) / 2.0,
            (a - roll / l) / 2.0,
        ];
        if let Err(e) = plant.step(u, 1e-3) {
            unreachable!("a finite thrust at a valid period steps: {e}");
        }
    }
    flight
}

/// What [`attitude_held_flight`] returns.
#[derive(Debug, Clone)]
pub struct AttitudeHeldFlight {
    /// The airframe.
    pub params: plant::Params,
    /// The initial state (12).
    pub start: Vec<f64>,
    /// Each step's sample and the thrust applied over the period before it.
    pub samples: Vec<(plant::Measurement, [f64; 4])>,
    /// Each step's true state.
    pub truth: Vec<[f64; 12]>,
}

impl AttitudeHeldFlight {
    /// Step `k`'s sample as it arrives `lag` periods late (stamped when taken); none before.
    pub fn late_sample(&self, k: usize, lag: usize) -> plant::Measurement {
        if k >= lag {
            let mut m = self.samples[k - lag].0;
            m.taken = Some((k - lag) as f64 * 1e-3);
            m
        } else {
            plant::Measurement::from_flat(&[0.0; 10], [false; 4])
        }
    }
}

/// The delayed EKF's cost, µs an update, with its present carried (the default) and re-propagated
/// from the horizon at every step, at `lag` periods of latency, on the same flight of `steps`
/// steps; the two alternate in blocks of 500 steps so that a busy machine weighs on both alike.
pub fn delayed_ekf_cost(lag: usize, steps: usize) -> (f64, f64) {
    let flight = attitude_held_flight(steps);
    let std0 = [
        0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.005, 0.005, 0.005, 0.01, 0.01, 0.01,
    ];
    let make = |re_propagate: bool| {
        crate::DelayedEkf::new(
            &flight.params,
            1e-3,
            &flight.start,
            &std0,
            crate::EkfConfig {
                re_propagate,
                ..crate::EkfConfig::default()
            },
        )
    };
    let mut filters = [make(false), make(true)];
    let mut seconds = [0.0; 2];
    for block in (0..steps).collect::<Vec<_>>().chunks(500) {
        for (f, s) in filters.iter_mut().zip(seconds.iter_mut()) {
            let t = std::time::Instant::now();
            for &k in block {
                // A refused sample is counted by the filter; the cost is what is measured here.
                let _ = f.step(k as u64, &flight.late_sample(k, lag), &flight.samples[k].1);
            }
            *s += t.elapsed().as_secs_f64();
        }
    }
    (seconds[0] / steps as f64 * 1e6, seconds[1] / steps as f64 * 1e6)
}

/// What [`gf_cost`] measures of one configuration of the GF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GfCost {
    /// Wall time of an update (predict and fuse), µs.
    pub us_per_update: f64,
    /// Time-averaged (error/σ)² summed over the 12 states against the truth (the diagonal NEES).
    pub nees: f64,
    /// Altitude and roll RMSE against the truth, m and rad.
    pub altitude_rmse: f64,
    /// Roll RMSE, rad.
    pub roll_rmse: f64,
}

/// The GF's cost and accuracy with each of `configs` (a configuration and the white acceleration
/// of its model's consistent process noise, m/s² per √Hz), on the same attitude-held flight of
/// `steps` steps; the filters
/// alternate in blocks of 500 steps so that a busy machine weighs on all alike. The first second
/// is left out of the errors (the filters start 5 cm off).
pub fn gf_cost(configs: &[(crate::GeneticConfig, f64)], steps: usize) -> Vec<GfCost> {
    let flight = attitude_held_flight(steps);
    let std0 = [
        0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.005, 0.005, 0.005, 0.01, 0.01, 0.01,
    ];
    let mut filters: Vec<_> = configs
        .iter()
        .map(|(c, accel)| {
            let model = crate::quad::QuadModel::new(&flight.params, 1e-3).with_consistent_noise(*accel);
            crate::GeneticFilter::new(model, *c, &flight.start, &std0, 1e-3, 7)
        })
        .collect();
    let mut seconds = vec![0.0; configs.len()];
    let mut sums = vec![(0.0, 0.0, 0.0, 0usize); configs.len()];
    let mut z = [0.0; crate::quad::MEAS_DIM];
    let mut present = [false; crate::quad::MEAS_DIM];
    for block in (0..steps).collect::<Vec<_>>().chunks(500) {
        for ((f, s), sum) in filters.iter_mut().zip(seconds.iter_mut()).zip(sums.iter_mut()) {
            for &k in block {
                let (m, u) = &flight.samples[k];
                crate::quad::to_vector(m, &mut z, &mut present);
                let t = std::time::Instant::now();
                if k > 0 {
                    f.predict(u);
                }
                f.update(Some(Meas {
                    z: &z,
                    present: &present,
                }));
                *s += t.elapsed().as_secs_f64();
                if k >= 1000 {
                    let (x, truth) = (f.estimate(), &flight.truth[k]);
                    let sigma = f.spread();
                    sum.0 += (0..12)
                        .map(|i| ((x[i] - truth[i]) / sigma[i]).powi(2))
                        .sum::<f64>();
                    sum.1 += (x[2] - truth[2]).powi(2);
                    sum.2 += (x[6] - truth[6]).powi(2);
                    sum.3 += 1;
                }
            }
        }
    }
    seconds
        .iter()
        .zip(&sums)
        .map(|(s, (nees, alt, roll, n))| {
            let n = (*n).max(1) as f64;
            GfCost {
                us_per_update: s / steps as f64 * 1e6,
                nees: nees / n,
                altitude_rmse: (alt / n).sqrt(),
                roll_rmse: (roll / n).sqrt(),
            }
        })
        .collect()
}

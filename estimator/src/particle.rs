//! The bootstrap particle filter: the line-up's baseline among the full-state filters, with the
//! innovation monitor every filter of the loop has.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::filters::{Estimator, misfit, normal};
use crate::health::HealthMonitor;
use crate::model::{Meas, Model};
use crate::snapshot::{Reader, SnapshotError, Writer};

/// The PF's regularisation kernel width, a fraction of the posterior's spread (ours: on the noisy
/// step, 0.2 left a diagonal NEES of 1.3e4, 0.5 of 5.7e3).
pub const PF_KERNEL: f64 = 0.5;

/// Bootstrap particle filter: systematic resampling when the effective sample size falls below
/// half the particles, regularised by a Gaussian kernel shaped by the weighted spread.
#[derive(Debug, Clone)]
pub struct Particle<M: Model> {
    model: M,
    k: u64,
    n: usize,
    particles: Vec<f64>,
    weights: Vec<f64>,
    mean: Vec<f64>,
    rng: ChaCha8Rng,
    scratch: Vec<f64>,
    zbuf: Vec<f64>,
    /// Log-weights of the update being made (kept: no allocation per step).
    logw: Vec<f64>,
    /// The regularisation kernel's standard deviation per state.
    kernel: Vec<f64>,
    /// The innovations' monitor, from [`Particle::watching`].
    watch: Option<HealthMonitor>,
    /// The predicted measurement's weighted mean and second moment per component (work space).
    zmean: Vec<f64>,
    zsq: Vec<f64>,
}

impl<M: Model + Send> Particle<M> {
    /// `count` particles drawn around x0, every draw from `seed`.
    pub fn new(model: M, count: usize, x0: &[f64], std0: &[f64], seed: u64) -> Self {
        let dim = x0.len();
        let zdim = model.meas_dim();
        let mut f = Self {
            model,
            k: 0,
            n: count.max(1),
            particles: Vec::new(),
            weights: Vec::new(),
            mean: vec![0.0; dim],
            rng: ChaCha8Rng::seed_from_u64(seed),
            scratch: Vec::new(),
            logw: vec![0.0; count.max(1)],
            zbuf: vec![0.0; zdim],
            kernel: vec![0.0; dim],
            watch: None,
            zmean: vec![0.0; zdim],
            zsq: vec![0.0; zdim],
        };
        f.reset(x0, std0);
        f
    }

    /// The same filter watching its innovations (stepped at period `h`, s), so that it says when it
    /// has lost the vehicle (the health flag), as the EKF and the GF do. It watches only: the
    /// innovation-driven inflation of the EKF and the GF was tried here and masked the loss
    /// (measured, step, 400 particles: the positions followed the measurements through a ×100
    /// process noise, the velocities were 12 m/s off at a 5 % mass error, and at 15 % the estimate
    /// was lost with the flag never raised: the inflated prior called every innovation normal).
    pub fn watching(mut self, h: f64) -> Self {
        self.watch = Some(HealthMonitor::new(h));
        self
    }

    /// The prior's normalised innovation per present component (ν² over the cloud's predicted
    /// variance plus r²) into the monitor.
    fn watch_innovations(&mut self, meas: &Meas<'_>) {
        let Some(health) = self.watch.as_mut() else {
            return;
        };
        let d = self.mean.len();
        self.zmean.fill(0.0);
        self.zsq.fill(0.0);
        for (i, w) in self.weights.iter().enumerate() {
            self.model
                .measure(&self.particles[i * d..(i + 1) * d], &mut self.zbuf);
            for (c, z) in self.zbuf.iter().enumerate() {
                self.zmean[c] += w * z;
                self.zsq[c] += w * z * z;
            }
        }
        let r = self.model.r_std();
        for c in (0..self.zbuf.len()).filter(|c| meas.present[*c]) {
            let var = (self.zsq[c] - self.zmean[c] * self.zmean[c]).max(0.0);
            let s = var + r[c] * r[c];
            let nu = meas.z[c] - self.zmean[c];
            if s > 0.0 && s.is_finite() {
                health.observe(c, nu * nu / s);
            }
        }
        health.end_step();
    }

    fn recompute_mean(&mut self) {
        let d = self.mean.len();
        self.mean.iter_mut().for_each(|m| *m = 0.0);
        for (i, w) in self.weights.iter().enumerate() {
            for j in 0..d {
                self.mean[j] += w * self.particles[i * d + j];
            }
        }
    }
}

impl<M: Model + Send> Estimator for Particle<M> {
    fn name(&self) -> &'static str {
        "pf"
    }
    fn snapshot(&self) -> Vec<u8> {
        let mut w = Writer::new("pf");
        w.u64(self.k);
        w.f64s(&self.particles);
        w.f64s(&self.weights);
        w.f64s(&self.mean);
        w.rng(&self.rng);
        self.model.save(&mut w);
        if let Some(health) = &self.watch {
            health.save(&mut w);
        }
        w.finish()
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = Reader::new(bytes, "pf")?;
        self.k = r.u64()?;
        r.f64s("particles", &mut self.particles)?;
        r.f64s("weights", &mut self.weights)?;
        r.f64s("mean", &mut self.mean)?;
        self.rng = r.rng()?;
        self.model.load(&mut r)?;
        if let Some(health) = self.watch.as_mut() {
            health.load(&mut r)?;
        }
        r.finish()
    }
    fn health(&self) -> Option<crate::Health> {
        self.watch.as_ref().map(HealthMonitor::health)
    }
    fn predict(&mut self, u: &[f64]) {
        self.k += 1;
        let d = self.mean.len();
        for i in 0..self.n {
            let x = &mut self.particles[i * d..(i + 1) * d];
            self.model.propagate(self.k, x, u);
            for (j, xj) in x.iter_mut().enumerate() {
                *xj += self.model.q_std()[j] * normal(&mut self.rng);
            }
        }
        self.recompute_mean();
    }
    fn update(&mut self, meas: Option<Meas<'_>>) {
        // Every component missing: predict only (resampling on equal weights only loses diversity).
        let Some(meas) = meas.filter(|m| m.present.iter().any(|p| *p)) else {
            return;
        };
        self.watch_innovations(&meas);
        let d = self.mean.len();
        let (model, particles, zbuf, logw) = (&self.model, &self.particles, &mut self.zbuf, &mut self.logw);
        // The weights carry over between resamplings: w ∝ w_prev · likelihood.
        let prev = &self.weights;
        for (i, l) in logw.iter_mut().enumerate() {
            *l = prev[i].max(1e-300).ln() - 0.5 * misfit(model, &particles[i * d..(i + 1) * d], &meas, zbuf);
        }
        let max = logw.iter().fold(f64::NEG_INFINITY, |m, v| m.max(*v));
        logw.iter_mut().for_each(|v| *v = (*v - max).exp());
        let sum: f64 = logw.iter().sum();
        if !(sum > 0.0 && sum.is_finite()) {
            return;
        }
        for (w, l) in self.weights.iter_mut().zip(logw.iter()) {
            *w = l / sum;
        }
        self.recompute_mean();
        // Resample only when the effective sample size falls below half the particles: resampling
        // every step throws away diversity the weights still hold.
        let ess = 1.0 / self.weights.iter().map(|w| w * w).sum::<f64>();
        if ess >= 0.5 * self.n as f64 {
            return;
        }
        // The weighted spread per state before resampling: the regularisation kernel's shape,
        // floored at the process noise (a posterior on one particle has no spread to copy).
        for j in 0..d {
            let var: f64 = (0..self.n)
                .map(|i| self.weights[i] * (self.particles[i * d + j] - self.mean[j]).powi(2))
                .sum();
            self.kernel[j] = var.max(0.0).sqrt().max(self.model.q_std()[j]);
        }
        // Systematic resampling: one uniform draw, N evenly spaced pointers.
        let start: f64 = self.rng.random::<f64>() / self.n as f64;
        self.scratch.clear();
        let (mut c, mut i) = (self.weights[0], 0);
        for k in 0..self.n {
            let ptr = start + k as f64 / self.n as f64;
            while ptr > c && i + 1 < self.n {
                i += 1;
                c += self.weights[i];
            }
            self.scratch
                .extend_from_slice(&self.particles[i * d..(i + 1) * d]);
        }
        std::mem::swap(&mut self.particles, &mut self.scratch);
        self.weights.iter_mut().for_each(|w| *w = 1.0 / self.n as f64);
        // Regularised resampling with a variance-preserving kernel (Liu & West's shrinkage): each
        // copy is pulled towards the mean by a = √(1 − h²) and moved by h times the posterior's
        // spread, so mean and variance stay what the weights said while copies of one particle
        // part. A plain kernel of the Gaussian-optimal bandwidth (0.73 here, 12 states, 40
        // particles) at every 1 ms resampling inflated the cloud without bound (measured).
        let hb = PF_KERNEL;
        let a = (1.0 - hb * hb).max(0.0).sqrt();
        for particle in self.particles.chunks_exact_mut(d) {
            for ((x, m), k) in particle.iter_mut().zip(&self.mean).zip(&self.kernel) {
                *x = a * *x + (1.0 - a) * m + hb * k * normal(&mut self.rng);
            }
        }
        self.recompute_mean();
    }
    fn estimate(&self) -> &[f64] {
        &self.mean
    }
    fn spread(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.mean.len()];
        self.spread_into(&mut out);
        out
    }
    fn spread_into(&self, out: &mut [f64]) {
        // Weighted: between resamplings the weights are not equal.
        let d = self.mean.len();
        for (j, o) in out.iter_mut().enumerate() {
            let var: f64 = (0..self.n)
                .map(|i| self.weights[i] * (self.particles[i * d + j] - self.mean[j]).powi(2))
                .sum();
            *o = var.max(0.0).sqrt();
        }
    }
    fn reset(&mut self, x0: &[f64], std0: &[f64]) {
        let d = x0.len();
        self.k = 0;
        self.particles = (0..self.n * d)
            .map(|i| x0[i % d] + std0[i % d] * normal(&mut self.rng))
            .collect();
        self.weights = vec![1.0 / self.n as f64; self.n];
        self.recompute_mean();
        if let Some(health) = self.watch.as_mut() {
            *health = HealthMonitor::new(health.period());
        }
    }
}

//! The GF as an [`Estimator`]: predict, update (regeneration, the GA, the stated covariance, the
//! innovation-driven inflation), snapshot and restore.

use super::*;

impl<M: Model + Send> Estimator for GeneticFilter<M> {
    fn name(&self) -> &'static str {
        "gf"
    }

    fn predict(&mut self, u: &[f64]) {
        self.k += 1;
        let (n, np) = (self.dim(), self.cfg.population);
        cholesky(n, &self.cov, &mut self.chol);
        // Outer loop: the population generated anew around the last estimate.
        let sym = self.cfg.regeneration == Regeneration::Symmetric;
        let spread = (n as f64).sqrt();
        // The symmetric points alone carry the prior's moments (and generation 0 is drawn anew in
        // the update), so only they are propagated; the literal reading propagates every draw.
        let m = if sym { 2 * n } else { np };
        for i in 0..m {
            for j in 0..n {
                self.child[j] = if sym && i < 2 * n {
                    let sign = if i < n { spread } else { -spread };
                    if j == i % n { sign } else { 0.0 }
                } else {
                    self.rng.sample(StandardNormal)
                };
            }
            let x = &mut self.states[i * n..(i + 1) * n];
            for r in 0..n {
                x[r] = self.mean[r] + (0..=r).map(|c| self.chol[r * n + c] * self.child[c]).sum::<f64>();
            }
            self.model.propagate(self.k, x, u);
        }
        // The prior: the propagated points' mean and covariance (the symmetric points alone when
        // there are, which carry the moments exactly; all of them otherwise), Q, the inflation.
        for j in 0..n {
            self.prior[j] = (0..m).map(|i| self.states[i * n + j]).sum::<f64>() / m as f64;
        }
        let denom = if sym { m as f64 } else { (m - 1) as f64 };
        for a in 0..n {
            for b in 0..=a {
                let c = (0..m)
                    .map(|i| {
                        (self.states[i * n + a] - self.prior[a]) * (self.states[i * n + b] - self.prior[b])
                    })
                    .sum::<f64>()
                    / denom;
                self.prior_cov[a * n + b] = c;
                self.prior_cov[b * n + a] = c;
            }
        }
        let q = self.model.q_std();
        // λ on Q, not on the whole prior: multiplying the prior at every step compounds (a λ of
        // 10 for a second of late samples is 10^1000) and let the GA's search noise into the
        // velocities (0.6 m/s RMS at a 5 % mass error).
        for a in 0..n {
            self.prior_cov[a * n + a] += q[a] * q[a] * self.inflation;
        }
        self.mean.copy_from_slice(&self.prior);
        self.cov.copy_from_slice(&self.prior_cov);
        self.predicted = true;
    }

    fn update(&mut self, meas: Option<Meas<'_>>) {
        let Some(meas) = meas.filter(|m| m.present.iter().any(|p| *p)) else {
            return;
        };
        if !self.predicted {
            // The first measurement: the initial estimate is the prior.
            self.prior.copy_from_slice(&self.mean);
            self.prior_cov.copy_from_slice(&self.cov);
        }
        let propagated = std::mem::replace(&mut self.predicted, false);
        self.watch_innovations(&meas);
        self.generation_zero(&meas, propagated);
        self.evaluate(&meas);
        self.evolve(&meas);
        self.mean_of_last_generation();
        self.state_covariance(&meas);
        self.add_search_error();
    }

    fn estimate(&self) -> &[f64] {
        &self.mean
    }

    fn spread(&self) -> Vec<f64> {
        let n = self.dim();
        (0..n).map(|i| self.cov[i * n + i].max(0.0).sqrt()).collect()
    }

    fn spread_into(&self, out: &mut [f64]) {
        let n = self.dim();
        for (i, o) in out.iter_mut().enumerate().take(n) {
            *o = self.cov[i * n + i].max(0.0).sqrt();
        }
    }

    fn health(&self) -> Option<crate::Health> {
        Some(self.health.health())
    }

    fn reset(&mut self, x0: &[f64], std0: &[f64]) {
        let n = x0.len();
        self.k = 0;
        self.mean.copy_from_slice(x0);
        self.cov.fill(0.0);
        for i in 0..n {
            self.cov[i * n + i] = std0[i] * std0[i];
        }
        self.inflation = 1.0;
        self.predicted = false;
        self.health = HealthMonitor::new(self.health_period());
    }

    fn snapshot(&self) -> Vec<u8> {
        let mut w = Writer::new("gf");
        w.u64(self.k);
        w.f64s(&self.mean);
        w.f64s(&self.cov);
        w.f64s(&self.prior);
        w.f64s(&self.prior_cov);
        w.f64s(&self.states);
        w.f64s(&[self.inflation]);
        w.u64(u64::from(self.predicted));
        self.health.save(&mut w);
        w.rng(&self.rng);
        self.model.save(&mut w);
        w.finish()
    }

    fn restore(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = Reader::new(bytes, "gf")?;
        self.k = r.u64()?;
        r.f64s("mean", &mut self.mean)?;
        r.f64s("covariance", &mut self.cov)?;
        r.f64s("prior", &mut self.prior)?;
        r.f64s("prior covariance", &mut self.prior_cov)?;
        r.f64s("population", &mut self.states)?;
        let mut l = [0.0];
        r.f64s("inflation", &mut l)?;
        self.inflation = l[0];
        self.predicted = r.u64()? == 1;
        self.health.load(&mut r)?;
        self.rng = r.rng()?;
        self.model.load(&mut r)?;
        r.finish()
    }
}

/// The phases of [`Estimator::update`] for the GF, in the order it runs them.
impl<M: Model + Send> GeneticFilter<M> {
    /// The prior's Cholesky factor and generation 0 in whitened coordinates (ξ with L⁻ξ = x − m⁻).
    fn generation_zero(&mut self, meas: &Meas<'_>, propagated: bool) {
        let (n, np) = (self.dim(), self.cfg.population);
        cholesky(n, &self.prior_cov, &mut self.prior_chol);
        // Generation 0: the propagated individuals whitened (solve L⁻ξ = x − m⁻), or before any
        // prediction draws from the prior; and the prior mean itself (ξ = 0) in place of the last.
        if self.cfg.regeneration == Regeneration::Random && propagated {
            // The literal reading: generation 0 is the propagated draws (whitened: L⁻ξ = x − m⁻).
            for i in 0..np {
                for r in 0..n {
                    let s: f64 = (0..r)
                        .map(|c| self.prior_chol[r * n + c] * self.xi[i * n + c])
                        .sum();
                    self.xi[i * n + r] =
                        (self.states[i * n + r] - self.prior[r] - s) / self.prior_chol[r * n + r];
                }
            }
        } else {
            // The search region: per whitened coordinate j, how far the measurement can move the
            // mode, sqrt(d_j / (1 + d_j)) with d_j = Σ_r G_rj² (the share of the prior variance the
            // sample removes), times `search_scale`. At 1 kHz a sample moves the mode by a few
            // hundredths of the prior's σ; a population spread over the whole prior has its mean
            // scattered by σ/√N, more than the correction itself (measured on a 12-state linear
            // update: a GA error of 1.7× the Kalman correction; with the region, 0.6×).
            self.jacobian_into_g(true);
            let nz = self.zbuf.len();
            for j in 0..n {
                let d: f64 = (0..nz)
                    .filter(|r| meas.present[*r])
                    .map(|r| self.g[r * n + j].powi(2))
                    .sum();
                self.scale[j] = self.cfg.search_scale * (d / (1.0 + d)).sqrt();
            }
            // Generation 0, regenerated for this measurement: mirrored pairs around the prior mean
            // (so its mean is the prior's exactly).
            for i in 0..np {
                for j in 0..n {
                    self.xi[i * n + j] = if i % 2 == 1 {
                        -self.xi[(i - 1) * n + j]
                    } else {
                        self.scale[j] * self.rng.sample::<f64, _>(StandardNormal)
                    };
                }
            }
        }
        // And the prior mean itself as the last individual.
        self.xi[(np - 1) * n..].fill(0.0);
    }

    /// The generations of the GA: ranking, per-coordinate mutation from the generation's spread,
    /// elites kept, the rest bred by tournament selection, blend crossover and mutation.
    fn evolve(&mut self, meas: &Meas<'_>) {
        let (n, np) = (self.dim(), self.cfg.population);
        let mut child = std::mem::take(&mut self.child);
        for _ in 0..self.cfg.generations {
            // The ranking from scratch each time (a stable sort of the last one would make ties
            // depend on memory a snapshot does not keep).
            self.order.clear();
            self.order.extend(0..np);
            self.order.sort_by(|a, b| self.cost[*a].total_cmp(&self.cost[*b]));
            // The generation's spread per whitened coordinate sets that coordinate's mutation
            // (one pass over the individuals, contiguous: `scale` holds the sums, `mutation` the
            // sums of squares until they become the spread).
            self.scale.fill(0.0);
            self.mutation.fill(0.0);
            for ind in self.xi.chunks_exact(n) {
                for j in 0..n {
                    self.scale[j] += ind[j];
                    self.mutation[j] += ind[j] * ind[j];
                }
            }
            for j in 0..n {
                let mu = self.scale[j] / np as f64;
                let var = (self.mutation[j] / np as f64 - mu * mu).max(0.0);
                self.mutation[j] = self.cfg.mutation_scale * var.sqrt();
            }
            let elites = self.cfg.elites.min(np);
            for e in 0..elites {
                let i = self.order[e];
                self.next[e * n..(e + 1) * n].copy_from_slice(&self.xi[i * n..(i + 1) * n]);
            }
            for slot in elites..np {
                let (a, b) = (self.select(), self.select());
                let blend = self.rng.random::<f64>() < self.cfg.crossover;
                let alpha: f64 = self.rng.random();
                for (j, c) in child.iter_mut().enumerate() {
                    let (xa, xb) = (self.xi[a * n + j], self.xi[b * n + j]);
                    *c = if blend {
                        alpha * xa + (1.0 - alpha) * xb
                    } else {
                        xa
                    };
                    *c += self.mutation[j] * self.rng.sample::<f64, _>(StandardNormal);
                }
                self.next[slot * n..(slot + 1) * n].copy_from_slice(&child);
            }
            std::mem::swap(&mut self.xi, &mut self.next);
            self.evaluate(meas);
        }
        self.child = child;
    }

    /// The estimate: the mean of the last generation, back in state space.
    fn mean_of_last_generation(&mut self) {
        let (n, np) = (self.dim(), self.cfg.population);
        let mut child = std::mem::take(&mut self.child);
        child.fill(0.0);
        for i in 0..np {
            for j in 0..n {
                child[j] += self.xi[i * n + j] / np as f64;
            }
        }
        for r in 0..n {
            self.mean[r] = self.prior[r]
                + (0..=r)
                    .map(|c| self.prior_chol[r * n + c] * child[c])
                    .sum::<f64>();
        }
        self.child = child;
    }

    /// The stated covariance from the curvature of the cost at the estimate.
    fn state_covariance(&mut self, meas: &Meas<'_>) {
        let n = self.dim();
        // The stated covariance: P⁺ = L⁻ (I + GᵀG)⁻¹ L⁻ᵀ, the curvature of the cost at the estimate.
        self.jacobian_into_g(true);
        let nz = self.zbuf.len();
        for a in 0..n {
            for b in 0..=a {
                let mut s = if a == b { 1.0 } else { 0.0 };
                for r in (0..nz).filter(|r| meas.present[*r]) {
                    s += self.g[r * n + a] * self.g[r * n + b];
                }
                self.info[a * n + b] = s;
                self.info[b * n + a] = s;
            }
        }
        cholesky(n, &self.info, &mut self.info_chol);
        // W = L⁻ · C⁻ᵀ where C Cᵀ = I + GᵀG, so P⁺ = W Wᵀ. Solve row by row: W Cᵀ = L⁻, i.e. for each
        // row w of W, C w = (row of L⁻) — forward substitution; `states` is free work space now.
        for r in 0..n {
            for c in 0..n {
                let s: f64 = (0..c)
                    .map(|k| self.info_chol[c * n + k] * self.states[r * n + k])
                    .sum();
                self.states[r * n + c] = (self.prior_chol[r * n + c] - s) / self.info_chol[c * n + c];
            }
        }
        for a in 0..n {
            for b in 0..=a {
                let v: f64 = (0..n)
                    .map(|k| self.states[a * n + k] * self.states[b * n + k])
                    .sum();
                self.cov[a * n + b] = v;
                self.cov[b * n + a] = v;
            }
        }
    }

    fn add_search_error(&mut self) {
        let (n, np) = (self.dim(), self.cfg.population);
        // The GA's own search error: the last generation's mean is a mean of N individuals whose
        // scatter is the generation's covariance D, so it is off the mode by about D/N (in the
        // whitened coordinates); stated as L⁻ D L⁻ᵀ / N on top of the curvature's P⁺. Without it the
        // filter would claim the precision of an exact mode while its selection noise, at 1 kHz
        // larger than a step's correction, accumulates unseen (measured: position NEES 20 per state).
        for j in 0..n {
            self.child[j] = 0.0;
        }
        for ind in self.xi.chunks_exact(n) {
            for j in 0..n {
                self.child[j] += ind[j] / np as f64;
            }
        }
        self.info.fill(0.0);
        for ind in self.xi.chunks_exact(n) {
            for a in 0..n {
                let da = ind[a] - self.child[a];
                for b in 0..=a {
                    self.info[a * n + b] += da * (ind[b] - self.child[b]);
                }
            }
        }
        let norm = (np * np) as f64;
        for a in 0..n {
            for b in 0..=a {
                let d = self.info[a * n + b] / norm;
                self.info[a * n + b] = d;
                self.info[b * n + a] = d;
            }
        }
        // states ← L⁻ D (row r: Σ_k L⁻_rk D_kc), then cov += states · L⁻ᵀ.
        for r in 0..n {
            for c in 0..n {
                self.states[r * n + c] = (0..=r)
                    .map(|k| self.prior_chol[r * n + k] * self.info[k * n + c])
                    .sum();
            }
        }
        for a in 0..n {
            for b in 0..=a {
                let v: f64 = (0..=b)
                    .map(|k| self.states[a * n + k] * self.prior_chol[b * n + k])
                    .sum();
                self.cov[a * n + b] += v;
                if a != b {
                    self.cov[b * n + a] += v;
                }
            }
        }
    }
}

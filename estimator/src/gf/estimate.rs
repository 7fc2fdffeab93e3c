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
            let x = &mut self.states[i * n..(i + 1) * n];
            if sym {
                // m ± √n·(column j of L): the column is row j of Lᵀ, zero above the diagonal.
                let (j, sign) = if i < n { (i, spread) } else { (i - n, -spread) };
                x.copy_from_slice(&self.mean);
                for r in j..n {
                    x[r] += sign * self.chol[r * n + j];
                }
            } else {
                for c in self.child.iter_mut() {
                    *c = self.rng.sample(StandardNormal);
                }
                x.copy_from_slice(&self.mean);
                for r in 0..n {
                    let row = &self.chol[r * n..r * n + r + 1];
                    x[r] += row.iter().zip(&self.child).map(|(l, e)| l * e).sum::<f64>();
                }
            }
            self.model.propagate(self.k, x, u);
        }
        // The prior: the propagated points' mean and covariance (the symmetric points alone when
        // there are, which carry the moments exactly; all of them otherwise), Q, the inflation.
        self.prior.fill(0.0);
        for x in self.states[..m * n].chunks_exact(n) {
            for (p, v) in self.prior.iter_mut().zip(x) {
                *p += v;
            }
        }
        for p in self.prior.iter_mut() {
            *p /= m as f64;
        }
        let denom = if sym { m as f64 } else { (m - 1) as f64 };
        // Lower triangle accumulated point by point (contiguous rows), then mirrored.
        self.prior_cov.fill(0.0);
        for x in self.states[..m * n].chunks_exact(n) {
            for (d, (v, p)) in self.xbuf.iter_mut().zip(x.iter().zip(&self.prior)) {
                *d = v - p;
            }
            for a in 0..n {
                let da = self.xbuf[a];
                let row = &mut self.prior_cov[a * n..a * n + a + 1];
                for (c, db) in row.iter_mut().zip(&self.xbuf) {
                    *c += da * db;
                }
            }
        }
        for a in 0..n {
            for b in 0..=a {
                let c = self.prior_cov[a * n + b] / denom;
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
        self.ga = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(self.rng.random());
        self.set_measurement(&meas);
        self.watch_innovations(&meas);
        self.generation_zero(&meas, propagated);
        self.evaluate();
        if self.seed_holds() {
            // Nothing in generation 0 beats the linearised mode: it is the estimate, and the
            // covariance is its Laplace one (no search error: no search moved it).
            Self::to_state(&self.prior, &self.prior_chol_t, &self.seed_xi, &mut self.mean);
            self.state_covariance(&meas);
            return;
        }
        self.evolve();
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
        for r in 0..n {
            for c in 0..n {
                self.prior_chol_t[c * n + r] = self.prior_chol[r * n + c];
            }
        }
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
            // The mean is the prior here: H at the prior is in `hjac` (watch_innovations).
            self.whiten();
            match self.cfg.seed {
                Seed::Linearised => self.seed_at_linearised_mode(meas),
                Seed::Prior => self.seed_at_prior(meas),
            }
        }
    }

    /// Generation 0 around the prior mean ([`Seed::Prior`]), the prior mean the last individual.
    fn seed_at_prior(&mut self, meas: &Meas<'_>) {
        let (n, np) = (self.dim(), self.cfg.population);
        // The search region: per whitened coordinate j, how far the measurement can move the
        // mode, sqrt(d_j / (1 + d_j)) with d_j = Σ_r G_rj² (the share of the prior variance the
        // sample removes), times `search_scale`. At 1 kHz a sample moves the mode by a few
        // hundredths of the prior's σ; a population spread over the whole prior has its mean
        // scattered by σ/√N, more than the correction itself (measured on a 12-state linear
        // update: a GA error of 1.7× the Kalman correction; with the region, 0.6×).
        let nz = self.zbuf.len();
        for j in 0..n {
            let d: f64 = (0..nz)
                .filter(|r| meas.present[*r])
                .map(|r| self.g[r * n + j].powi(2))
                .sum();
            self.scale[j] = self.cfg.search_scale * (d / (1.0 + d)).sqrt();
        }
        // Mirrored pairs around the prior mean (so its mean is the prior's exactly).
        for i in 0..np {
            for j in 0..n {
                self.xi[i * n + j] = if i % 2 == 1 {
                    -self.xi[(i - 1) * n + j]
                } else {
                    self.scale[j] * self.ga.sample::<f64, _>(StandardNormal)
                };
            }
        }
        self.xi[(np - 1) * n..].fill(0.0);
    }

    /// Generation 0 around the mode of the cost linearised at the prior ([`Seed::Linearised`]):
    /// with G the whitened Jacobian at m⁻ (in `g`) and ρ = R^{-1/2}(z − h(m⁻)), the mode is
    /// ξ* = (I + GᵀG)⁻¹Gᵀρ and the linearisation's posterior N(ξ*, (I + GᵀG)⁻¹); mirrored pairs
    /// ξ* ± s·C⁻ᵀε (C Cᵀ = I + GᵀG, ε standard normal), ξ* itself the last individual.
    fn seed_at_linearised_mode(&mut self, meas: &Meas<'_>) {
        let (n, np, nz) = (self.dim(), self.cfg.population, self.zbuf.len());
        self.information(meas);
        // h(m⁻) is in `zbuf` since watch_innovations (nothing since has measured).
        let rs = self.model.r_std();
        // Gᵀρ into seed_xi, then the two triangular solves in place.
        self.seed_xi.fill(0.0);
        for r in (0..nz).filter(|r| meas.present[*r]) {
            let rho = (meas.z[r] - self.zbuf[r]) / rs[r];
            for j in 0..n {
                self.seed_xi[j] += self.g[r * n + j] * rho;
            }
        }
        let c = &self.info_chol;
        for i in 0..n {
            let s: f64 = (0..i).map(|k| c[i * n + k] * self.seed_xi[k]).sum();
            self.seed_xi[i] = (self.seed_xi[i] - s) / c[i * n + i];
        }
        for i in (0..n).rev() {
            let s: f64 = (i + 1..n).map(|k| c[k * n + i] * self.seed_xi[k]).sum();
            self.seed_xi[i] = (self.seed_xi[i] - s) / c[i * n + i];
        }
        let scale = self.cfg.posterior_scale;
        for i in (0..np).step_by(2) {
            // y = C⁻ᵀε by back substitution (Cᵀ upper triangular), in `child`.
            for j in 0..n {
                self.child[j] = self.ga.sample(StandardNormal);
            }
            for j in (0..n).rev() {
                let s: f64 = (j + 1..n).map(|k| c[k * n + j] * self.child[k]).sum();
                self.child[j] = (self.child[j] - s) / c[j * n + j];
            }
            for j in 0..n {
                let d = scale * self.child[j];
                self.xi[i * n + j] = self.seed_xi[j] + d;
                if i + 1 < np {
                    self.xi[(i + 1) * n + j] = self.seed_xi[j] - d;
                }
            }
        }
        self.xi[(np - 1) * n..].copy_from_slice(&self.seed_xi);
    }

    /// With [`Seed::Linearised`]: whether no individual of generation 0 has a cost lower than the
    /// linearised mode's (the last individual) by [`GeneticConfig::tolerance`] or more. Where h is
    /// linear the mode of the cost is the linearised one, which no individual can beat, and a
    /// generation bred from its neighbours could only move the estimate off it at random: at
    /// 1 kHz that random move, stated as the search error, was a process noise of 0.2 % of the
    /// posterior variance a step (16 individuals at a quarter of the posterior σ), and the spiral's
    /// velocity error was 3.7× the EKF's.
    fn seed_holds(&self) -> bool {
        if self.cfg.seed != Seed::Linearised || self.cfg.regeneration == Regeneration::Random {
            return false;
        }
        let np = self.cfg.population;
        let seed = self.cost[np - 1];
        !self.cost[..np - 1]
            .iter()
            .any(|c| *c <= seed - self.cfg.tolerance)
    }

    /// The generations of the GA: ranking, per-coordinate mutation from the generation's spread,
    /// elites kept, the rest bred by tournament selection, blend crossover and mutation.
    fn evolve(&mut self) {
        let (n, np) = (self.dim(), self.cfg.population);
        let mut child = std::mem::take(&mut self.child);
        let best_cost = |cost: &[f64]| cost.iter().copied().fold(f64::INFINITY, f64::min);
        let mut best = best_cost(&self.cost);
        for _ in 0..self.cfg.generations {
            // The elites, best first, ties to the lower index (what a stable sort's head would be;
            // only the head is needed, so a scan per elite rather than a sort of all).
            let elites = self.cfg.elites.min(np);
            self.order.clear();
            for _ in 0..elites {
                let mut best = None::<usize>;
                for i in 0..np {
                    if self.order.contains(&i) {
                        continue;
                    }
                    if best.is_none_or(|b| self.cost[i].total_cmp(&self.cost[b]).is_lt()) {
                        best = Some(i);
                    }
                }
                self.order.extend(best);
            }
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
            for e in 0..elites {
                let i = self.order[e];
                self.next[e * n..(e + 1) * n].copy_from_slice(&self.xi[i * n..(i + 1) * n]);
            }
            for slot in elites..np {
                let (a, b) = (self.select(), self.select());
                let blend = self.ga.random::<f64>() < self.cfg.crossover;
                let alpha: f64 = self.ga.random();
                for (j, c) in child.iter_mut().enumerate() {
                    let (xa, xb) = (self.xi[a * n + j], self.xi[b * n + j]);
                    *c = if blend {
                        alpha * xa + (1.0 - alpha) * xb
                    } else {
                        xa
                    };
                    *c += self.mutation[j] * self.ga.sample::<f64, _>(StandardNormal);
                }
                self.next[slot * n..(slot + 1) * n].copy_from_slice(&child);
            }
            std::mem::swap(&mut self.xi, &mut self.next);
            self.evaluate();
            // Stop when the best stopped improving: the elites hold it, and more generations only
            // narrow the population around it (the search error they would remove is stated).
            let now = best_cost(&self.cost);
            let improved = best - now;
            best = now;
            if improved.is_nan() || improved < self.cfg.tolerance {
                break;
            }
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
        Self::to_state(&self.prior, &self.prior_chol_t, &child, &mut self.mean);
        self.child = child;
    }

    /// The stated covariance from the curvature of the cost at the estimate.
    fn state_covariance(&mut self, meas: &Meas<'_>) {
        let n = self.dim();
        // The stated covariance: P⁺ = L⁻ (I + GᵀG)⁻¹ L⁻ᵀ, the curvature of the cost: at the
        // prior with the linearised seed, whose factorisation is reused (the EKF's choice, H at the
        // prior; the two differ by the curvature of h over one step's correction), at the
        // estimate otherwise.
        if self.cfg.seed == Seed::Prior || self.cfg.regeneration == Regeneration::Random {
            self.jacobian(true);
            self.whiten();
            self.information(meas);
        }
        // W = L⁻ · C⁻ᵀ where C Cᵀ = I + GᵀG, so P⁺ = W Wᵀ. Solve row by row: W Cᵀ = L⁻, i.e. for each
        // row w of W, C w = (row of L⁻) — forward substitution; `states` is free work space now.
        let w = &mut self.states[..n * n];
        for (wrow, lrow) in w.chunks_exact_mut(n).zip(self.prior_chol.chunks_exact(n)) {
            for c in 0..n {
                let crow = &self.info_chol[c * n..c * n + c];
                let s: f64 = crow.iter().zip(&wrow[..c]).map(|(a, b)| a * b).sum();
                wrow[c] = (lrow[c] - s) / self.info_chol[c * n + c];
            }
        }
        for a in 0..n {
            for b in 0..=a {
                let (ra, rb) = (&w[a * n..(a + 1) * n], &w[b * n..(b + 1) * n]);
                let v: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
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
        self.child.fill(0.0);
        for ind in self.xi.chunks_exact(n) {
            for (c, v) in self.child.iter_mut().zip(ind) {
                *c += v / np as f64;
            }
        }
        self.info.fill(0.0);
        for ind in self.xi.chunks_exact(n) {
            for (d, (v, c)) in self.xbuf.iter_mut().zip(ind.iter().zip(&self.child)) {
                *d = v - c;
            }
            for a in 0..n {
                let da = self.xbuf[a];
                for (i, db) in self.info[a * n..a * n + a + 1].iter_mut().zip(&self.xbuf) {
                    *i += da * db;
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
        // Row r of L⁻D is Σ_k L⁻_rk·(row k of D): axpys over contiguous rows.
        for (r, (srow, lrow)) in self.states[..n * n]
            .chunks_exact_mut(n)
            .zip(self.prior_chol.chunks_exact(n))
            .enumerate()
        {
            srow.fill(0.0);
            for (k, l) in lrow[..=r].iter().enumerate() {
                for (sc, d) in srow.iter_mut().zip(&self.info[k * n..(k + 1) * n]) {
                    *sc += l * d;
                }
            }
        }
        for a in 0..n {
            for b in 0..=a {
                let (ra, rb) = (
                    &self.states[a * n..a * n + b + 1],
                    &self.prior_chol[b * n..b * n + b + 1],
                );
                let v: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
                self.cov[a * n + b] += v;
                if a != b {
                    self.cov[b * n + a] += v;
                }
            }
        }
    }
}

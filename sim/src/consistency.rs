//! An estimator read against the truth and against its own stated uncertainty.
//!
//! Why here: a filter's error alone says little (a filter can be precise and wrong about how
//! precise); its normalised estimation error squared (NEES) says whether the σ it states, which a
//! controller or a fusion stage may rely on, is honest. Accumulated while flying, from each
//! [`Sample`]'s truth, estimate and σ, so nothing per step is kept.

use plant::state::{N_STATES, PHI, PSI};

use crate::Sample;

/// Running sums over a run's samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Consistency {
    /// Samples seen from `from` on.
    pub samples: u64,
    /// Samples that carried σ.
    pub with_sigma: u64,
    sq_error: [f64; N_STATES],
    sq_normalised: [f64; N_STATES],
    nees_sum: f64,
    from: f64,
}

/// What [`Consistency`] reports.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ConsistencyReport {
    /// Root-mean-square error of each state, in its unit.
    pub rmse: [f64; N_STATES],
    /// Mean (error/σ)² of each state (1 when consistent); `None` without σ.
    pub normalised: Option<[f64; N_STATES]>,
    /// Time-averaged diagonal NEES Σ(error/σ)² (12 when consistent); `None` without σ.
    pub nees: Option<f64>,
    /// The χ² 95 % band of a time average of [`ConsistencyReport::nees`] over `samples`
    /// independent draws (the band a white, consistent error would stay in; real errors are
    /// correlated in time, so this is the strictest reading).
    pub nees_band: (f64, f64),
    /// Samples averaged.
    pub samples: u64,
}

impl Consistency {
    /// Counting samples from time `from` on (after the initial transient).
    pub fn new(from: f64) -> Self {
        Self {
            samples: 0,
            with_sigma: 0,
            sq_error: [0.0; N_STATES],
            sq_normalised: [0.0; N_STATES],
            nees_sum: 0.0,
            from,
        }
    }

    /// One sample.
    pub fn push(&mut self, s: &Sample) {
        if s.t < self.from {
            return;
        }
        self.samples += 1;
        let mut e = [0.0; N_STATES];
        for (i, v) in e.iter_mut().enumerate() {
            let mut d = s.estimate.x[i] - s.truth.x[i];
            if (PHI..=PSI).contains(&i) {
                d = (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            }
            *v = d;
            self.sq_error[i] += d * d;
        }
        if let Some(sigma) = s.sigma {
            self.with_sigma += 1;
            let mut nees = 0.0;
            for i in 0..N_STATES {
                let z = (e[i] / sigma[i].max(1e-300)).powi(2);
                self.sq_normalised[i] += z;
                nees += z;
            }
            self.nees_sum += nees;
        }
    }

    /// The report so far.
    pub fn report(&self) -> ConsistencyReport {
        let n = self.samples.max(1) as f64;
        let ns = self.with_sigma.max(1) as f64;
        let has = self.with_sigma > 0 && self.with_sigma == self.samples;
        ConsistencyReport {
            rmse: self.sq_error.map(|v| (v / n).sqrt()),
            normalised: has.then(|| self.sq_normalised.map(|v| v / ns)),
            nees: has.then(|| self.nees_sum / ns),
            nees_band: chi2_band(N_STATES as f64, self.samples.max(1) as f64),
            samples: self.samples,
        }
    }
}

/// The 95 % band of the mean of `n` independent χ²(`dof`) draws, by the Wilson–Hilferty
/// approximation of χ²(n·dof) (accurate to a fraction of a percent at these sizes).
pub fn chi2_band(dof: f64, n: f64) -> (f64, f64) {
    let k = dof * n;
    let q = |z: f64| {
        let a = 2.0 / (9.0 * k);
        k * (1.0 - a + z * a.sqrt()).powi(3) / n
    };
    (q(-1.959_964), q(1.959_964))
}

#[cfg(test)]
mod tests {
    use super::chi2_band;

    #[test]
    fn the_band_matches_tabulated_chi_square_quantiles() {
        // χ²(12): 2.5 % 4.404, 97.5 % 23.337 (tables).
        let (lo, hi) = chi2_band(12.0, 1.0);
        assert!(
            (lo - 4.404).abs() < 0.05 && (hi - 23.337).abs() < 0.1,
            "{lo} {hi}"
        );
        // χ²(120)/10: 2.5 % 91.573, 97.5 % 152.211.
        let (lo, hi) = chi2_band(12.0, 10.0);
        assert!(
            (lo - 9.157).abs() < 0.01 && (hi - 15.221).abs() < 0.01,
            "{lo} {hi}"
        );
    }
}

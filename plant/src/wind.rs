//! Wind: a steady vector, discrete gusts of the 1-cosine shape, and Dryden turbulence, in the NED
//! frame, from a ChaCha8 stream of its own (so that a run with wind draws the same sensor noise
//! and roll disturbance as one without).
//!
//! ## Dryden turbulence (MIL-F-8785C §3.7.2; MIL-HDBK-1797 §4.2.3.1)
//! Each component is white noise through a shaping filter whose output has the spec's spectrum.
//! With airspeed V and scale length L, one-sided in ω (rad/s, ∫₀^∞ Φ dω = σ²):
//! - longitudinal: Φ_u(ω) = σ_u² (2L_u / πV) / (1 + (L_u ω / V)²),
//! - lateral and vertical: Φ(ω) = σ² (L / πV) (1 + 3 (L ω / V)²) / (1 + (L ω / V)²)².
//!
//! Low altitude (h < 1,000 ft, in feet as the spec writes them): L_w = h,
//! L_u = L_v = h / (0.177 + 0.000823 h)^1.2; σ_w = 0.1 W₂₀, σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4,
//! with W₂₀ the wind speed at 20 ft (6.1 m). The spec's u, v, w are along the mean wind, across it
//! and vertical; here u is along the steady wind's horizontal direction (north when it is calm),
//! v across it (to the right, seen from upwind) and w down.
//!
//! ## Discretisation
//! The filters are integrated exactly between samples: each is a linear stochastic differential
//! equation dz = F z dt + G dW, so z_{k+1} = e^{Fh} z_k + w_k with w_k ~ N(0, Q), Q = ∫₀^h e^{Fτ} G Gᵀ
//! e^{Fᵀτ} dτ (Van Loan's method). The samples then have the continuous process's variance and
//! autocorrelation exactly, at any sampling period (no Euler step to bias either), and the filters
//! start from a draw of their stationary distribution (no transient to wait for).

use nalgebra::{Matrix2, Matrix4, Vector2};
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::PlantError;

/// The most gusts a wind may list (each is evaluated at every integration stage).
pub const MAX_GUSTS: usize = 64;

/// The stream of the wind's draws (the disturbance's and the sensors' are others).
pub const STREAM_WIND: u64 = 2;

/// Feet per metre's inverse: the spec's formulas are in feet.
const FT: f64 = 0.3048;

/// A discrete gust of the 1-cosine shape (MIL-F-8785C §3.7.4): from `start` it rises over `length`
/// seconds as (v/2)(1 − cos(π (t − start) / length)) and then holds `velocity`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gust {
    /// When it starts, s.
    pub start: f64,
    /// How long it takes to reach its full velocity, s (the spec's d_m over the airspeed).
    pub length: f64,
    /// Its full velocity, NED, m/s.
    pub velocity: [f64; 3],
    /// Whether it ends: true, it falls back the same way (the full 1-cosine, 2·`length` long);
    /// false, it holds.
    #[serde(default)]
    pub returns: bool,
}

impl Gust {
    /// The gust's velocity at `t`, NED, m/s.
    pub fn at(&self, t: f64) -> [f64; 3] {
        let x = (t - self.start) / self.length;
        let shape = if x <= 0.0 || (self.returns && x >= 2.0) {
            0.0
        } else if x >= 1.0 && !self.returns {
            1.0
        } else {
            0.5 * (1.0 - (std::f64::consts::PI * x).cos())
        };
        self.velocity.map(|v| v * shape)
    }
}

/// Dryden turbulence's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dryden {
    /// Wind speed at 20 ft (6.1 m), m/s: sets the intensities (light turbulence: 15 kt, 7.7 m/s).
    pub wind_at_6m: f64,
    /// Height above ground, m (the low-altitude forms hold below 1,000 ft, 305 m).
    pub altitude: f64,
    /// Airspeed through the turbulence, m/s (Taylor's frozen field: spatial to temporal); at
    /// hover the mean wind's speed is the airspeed.
    pub airspeed: f64,
}

impl Dryden {
    /// Scale lengths (L_u, L_v, L_w), m.
    pub fn scale_lengths(&self) -> [f64; 3] {
        let h = self.altitude / FT;
        let lw = h;
        let luv = h / (0.177 + 0.000823 * h).powf(1.2);
        [luv * FT, luv * FT, lw * FT]
    }

    /// Intensities (σ_u, σ_v, σ_w), m/s.
    pub fn intensities(&self) -> [f64; 3] {
        let h = self.altitude / FT;
        let sw = 0.1 * self.wind_at_6m;
        let suv = sw / (0.177 + 0.000823 * h).powf(0.4);
        [suv, suv, sw]
    }

    /// The spec's one-sided spectrum of component `axis` (0 u, 1 v, 2 w) at ω rad/s, (m/s)²/(rad/s).
    pub fn spectrum(&self, axis: usize, omega: f64) -> f64 {
        let (l, s, v) = (
            self.scale_lengths()[axis],
            self.intensities()[axis],
            self.airspeed,
        );
        let x = (l * omega / v).powi(2);
        if axis == 0 {
            s * s * 2.0 * l / (std::f64::consts::PI * v) / (1.0 + x)
        } else {
            s * s * l / (std::f64::consts::PI * v) * (1.0 + 3.0 * x) / (1.0 + x).powi(2)
        }
    }

    fn check(&self) -> Result<(), PlantError> {
        let bad = |name, value: f64, reason: &str| PlantError::InvalidParameter {
            name,
            value,
            reason: reason.to_owned(),
        };
        if !(self.wind_at_6m.is_finite() && self.wind_at_6m >= 0.0) {
            return Err(bad(
                "dryden.wind_at_6m",
                self.wind_at_6m,
                "must be finite and ≥ 0 m/s",
            ));
        }
        if !(self.altitude.is_finite() && self.altitude > 0.0 && self.altitude <= 1000.0 * FT) {
            return Err(bad(
                "dryden.altitude",
                self.altitude,
                "must be in (0, 304.8] m: the low-altitude forms hold below 1,000 ft",
            ));
        }
        if !(self.airspeed.is_finite() && self.airspeed > 0.0) {
            return Err(bad(
                "dryden.airspeed",
                self.airspeed,
                "must be finite and > 0 m/s (the turbulence is frozen in the air the vehicle moves through)",
            ));
        }
        Ok(())
    }
}

/// The wind model's settings: what [`Wind::new`] builds. Everything off by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindSettings {
    /// Steady wind, NED, m/s (the air's velocity: [5, 0, 0] blows towards the north).
    #[serde(default)]
    pub steady: [f64; 3],
    /// Discrete gusts, added to the steady wind.
    #[serde(default)]
    pub gusts: Vec<Gust>,
    /// Dryden turbulence, added to both.
    #[serde(default)]
    pub dryden: Option<Dryden>,
    /// How often the plant samples the turbulence, s (held between samples). Default 0.01: a
    /// hundred samples a second, far above the turbulence's corner frequencies V/L (below 1 rad/s
    /// at low altitude) and the time the airframe takes to answer it.
    #[serde(default = "default_sample_period")]
    pub sample_period: f64,
}

impl Default for WindSettings {
    fn default() -> Self {
        Self {
            steady: [0.0; 3],
            gusts: Vec::new(),
            dryden: None,
            sample_period: default_sample_period(),
        }
    }
}

fn default_sample_period() -> f64 {
    0.01
}

impl WindSettings {
    /// Whether any wind blows (false: the plant is exactly the windless one).
    pub fn is_calm(&self) -> bool {
        self.steady == [0.0; 3] && self.gusts.is_empty() && self.dryden.is_none()
    }

    /// Refuses what cannot be flown, naming the key.
    pub fn check(&self) -> Result<(), PlantError> {
        let bad = |name, value: f64, reason: &str| PlantError::InvalidParameter {
            name,
            value,
            reason: reason.to_owned(),
        };
        if let Some(v) = self.steady.iter().find(|v| !v.is_finite()) {
            return Err(bad("wind.steady", *v, "must be finite"));
        }
        if !(self.sample_period.is_finite() && self.sample_period > 0.0) {
            return Err(bad(
                "wind.sample_period",
                self.sample_period,
                "must be finite and > 0 s",
            ));
        }
        if self.gusts.len() > MAX_GUSTS {
            return Err(bad(
                "wind.gusts",
                self.gusts.len() as f64,
                &format!("at most {MAX_GUSTS} gusts"),
            ));
        }
        for g in &self.gusts {
            if !g.start.is_finite() {
                return Err(bad("gust.start", g.start, "must be finite"));
            }
            if !(g.length.is_finite() && g.length > 0.0) {
                return Err(bad("gust.length", g.length, "must be finite and > 0 s"));
            }
            if let Some(v) = g.velocity.iter().find(|v| !v.is_finite()) {
                return Err(bad("gust.velocity", *v, "must be finite"));
            }
        }
        self.dryden.as_ref().map_or(Ok(()), Dryden::check)
    }
}

/// One exactly discretised shaping filter: z_{k+1} = Φ z_k + chol(Q) n_k, output c·z.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Filter {
    phi: Matrix2<f64>,
    /// Lower Cholesky factor of Q, the noise over one sample.
    q_chol: Matrix2<f64>,
    /// Lower Cholesky factor of the stationary covariance (z₀ is drawn from it).
    p_chol: Matrix2<f64>,
    c: Vector2<f64>,
    z: Vector2<f64>,
}

impl Filter {
    /// A shaping filter of time constant T = L/V whose output has variance σ², sampled every `h` s.
    fn new(first_order: bool, t: f64, sigma: f64, h: f64) -> Self {
        // Driven by unit white noise (E[dW²] = dt). First order: σ√(2T) / (1 + Ts), one state (the
        // second is fed by nothing and read by nothing). Second order:
        // σ√T · (1 + √3 T s) / (1 + Ts)² = σ√T [√3/(1 + Ts) + (1 − √3)/(1 + Ts)²], the cascade
        // z₁' = (η − z₁)/T, z₂' = (z₁ − z₂)/T. The gains make the output's variance σ², as the
        // spectra of the spec integrate to.
        let f = if first_order {
            Matrix2::new(-1.0 / t, 0.0, 0.0, -1.0 / t)
        } else {
            Matrix2::new(-1.0 / t, 0.0, 1.0 / t, -1.0 / t)
        };
        let g = Vector2::new(1.0 / t, 0.0);
        let c = if first_order {
            Vector2::new(sigma * (2.0 * t).sqrt(), 0.0)
        } else {
            let s3 = 3f64.sqrt();
            Vector2::new(sigma * t.sqrt() * s3, sigma * t.sqrt() * (1.0 - s3))
        };
        // Van Loan: exp([[−F, GGᵀ], [0, Fᵀ]] h) = [[·, Φ⁻¹Q], [0, Φᵀ]].
        let mut m = Matrix4::zeros();
        m.fixed_view_mut::<2, 2>(0, 0).copy_from(&(-f * h));
        m.fixed_view_mut::<2, 2>(0, 2).copy_from(&(g * g.transpose() * h));
        m.fixed_view_mut::<2, 2>(2, 2).copy_from(&(f.transpose() * h));
        let e = m.exp();
        let phi: Matrix2<f64> = e.fixed_view::<2, 2>(2, 2).transpose();
        let q = phi * e.fixed_view::<2, 2>(0, 2);
        let q = (q + q.transpose()) * 0.5;
        // The stationary covariance solves F P + P Fᵀ + G Gᵀ = 0; for these F, in closed form:
        // first order P₁₁ = 1/(2T); second order P = [[1, 1/2], [1/2, 1/2]] / (2T).
        let p = if first_order {
            Matrix2::new(0.5 / t, 0.0, 0.0, 0.0)
        } else {
            Matrix2::new(1.0, 0.5, 0.5, 0.5) * (0.5 / t)
        };
        Self {
            phi,
            q_chol: chol2(&q),
            p_chol: chol2(&p),
            c,
            z: Vector2::zeros(),
        }
    }

    /// A state drawn from the stationary distribution.
    fn start(&mut self, rng: &mut ChaCha8Rng) {
        let n = Vector2::new(rng.sample(StandardNormal), rng.sample(StandardNormal));
        self.z = self.p_chol * n;
    }

    fn advance(&mut self, rng: &mut ChaCha8Rng) {
        let n = Vector2::new(rng.sample(StandardNormal), rng.sample(StandardNormal));
        self.z = self.phi * self.z + self.q_chol * n;
    }

    fn output(&self) -> f64 {
        self.c.dot(&self.z)
    }
}

/// Lower Cholesky factor of a 2×2 symmetric positive semi-definite matrix (zero where a pivot is
/// not positive: the unused state of a first-order filter).
fn chol2(a: &Matrix2<f64>) -> Matrix2<f64> {
    let l11 = a[(0, 0)].max(0.0).sqrt();
    let l21 = if l11 > 0.0 { a[(1, 0)] / l11 } else { 0.0 };
    let l22 = (a[(1, 1)] - l21 * l21).max(0.0).sqrt();
    Matrix2::new(l11, 0.0, l21, l22)
}

/// What [`Wind::mark`] saves.
#[derive(Debug, Clone, Copy)]
pub struct WindMark {
    z: Option<[Vector2<f64>; 3]>,
    word: u128,
    interval: u64,
}

/// The wind the vehicle flies in: steady + gusts + turbulence, NED, sampled every `h` seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Wind {
    settings: WindSettings,
    /// Dryden's u, v, w filters, when it is on.
    filters: Option<[Filter; 3]>,
    /// The mean wind's horizontal direction (cos, sin of its heading), along which u lies.
    along: [f64; 2],
    rng: ChaCha8Rng,
    /// Samples taken after the first (the interval the turbulence holds).
    #[serde(default)]
    interval: u64,
}

impl Wind {
    /// The wind of `settings`, its turbulence sampled every `h` s from the wind stream of `seed`.
    pub fn new(settings: WindSettings, h: f64, seed: u64) -> Result<Self, PlantError> {
        settings.check()?;
        if !(h.is_finite() && h > 0.0) {
            return Err(PlantError::InvalidStepSize { h });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(STREAM_WIND);
        let filters = settings.dryden.map(|d| {
            let (l, s) = (d.scale_lengths(), d.intensities());
            let mut f = [0, 1, 2].map(|a| Filter::new(a == 0, l[a] / d.airspeed, s[a], h));
            for x in &mut f {
                x.start(&mut rng);
            }
            f
        });
        let [n, e, _] = settings.steady;
        let r = n.hypot(e);
        let along = if r > 0.0 { [n / r, e / r] } else { [1.0, 0.0] };
        Ok(Self {
            settings,
            filters,
            along,
            rng,
            interval: 0,
        })
    }

    /// Holds the turbulence of sample `j` (sample 0 is the first), drawing the samples up to it:
    /// the plant calls it with the interval of the time it integrates, so the turbulence at a
    /// given time does not depend on how time was stepped.
    pub fn hold_interval(&mut self, j: u64) {
        while self.interval < j {
            self.advance();
        }
    }

    /// The settings it was built from.
    pub fn settings(&self) -> &WindSettings {
        &self.settings
    }

    /// The turbulence now (the last sample), NED, m/s; zero without Dryden.
    pub fn turbulence(&self) -> [f64; 3] {
        let Some(f) = &self.filters else {
            return [0.0; 3];
        };
        let (u, v, w) = (f[0].output(), f[1].output(), f[2].output());
        let [c, s] = self.along;
        [u * c - v * s, u * s + v * c, w]
    }

    /// The wind at `t` with the turbulence of the last sample, NED, m/s.
    pub fn velocity(&self, t: f64) -> [f64; 3] {
        let mut v = self.settings.steady;
        for g in &self.settings.gusts {
            let gv = g.at(t);
            for i in 0..3 {
                v[i] += gv[i];
            }
        }
        let tb = self.turbulence();
        for i in 0..3 {
            v[i] += tb[i];
        }
        v
    }

    /// The turbulence one sample on (a no-op without Dryden: no draw is taken).
    pub fn advance(&mut self) {
        self.interval += 1;
        if let Some(f) = &mut self.filters {
            for x in f {
                x.advance(&mut self.rng);
            }
        }
    }

    /// What a step changes (the filters' states, the draws, the sample index), to put back when
    /// the step is refused: cheaper than a clone (no gust list copied every step).
    pub fn mark(&self) -> WindMark {
        WindMark {
            z: self.filters.as_ref().map(|f| [f[0].z, f[1].z, f[2].z]),
            word: self.rng.get_word_pos(),
            interval: self.interval,
        }
    }

    /// Puts back what [`Wind::mark`] saved.
    pub fn reset_to(&mut self, m: &WindMark) {
        if let (Some(f), Some(z)) = (&mut self.filters, m.z) {
            for (fi, zi) in f.iter_mut().zip(z) {
                fi.z = zi;
            }
        }
        self.rng.set_word_pos(m.word);
        self.interval = m.interval;
    }

    /// The steady wind plus the turbulence of the sample held, NED, m/s: what does not change
    /// within a turbulence sample (the gusts do, see [`Wind::gusts_at`]).
    pub fn held(&self) -> [f64; 3] {
        let mut v = self.settings.steady;
        let tb = self.turbulence();
        for i in 0..3 {
            v[i] += tb[i];
        }
        v
    }

    /// The sum of the gusts at `t`, NED, m/s.
    pub fn gusts_at(&self, t: f64) -> [f64; 3] {
        let mut v = [0.0; 3];
        for g in &self.settings.gusts {
            let gv = g.at(t);
            for i in 0..3 {
                v[i] += gv[i];
            }
        }
        v
    }

    /// Whether any gust blows.
    pub fn has_gusts(&self) -> bool {
        !self.settings.gusts.is_empty()
    }

    /// Whether the wind changes with time (gusts or turbulence): a steady wind needs no
    /// evaluation at each stage.
    pub fn is_steady(&self) -> bool {
        self.settings.gusts.is_empty() && self.filters.is_none()
    }

    /// Whether turbulence is on (the plant splits its integration where a sample changes).
    pub fn has_turbulence(&self) -> bool {
        self.filters.is_some()
    }
}

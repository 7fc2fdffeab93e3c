//! The quadcopter's delayed-horizon extended Kalman filter with an output predictor, optionally with
//! the mass and a roll-torque bias as slowly varying states.
//!
//! Why this shape (PX4 EKF2's): a sample that arrives late describes the vehicle as it was when it
//! was taken. Fusing it as if it were now makes the estimate lag the truth by the latency, and a
//! controller flying on a lagging estimate saturates (measured on the 20 ms step: 39.9 s of 40). So
//! the filter keeps its state at a *fusion horizon* behind now, with a buffer of the thrusts applied
//! since; each sample is fused at its own stamp, and the estimate handed to the controller is the
//! horizon state brought forward to the present (the output predictor). Without latency the
//! horizon is now and this is a plain EKF.
//!
//! Why the present is carried and corrected rather than re-propagated (PX4 EKF2's output
//! predictor, with its correction made exact to first order): bringing the horizon forward through
//! every buffered thrust at every fusion costs as many model steps as the latency has periods
//! (17.7 / 28 / 42.7 µs an update at 20 / 50 / 100 ms). Instead the present goes one period on each
//! step like a plain EKF, its transition kept with the period; a fusion at the horizon, which moves
//! the horizon by δx and its covariance by −g gᵀ/s per scalar, moves the present by Φδx and
//! −(Φg)(Φg)ᵀ/s, Φ the product of the transitions since the horizon ([`window`]). What that
//! leaves against the re-propagation (second order in δx, and the horizon's transitions taken at
//! its own state where the present's were taken at its carried one) is cleared by re-anchoring the
//! present from the horizon every [`ANCHOR_EVERY`] steps or the latency; measured in the tests: at
//! most 0.088 σ between anchors at 100 ms, the NEES against the truth unchanged to 0.1 %. Without a
//! fusion in between (no latency, any dropout) the present is the horizon's prediction, bit for bit.
//!
//! Why fixed-size matrices and exact Jacobians: the filter runs at 1 kHz beside the controller, and
//! the generic [`crate::Kalman`] spends 25 model propagations a step on central differences; the
//! plant's hand-differentiated Jacobian ([`plant::linearise::state_jacobian`]) and 14×14 stack
//! matrices make a step a few microseconds and allocate nothing.
//!
//! Process noise sits where the model is uncertain: white accelerations on the body velocities and
//! angular accelerations on the rates (the roll disturbance is one), a little on the attitude, none
//! on position (position is the integral of velocity, which the model knows exactly). The
//! parameter states are random walks with a prior.

use std::collections::VecDeque;

mod snapshot;
mod window;

use nalgebra::{SMatrix, SVector};
use plant::state::{N_STATES, P, PHI, PSI, Q, R, THETA, U, V, W, X, Y, Z};
use plant::{Measurement, Params};

use crate::health::{Health, HealthMonitor};

/// States: the plant's 12, then the mass (kg) and the roll angular-acceleration bias (rad/s²).
pub const N: usize = N_STATES + 2;
/// Index of the mass state.
pub const MASS: usize = N_STATES;
/// Index of the roll bias state.
pub const BIAS: usize = N_STATES + 1;

type Mat = SMatrix<f64, N, N>;
type Vector = SVector<f64, N>;

/// Which state each measurement component reads and with which sign (φ, θ, ψ, p, q, r, h, x, y, z;
/// the altitude is −z).
const READS: [(usize, f64); 10] = [
    (PHI, 1.0),
    (THETA, 1.0),
    (PSI, 1.0),
    (P, 1.0),
    (Q, 1.0),
    (R, 1.0),
    (Z, -1.0),
    (X, 1.0),
    (Y, 1.0),
    (Z, 1.0),
];

/// Steps between two re-anchorings of the present at the least. Why anchors: between two, the
/// present is carried and corrected to first order, and what that leaves (second order in the
/// corrections, integrated by the model) would otherwise add up without end (measured: 1e-2 m of
/// position after 18 s at 20 ms without anchors). Anchoring every max(this, latency) steps costs at
/// most one model step and two 14×14 products a step on average.
pub const ANCHOR_EVERY: usize = 32;

/// Settings of [`DelayedEkf`]. The defaults are ours, chosen on the noisy step and spiral (seed 1)
/// for consistency rather than for the smallest error of one run: the model is exact up to the
/// roll disturbance and the attitude errors, so the white accelerations are small (with 0.05 the
/// velocity's stated σ was 10× its error; with 3e-4 the per-state (error/σ)² sat in 0.25–1.2, the
/// spiral's u at 0.26; with 2e-4 in 0.37–1.16 on step and spiral, seed 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfConfig {
    /// White acceleration on u, v, w, m/s² per √Hz (ours: 2e-4).
    pub accel_noise: f64,
    /// White angular acceleration on q and r, rad/s² per √Hz.
    pub angular_accel_noise: f64,
    /// White angular rate on φ, θ, ψ, rad/s per √Hz (what the Euler kinematics of a noisy rate
    /// leave unexplained).
    pub attitude_noise: f64,
    /// Estimate the mass and roll bias as states (`ekf-params`).
    pub parameters: bool,
    /// Prior standard deviation of the mass, as a fraction of the model's.
    pub mass_prior: f64,
    /// Random walk of the mass, fraction of the model's per √s.
    pub mass_walk: f64,
    /// Prior standard deviation of the roll bias, rad/s².
    pub bias_prior: f64,
    /// Random walk of the roll bias, rad/s² per √s.
    pub bias_walk: f64,
    /// The most periods a sample may be late (the thrust buffer's length); older ones are refused.
    pub horizon: usize,
    /// Bring the present forward from the horizon anew at every step (re-anchor it), at the cost
    /// of as many model steps as the latency has periods, instead of carrying it and correcting it
    /// to first order between anchors every [`ANCHOR_EVERY`] steps or the latency, whichever is
    /// longer. For the tests that hold the present to the re-propagation bit for bit.
    pub re_propagate: bool,
    /// Gain of the process noise's inflation per step (on log λ, per unit of excess of the largest
    /// windowed normalised innovation over 1.5): a model error (a mass it does not estimate) shows
    /// as innovations larger than stated, and λ widens Q until the filter follows.
    pub inflation_gain: f64,
    /// Largest inflation of Q.
    pub max_inflation: f64,
}

impl Default for EkfConfig {
    fn default() -> Self {
        Self {
            accel_noise: 2e-4,
            angular_accel_noise: 3e-3,
            attitude_noise: 3e-5,
            parameters: false,
            mass_prior: 0.2,
            mass_walk: 1e-4,
            bias_prior: 0.5,
            bias_walk: 0.02,
            horizon: 256,
            re_propagate: false,
            inflation_gain: 2e-3,
            max_inflation: 1e6,
        }
    }
}

/// The per-step process noise variances of the 14 states for `params`' airframe at period `h`
/// (none on position; the parameter states' only where `cfg.parameters`).
pub fn process_noise(params: &Params, h: f64, cfg: &EkfConfig) -> [f64; N] {
    let mut qd = [0.0; N];
    for i in [U, V, W] {
        qd[i] = cfg.accel_noise.powi(2) * h;
    }
    for i in [PHI, THETA, PSI] {
        qd[i] = cfg.attitude_noise.powi(2) * h;
    }
    // The roll disturbance, a zero-order-held white sequence of standard deviation σ held for T,
    // has the low-frequency spectral density σ²·T: its share of the roll rate's noise.
    let dist = params.disturbance_std.powi(2) * params.disturbance_hold;
    qd[P] = (cfg.angular_accel_noise.powi(2) + dist) * h;
    qd[Q] = cfg.angular_accel_noise.powi(2) * h;
    qd[R] = cfg.angular_accel_noise.powi(2) * h;
    if cfg.parameters {
        qd[MASS] = (cfg.mass_walk * params.mass).powi(2) * h;
        qd[BIAS] = cfg.bias_walk.powi(2) * h;
    }
    qd
}

/// Why a sample was not fused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SampleError {
    /// The stamp is not a finite time.
    #[error("sample stamp {0} is not finite")]
    NotFinite(f64),
    /// Taken after now.
    #[error("sample taken at t = {taken} s arrived at t = {now} s: a stamp in the future")]
    Future {
        /// Its stamp, s.
        taken: f64,
        /// Now, s.
        now: f64,
    },
    /// Not after the last sample fused.
    #[error(
        "sample taken at t = {taken} s is not after the last one fused (t = {last} s): a stamp going backwards"
    )]
    Backwards {
        /// Its stamp, s.
        taken: f64,
        /// The last fused stamp, s.
        last: f64,
    },
    /// Older than the thrust buffer reaches.
    #[error("sample taken at t = {taken} s is more than {horizon} periods old")]
    TooOld {
        /// Its stamp, s.
        taken: f64,
        /// The buffer's length, periods.
        horizon: usize,
    },
    /// Steps must come one after the other.
    #[error("step {got} after step {last}: steps must come in order")]
    OutOfOrder {
        /// The step given.
        got: u64,
        /// The last step.
        last: u64,
    },
}

/// One period between the horizon and the present, as the present went through it.
#[derive(Debug, Clone, Copy)]
struct Period {
    /// The thrusts applied.
    u: [f64; 4],
    /// The transition at the present's state then.
    f: Mat,
    /// The process noise's inflation then.
    inflation: f64,
}

/// The delayed-horizon EKF. See the module documentation.
#[derive(Debug, Clone)]
pub struct DelayedEkf {
    cfg: EkfConfig,
    /// The model: the scenario's airframe, its mass replaced by the mass state at each step.
    params: Params,
    /// The model's own mass (the prior's mean).
    mass0: f64,
    h: f64,
    /// Measurement noise standard deviations (φ … z).
    r: [f64; 10],
    /// Per-step process noise variances.
    qd: [f64; N],
    /// The horizon: state, covariance and its step index.
    x: Vector,
    p: Mat,
    at: u64,
    /// The last step fused, if any.
    fused: Option<u64>,
    /// The periods since the horizon, oldest first: thrusts, transitions, inflation.
    periods: VecDeque<Period>,
    /// The product of the periods' transitions.
    window: window::Window,
    /// The present: its step, the predicted state and covariance.
    now: Option<u64>,
    x_now: Vector,
    p_now: Mat,
    /// The present is the horizon carried through the periods with nothing corrected in between
    /// (so a horizon that catches up with it may take it as it is).
    present_is_prediction: bool,
    /// Steps since the present was last brought forward from the horizon.
    since_anchor: u64,
    health: HealthMonitor,
    /// The process noise's inflation factor λ (1 while the innovations are consistent).
    inflation: f64,
    rejected: u64,
}

impl DelayedEkf {
    /// A filter at `x0` (the plant's 12 states) with standard deviation `std0`, on `params`' airframe
    /// stepped at period `h`.
    pub fn new(params: &Params, h: f64, x0: &[f64], std0: &[f64], cfg: EkfConfig) -> Self {
        let r = crate::quad::measurement_noise(params);
        let qd = process_noise(params, h, &cfg);
        let mut f = Self {
            cfg: EkfConfig {
                horizon: cfg.horizon.max(1),
                ..cfg
            },
            mass0: params.mass,
            params: params.clone(),
            h,
            r,
            qd,
            x: Vector::zeros(),
            p: Mat::zeros(),
            at: 0,
            fused: None,
            periods: VecDeque::with_capacity(cfg.horizon.max(1) + 1),
            window: window::Window::default(),
            now: None,
            x_now: Vector::zeros(),
            p_now: Mat::zeros(),
            present_is_prediction: true,
            since_anchor: 0,
            health: HealthMonitor::new(h),
            inflation: 1.0,
            rejected: 0,
        };
        f.reset(x0, std0);
        f
    }

    /// Back to `x0` with standard deviation `std0`, the parameters at their prior.
    pub fn reset(&mut self, x0: &[f64], std0: &[f64]) {
        self.x = Vector::zeros();
        self.p = Mat::zeros();
        for i in 0..N_STATES {
            self.x[i] = x0[i];
            self.p[(i, i)] = std0[i].powi(2);
        }
        self.x[MASS] = self.mass0;
        if self.cfg.parameters {
            self.p[(MASS, MASS)] = (self.cfg.mass_prior * self.mass0).powi(2);
            self.p[(BIAS, BIAS)] = self.cfg.bias_prior.powi(2);
        }
        self.at = 0;
        self.fused = None;
        self.periods.clear();
        self.window.clear();
        self.now = None;
        self.x_now = self.x;
        self.p_now = self.p;
        self.present_is_prediction = true;
        self.since_anchor = 0;
        self.health = HealthMonitor::new(self.h);
        self.inflation = 1.0;
        self.rejected = 0;
    }

    /// The model's parameters with the mass state.
    fn model_params(&mut self, mass: f64) -> &Params {
        // A mass the data pushed to nonsense is held at a fifth of the model's, so the model's
        // division by it stays defined (the health flag will be telling the user by then).
        self.params.mass = mass.max(0.2 * self.mass0);
        &self.params
    }

    /// The mean one period ahead with thrusts `u` (the plant's RK4 and sub-steps).
    fn propagate_mean(&mut self, x: &mut Vector, u: &[f64; 4]) {
        let (mass, bias, h) = (x[MASS], x[BIAS], self.h);
        let params = self.model_params(mass);
        let n = (h / params.max_internal_step).ceil().max(1.0) as usize;
        let act = plant::dynamics::Actuation::new(params, u);
        let mut s = plant::StateVector::from_column_slice(&x.as_slice()[..N_STATES]);
        for _ in 0..n {
            s = plant::dynamics::rk4_step_with(params, &s, &act, bias, h / n as f64);
        }
        x.as_mut_slice()[..N_STATES].copy_from_slice(s.as_slice());
    }

    /// The transition matrix of one period at `x` with thrusts `u`: I + hA + (hA)²/2, A the exact
    /// Jacobian with the parameter columns (∂ẇ/∂m = T/m², ∂ṗ/∂b = 1).
    fn transition(&mut self, x: &Vector, u: &[f64; 4]) -> Mat {
        let h = self.h;
        let params = self.model_params(x[MASS]);
        let applied = plant::saturate(params, u);
        let xs = plant::StateVector::from_column_slice(&x.as_slice()[..N_STATES]);
        let a12 = plant::linearise::state_jacobian(params, &xs, &applied);
        let mut a = Mat::zeros();
        a.fixed_view_mut::<N_STATES, N_STATES>(0, 0).copy_from(&a12);
        let m = params.mass;
        a[(W, MASS)] = applied.iter().sum::<f64>() / (m * m);
        a[(P, BIAS)] = 1.0;
        let ha = a * h;
        Mat::identity() + ha + ha * ha * 0.5
    }

    /// The present one period ahead with thrusts `u`, the period kept for the horizon.
    fn advance_present(&mut self, u: &[f64; 4]) {
        let mut x = self.x_now;
        let f = self.transition(&x, u);
        self.propagate_mean(&mut x, u);
        self.x_now = x;
        self.p_now = f * self.p_now * f.transpose();
        for i in 0..N {
            self.p_now[(i, i)] += self.qd[i] * self.inflation;
        }
        self.window.push(&f);
        self.periods.push_back(Period {
            u: *u,
            f,
            inflation: self.inflation,
        });
    }

    /// The horizon one period ahead through the oldest period's thrusts, with its own transition
    /// (so that the horizon is the filter without latency, bit for bit: the tests hold it to that).
    fn predict(&mut self) {
        let Some(u) = self.periods.front().map(|p| p.u) else {
            return;
        };
        self.window.pop(self.periods.iter().map(|p| &p.f));
        self.periods.pop_front();
        let mut x = self.x;
        let f = self.transition(&x, &u);
        self.propagate_mean(&mut x, &u);
        self.x = x;
        self.p = f * self.p * f.transpose();
        for i in 0..N {
            self.p[(i, i)] += self.qd[i] * self.inflation;
        }
        self.at += 1;
    }

    /// The present brought forward from the horizon anew: the mean through every period's thrusts
    /// by the model, the covariance through their transitions with their process noise.
    fn anchor(&mut self) {
        let mut x = self.x;
        let mut p = self.p;
        for i in 0..self.periods.len() {
            let u = self.periods[i].u;
            self.propagate_mean(&mut x, &u);
            let period = &self.periods[i];
            p = period.f * p * period.f.transpose();
            for d in 0..N {
                p[(d, d)] += self.qd[d] * period.inflation;
            }
        }
        self.x_now = x;
        self.p_now = p;
        self.since_anchor = 0;
    }

    /// The horizon up to step `j`; when that is the present and the present is the horizon's own
    /// prediction, the present as it is (the same bits, without computing them twice).
    fn predict_to(&mut self, j: u64) {
        if self.present_is_prediction && Some(j) == self.now {
            self.x = self.x_now;
            self.p = self.p_now;
            self.at = j;
            self.periods.clear();
            self.window.clear();
            return;
        }
        while self.at < j && !self.periods.is_empty() {
            self.predict();
        }
    }

    /// Fuses the present components of `m` at the horizon (sequential scalar updates; R is
    /// diagonal, so this is the batch update), feeding the health monitor.
    fn fuse(&mut self, m: &Measurement) {
        let mut z = [0.0; 10];
        let mut present = [false; 10];
        crate::quad::to_vector(m, &mut z, &mut present);
        // The horizon to the present; none when they coincide (then the present is the horizon).
        let phi = (!self.periods.is_empty()).then(|| self.window.product());
        for i in (0..10).filter(|i| present[*i]) {
            let (s_idx, sign) = READS[i];
            let mut innovation = z[i] - sign * self.x[s_idx];
            if i < 3 {
                // Angles: the short way round.
                innovation = (innovation + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
            }
            let ph: Vector = self.p.column(s_idx) * sign;
            let s = sign * ph[s_idx] + self.r[i].powi(2);
            if !(s.is_finite() && s > 0.0 && innovation.is_finite()) {
                continue;
            }
            self.health.observe(i, innovation * innovation / s);
            self.x += ph * (innovation / s);
            // P − p pᵀ / s, kept symmetric by construction.
            for c in 0..N {
                for r in 0..N {
                    self.p[(r, c)] -= ph[r] * ph[c] / s;
                }
            }
            if let Some(phi) = &phi {
                let g: Vector = phi * ph;
                self.x_now += g * (innovation / s);
                for c in 0..N {
                    for r in 0..N {
                        self.p_now[(r, c)] -= g[r] * g[c] / s;
                    }
                }
            }
        }
        if self.cfg.parameters {
            self.x[MASS] = self.x[MASS].max(0.2 * self.mass0);
            self.x_now[MASS] = self.x_now[MASS].max(0.2 * self.mass0);
        }
        if phi.is_some() {
            self.present_is_prediction = false;
        } else {
            self.x_now = self.x;
            self.p_now = self.p;
            self.present_is_prediction = true;
        }
        self.health.end_step();
        self.inflation = self
            .health
            .inflate(self.inflation, self.cfg.inflation_gain, self.cfg.max_inflation);
    }

    /// Step `k`: the present one period on with the thrust applied over it, then the sample `m`
    /// fused at its stamp (none: at t_k) and the present corrected. A sample refused (its stamp in
    /// the future, going backwards, older than the buffer) is counted and not fused; the steps go on.
    pub fn step(&mut self, k: u64, m: &Measurement, applied: &[f64; 4]) -> Result<(), SampleError> {
        match self.now {
            None if k != 0 => return Err(SampleError::OutOfOrder { got: k, last: 0 }),
            Some(n) if k != n + 1 => return Err(SampleError::OutOfOrder { got: k, last: n }),
            Some(_) => self.advance_present(applied),
            None => {}
        }
        self.now = Some(k);
        let result = if m.any() { self.place(k, m) } else { Ok(None) };
        match result {
            Ok(Some(j)) => {
                self.predict_to(j);
                self.fuse(m);
                self.fused = Some(j);
            }
            Ok(None) => {}
            Err(_) => self.rejected += 1,
        }
        // Nothing arrived for as long as the buffer reaches: the horizon moves on, predicting (the
        // present, already carried through these periods, stays).
        while self.periods.len() > self.cfg.horizon {
            self.predict();
        }
        self.since_anchor += 1;
        let every = if self.cfg.re_propagate {
            1
        } else {
            ANCHOR_EVERY.max(self.periods.len()) as u64
        };
        if !self.present_is_prediction && self.since_anchor >= every {
            self.anchor();
        }
        result.map(|_| ())
    }

    /// Where sample `m` of step `k` is fused: its step index, or why not.
    fn place(&self, k: u64, m: &Measurement) -> Result<Option<u64>, SampleError> {
        let now = k as f64 * self.h;
        let Some(taken) = m.taken else { return Ok(Some(k)) };
        if !taken.is_finite() {
            return Err(SampleError::NotFinite(taken));
        }
        let j = (taken / self.h).round();
        if j > k as f64 {
            return Err(SampleError::Future { taken, now });
        }
        let j = j.max(0.0) as u64;
        if self.fused.is_some_and(|f| j <= f) || j < self.at {
            let last = self.fused.unwrap_or(self.at) as f64 * self.h;
            return Err(SampleError::Backwards { taken, last });
        }
        if (k - j) as usize > self.cfg.horizon {
            return Err(SampleError::TooOld {
                taken,
                horizon: self.cfg.horizon,
            });
        }
        Ok(Some(j))
    }

    /// The present estimate of the plant's 12 states.
    pub fn estimate(&self) -> [f64; N_STATES] {
        std::array::from_fn(|i| self.x_now[i])
    }

    /// Standard deviation of each of the 12 states' present estimate.
    pub fn sigma(&self) -> [f64; N_STATES] {
        std::array::from_fn(|i| self.p_now[(i, i)].max(0.0).sqrt())
    }

    /// The present covariance of the 12 states.
    pub fn covariance(&self) -> SMatrix<f64, N_STATES, N_STATES> {
        self.p_now.fixed_view::<N_STATES, N_STATES>(0, 0).into_owned()
    }

    /// The estimated (mass kg, roll bias rad/s²) and their standard deviations, when it estimates
    /// them.
    pub fn parameters(&self) -> Option<([f64; 2], [f64; 2])> {
        self.cfg.parameters.then(|| {
            (
                [self.x_now[MASS], self.x_now[BIAS]],
                [
                    self.p_now[(MASS, MASS)].max(0.0).sqrt(),
                    self.p_now[(BIAS, BIAS)].max(0.0).sqrt(),
                ],
            )
        })
    }

    /// Whether its innovations stay in their band.
    pub fn health(&self) -> Health {
        self.health.health()
    }

    /// The process noise's inflation factor now.
    pub fn inflation(&self) -> f64 {
        self.inflation
    }

    /// Samples refused so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

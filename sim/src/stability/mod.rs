//! Stability analysis: the closed loop linearised about a trim point, its eigenvalues, per-channel
//! margins, and the Lyapunov certificate AᵀP + PA = −Q (paper eqs. 17, 29).
//!
//! The closed loop is the continuous-time counterpart of the flown controller: each channel is the
//! PIDA law of eq. (25) with its integrator and two filter states (ż1 = (x − z1)/Tf,
//! ż2 = (z1 − z2)/Tf), the position loop when enabled, the hover/tilt feed-forward and the unsaturated
//! inverse of eq. (7). The flown controller is its exact-ZOH discretisation at 1 ms, whose poles are
//! e^(λh) of these to within the ZOH's O(h) error, so the continuous analysis is what the paper's
//! stability argument is about. Saturation and the position loop's tilt limit are not in a linear
//! model; the nonlinear tests check the same verdicts by simulation.

use controller::{ChannelGains, DerivativeOn, PidaGains, wrap_angle};
use nalgebra::{DMatrix, DVector};
use plant::state::{PHI, PSI, THETA, U, V, X, Y, Z};
use plant::{Params, State, derivatives};
use serde::Serialize;

mod sampled;
pub use sampled::{SampledLoop, sampled_loop};

/// Names of the plant states, in order.
const PLANT_NAMES: [&str; 12] = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"];
/// Channel names, in the order of their states.
const CHANNEL_NAMES: [&str; 6] = ["roll", "pitch", "yaw", "altitude", "north", "east"];

/// Why an analysis cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum StabilityError {
    /// The parameters or the point are invalid.
    #[error("{0}")]
    Invalid(String),
}

/// One channel's continuous PIDA with its three states (∫e, z1, z2).
#[derive(Debug, Clone, Copy)]
struct Channel {
    g: ChannelGains,
    on_error: bool,
}

impl Channel {
    /// (u, [İ, ż1, ż2]) for reference r, measurement y and states s.
    fn eval(&self, r: f64, y: f64, s: &[f64]) -> (f64, [f64; 3]) {
        self.eval_error(r - y, y, s)
    }
    fn eval_error(&self, e: f64, y: f64, s: &[f64]) -> (f64, [f64; 3]) {
        let g = &self.g;
        let x = if self.on_error { e } else { -y };
        let (i, z1, z2) = (s[0], s[1], s[2]);
        let u = g.kp * e + g.ki * i + g.kd * (x - z1) / g.tf + g.ka * (x - 2.0 * z1 + z2) / (g.tf * g.tf);
        (u, [e, (x - z1) / g.tf, (z1 - z2) / g.tf])
    }
}

/// The linearised closed loop.
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    /// State matrix.
    pub a: DMatrix<f64>,
    /// Names of the states kept, in order.
    pub names: Vec<String>,
    /// |f(X_eq)|: zero at an equilibrium.
    pub equilibrium_residual: f64,
    /// States left out and why (e.g. position without the position loop).
    pub notes: Vec<String>,
}

struct Loop<'a> {
    p: &'a Params,
    channels: [Channel; 6],
    position: bool,
    reference: [f64; 6],
}

impl Loop<'_> {
    /// Closed-loop derivative of the full state (12 plant + 6 × 3 controller states).
    fn f(&self, xs: &[f64]) -> Vec<f64> {
        let p = self.p;
        let mut x = plant::StateVector::zeros();
        x.as_mut_slice().copy_from_slice(&xs[..12]);
        let cs = |k: usize| &xs[12 + 3 * k..15 + 3 * k];
        let mut out = vec![0.0; xs.len()];
        let [r_phi, r_theta, r_psi, r_h, r_n, r_e] = self.reference;
        let (mut att_ref_phi, mut att_ref_theta) = (r_phi, r_theta);
        if self.position {
            let (a_n, dn) = self.channels[4].eval(r_n, x[X], cs(4));
            let (a_e, de) = self.channels[5].eval(r_e, x[Y], cs(5));
            out[12 + 12..12 + 15].copy_from_slice(&dn);
            out[12 + 15..12 + 18].copy_from_slice(&de);
            let (s, c) = x[PSI].sin_cos();
            let (a_fwd, a_right) = (a_n * c + a_e * s, -a_n * s + a_e * c);
            att_ref_theta = (-a_fwd / p.gravity).atan();
            att_ref_phi = (a_right / p.gravity).atan();
        }
        let (u_phi, d0) = self.channels[0].eval(att_ref_phi, x[PHI], cs(0));
        let (u_theta, d1) = self.channels[1].eval(att_ref_theta, x[THETA], cs(1));
        let (u_psi, d2) = self.channels[2].eval_error(wrap_angle(r_psi - x[PSI]), x[PSI], cs(2));
        let (u_alt, d3) = self.channels[3].eval(r_h, -x[Z], cs(3));
        for (k, d) in [d0, d1, d2, d3].iter().enumerate() {
            out[12 + 3 * k..15 + 3 * k].copy_from_slice(d);
        }
        let ff = p.mass * p.gravity / (x[PHI].cos() * x[THETA].cos());
        let thrust = controller::Mixer::new(p).invert(u_phi, u_theta, u_psi, ff + u_alt);
        let dx = derivatives(p, &x, &thrust, 0.0);
        out[..12].copy_from_slice(dx.as_slice());
        out
    }
}

/// Linearises the closed loop of `gains` on `params`' airframe about `at` (hover by default).
pub fn closed_loop(params: &Params, gains: &PidaGains, at: &State) -> Result<ClosedLoop, StabilityError> {
    params
        .validate()
        .map_err(|e| StabilityError::Invalid(e.to_string()))?;
    gains
        .validate("gains")
        .map_err(|e| StabilityError::Invalid(e.to_string()))?;
    let on_error = gains.derivative_on == DerivativeOn::Error;
    let ch = |g: ChannelGains, on_error: bool| Channel { g, on_error };
    let pos = gains.position.channel();
    let lp = Loop {
        p: params,
        channels: [
            ch(gains.roll, on_error),
            ch(gains.pitch, on_error),
            ch(gains.yaw, on_error),
            ch(gains.altitude, on_error),
            ch(pos, true),
            ch(pos, true),
        ],
        position: gains.position.enabled,
        reference: [at.x[PHI], at.x[THETA], at.x[PSI], at.altitude(), at.x[X], at.x[Y]],
    };
    // Equilibrium: integrators at zero (the feed-forward carries the weight), filters at rest on
    // their inputs (x = e = 0 on the error, x = −y on the measurement).
    let mut x0 = vec![0.0; 30];
    x0[..12].copy_from_slice(at.x.as_slice());
    let ys = [at.x[PHI], at.x[THETA], at.x[PSI], at.altitude(), at.x[X], at.x[Y]];
    for k in 0..6 {
        let c = &lp.channels[k];
        let rest = if c.on_error { 0.0 } else { -ys[k] };
        x0[12 + 3 * k + 1] = rest;
        x0[12 + 3 * k + 2] = rest;
    }
    let f0 = lp.f(&x0);
    let residual = f0.iter().map(|v| v * v).sum::<f64>().sqrt();
    let n = x0.len();
    let mut a = DMatrix::zeros(n, n);
    for j in 0..n {
        let d = 1e-6 * x0[j].abs().max(1.0);
        let (mut xp, mut xm) = (x0.clone(), x0.clone());
        xp[j] += d;
        xm[j] -= d;
        let (fp, fm) = (lp.f(&xp), lp.f(&xm));
        for i in 0..n {
            a[(i, j)] = (fp[i] - fm[i]) / (2.0 * d);
        }
    }
    let mut names: Vec<String> = PLANT_NAMES.iter().map(|s| (*s).to_owned()).collect();
    for c in CHANNEL_NAMES {
        for s in ["integral", "z1", "z2"] {
            names.push(format!("{c}.{s}"));
        }
    }
    let mut keep: Vec<usize> = (0..n).collect();
    let mut notes = Vec::new();
    if !gains.position.enabled {
        // Without the position loop nothing holds x, y, u, v: pure integrators, left out.
        keep.retain(|&i| ![X, Y, U, V].contains(&i) && i < 24);
        notes.push(
            "position loop off: x, y, u, v (uncontrolled integrators) and its six states are left out".into(),
        );
    }
    // An integrator with ki = 0 feeds nothing back: a zero pole that no gain can move and that does
    // not affect the vehicle. Leave it out, and say so.
    for (k, c) in lp.channels.iter().enumerate() {
        let idx = 12 + 3 * k;
        if c.g.ki == 0.0 && keep.contains(&idx) {
            keep.retain(|&i| i != idx);
            notes.push(format!(
                "{} has ki = 0: its integrator (a disconnected zero pole) is left out",
                CHANNEL_NAMES[k]
            ));
        }
    }
    let a = DMatrix::from_fn(keep.len(), keep.len(), |i, j| a[(keep[i], keep[j])]);
    let names = keep.iter().map(|&i| names[i].clone()).collect();
    Ok(ClosedLoop {
        a,
        names,
        equilibrium_residual: residual,
        notes,
    })
}

/// The plant alone, linearised at `at` with `thrust` (the open loop).
pub fn open_loop(params: &Params, at: &State, thrust: &[f64; 4]) -> Result<DMatrix<f64>, StabilityError> {
    let (a, _) = plant::jacobians(params, at, thrust).map_err(|e| StabilityError::Invalid(e.to_string()))?;
    Ok(DMatrix::from_fn(12, 12, |i, j| a[(i, j)]))
}

/// One axis alone: the channel's PIDA around J·ÿ = u (states y, ẏ, ∫e, z1, z2).
pub fn single_axis(inertia: f64, g: ChannelGains, derivative_on: DerivativeOn) -> DMatrix<f64> {
    let c = Channel {
        g,
        on_error: derivative_on == DerivativeOn::Error,
    };
    let f = |s: &[f64]| {
        let (u, d) = c.eval(0.0, s[0], &s[2..5]);
        [s[1], u / inertia, d[0], d[1], d[2]]
    };
    let mut a = DMatrix::zeros(5, 5);
    for j in 0..5 {
        let (mut sp, mut sm) = ([0.0; 5], [0.0; 5]);
        sp[j] = 1e-6;
        sm[j] = -1e-6;
        let (fp, fm) = (f(&sp), f(&sm));
        for i in 0..5 {
            a[(i, j)] = (fp[i] - fm[i]) / 2e-6;
        }
    }
    a
}

/// An eigenvalue with its damping ratio and natural frequency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pole {
    /// Real part, 1/s.
    pub re: f64,
    /// Imaginary part, rad/s.
    pub im: f64,
    /// Damping ratio −Re/|λ| (1 for a real stable pole, negative when unstable).
    pub damping: f64,
    /// Natural frequency |λ|, rad/s.
    pub natural_frequency: f64,
}

/// The eigenvalues of `a`, sorted by real part (rightmost first).
pub fn poles(a: &DMatrix<f64>) -> Vec<Pole> {
    let mut v: Vec<Pole> = a
        .complex_eigenvalues()
        .iter()
        .map(|l| Pole::at(l.re, l.im))
        .collect();
    v.sort_by(|a, b| b.re.total_cmp(&a.re));
    v
}

impl Pole {
    /// The pole at s = re + j·im.
    pub fn at(re: f64, im: f64) -> Self {
        let w = re.hypot(im);
        Self {
            re,
            im,
            damping: if w > 0.0 { -re / w } else { 1.0 },
            natural_frequency: w,
        }
    }
}

/// The Lyapunov certificate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Certificate {
    /// Whether P is symmetric positive definite (A is then Hurwitz).
    pub positive_definite: bool,
    /// Smallest and largest eigenvalue of P.
    pub eigen_range: (f64, f64),
    /// λmax / λmin.
    pub condition: f64,
    /// ‖AᵀP + PA + Q‖_F / (2‖A‖_F‖P‖_F + ‖Q‖_F): the backward error of the solution.
    pub relative_residual: f64,
    /// ‖P − Pᵀ‖_F / ‖P‖_F.
    pub asymmetry: f64,
}

/// Why no certificate exists.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum NoCertificate {
    /// λi + λj = 0 for some pair: the Lyapunov operator is singular (e.g. the open loop, all λ = 0).
    Singular,
}

/// Solves AᵀP + PA = −Q by its Kronecker form (I ⊗ Aᵀ + Aᵀ ⊗ I) vec P = −vec Q, which at these sizes
/// (n ≤ 30, 900 unknowns) is a single LU and is exact to rounding, then checks P.
pub fn lyapunov(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<(DMatrix<f64>, Certificate), NoCertificate> {
    let n = a.nrows();
    let at = a.transpose();
    let eye = DMatrix::<f64>::identity(n, n);
    let k = eye.kronecker(&at) + at.kronecker(&eye);
    let rhs = DVector::from_iterator(n * n, q.iter().map(|v| -v));
    // The operator's eigenvalues are λi + λj: it is singular exactly when two of A's eigenvalues sum
    // to zero (the open loop: all at 0).
    let lambda = a.complex_eigenvalues();
    let big = lambda.iter().fold(1e-300_f64, |m, l| m.max(l.norm()));
    let closest = lambda
        .iter()
        .flat_map(|li| lambda.iter().map(move |lj| (li + lj).norm()))
        .fold(f64::INFINITY, f64::min);
    if closest <= 1e-10 * big {
        return Err(NoCertificate::Singular);
    }
    let lu = k.lu();
    let sol = lu.solve(&rhs).ok_or(NoCertificate::Singular)?;
    let mut p = DMatrix::from_column_slice(n, n, sol.as_slice());
    // Two rounds of iterative refinement: the closed loop mixes poles from 1e-3 to 1e3 1/s, and one
    // LU alone leaves a relative residual near 1e-8 there.
    for _ in 0..2 {
        let r = -(&at * &p + &p * a + q);
        if let Some(d) = lu.solve(&DVector::from_column_slice(r.as_slice())) {
            p += DMatrix::from_column_slice(n, n, d.as_slice());
        }
    }
    // Backward error: the residual relative to the terms that make it, which is what rounding allows
    // (relative to ‖Q‖ alone it would be ‖A‖‖P‖/‖Q‖ ≈ 1e9 times larger for a stiff closed loop).
    let residual = (&at * &p + &p * a + q).norm() / (2.0 * a.norm() * p.norm() + q.norm());
    let asymmetry = (&p - p.transpose()).norm() / p.norm();
    let sym = (&p + p.transpose()) * 0.5;
    let eig = sym.symmetric_eigenvalues();
    let (lo, hi) = eig.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
        (l.min(*v), h.max(*v))
    });
    Ok((
        p,
        Certificate {
            positive_definite: lo > 0.0 && asymmetry < 1e-6,
            eigen_range: (lo, hi),
            condition: if lo > 0.0 { hi / lo } else { f64::INFINITY },
            relative_residual: residual,
            asymmetry,
        },
    ))
}

/// Gain and phase margins of one channel's loop L(s) = C(s)/(J s²) at the plant input.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Margins {
    /// Channel name.
    pub channel: String,
    /// Gain crossovers (rad/s) with their phase margins (degrees).
    pub phase_margins: Vec<(f64, f64)>,
    /// The same phase margins less the phase lag of the flown controller's 1 ms sample-and-hold
    /// (ω·h/2), which the continuous analysis leaves out.
    pub phase_margins_with_zoh: Vec<(f64, f64)>,
    /// Phase crossovers (rad/s) with their gain margins (dB; positive: the gain may rise by that much,
    /// negative: it may fall by that much before instability).
    pub gain_margins: Vec<(f64, f64)>,
}

/// Margins by a log-spaced frequency sweep from 1e-3 to 1e4 rad/s, crossings refined by interpolation.
pub fn margins(channel: &str, inertia: f64, g: &ChannelGains) -> Margins {
    let l = |w: f64| {
        let s = nalgebra::Complex::new(0.0, w);
        let one = nalgebra::Complex::new(1.0, 0.0);
        let lf = one / (one + s * g.tf);
        let c = g.kp + g.ki / s + s * lf * g.kd + s * lf * s * lf * g.ka;
        c / (s * s * inertia)
    };
    let n = 40_000;
    let ws: Vec<f64> = (0..=n)
        .map(|i| 10f64.powf(-3.0 + 7.0 * i as f64 / n as f64))
        .collect();
    let vals: Vec<(f64, f64)> = ws
        .iter()
        .map(|w| {
            let v = l(*w);
            (20.0 * v.norm().log10(), v.arg().to_degrees())
        })
        .collect();
    // Unwrap the phase so that crossings of −180° (mod 360) are found.
    let mut phase = Vec::with_capacity(vals.len());
    let mut offset = 0.0;
    for (i, (_, p)) in vals.iter().enumerate() {
        if i > 0 {
            let prev: f64 = vals[i - 1].1;
            if p - prev > 180.0 {
                offset -= 360.0;
            } else if p - prev < -180.0 {
                offset += 360.0;
            }
        }
        phase.push(p + offset);
    }
    let mut pm = Vec::new();
    let mut gm = Vec::new();
    for i in 1..ws.len() {
        let (m0, m1) = (vals[i - 1].0, vals[i].0);
        if (m0 > 0.0) != (m1 > 0.0) {
            let f = m0 / (m0 - m1);
            let w = ws[i - 1] * (ws[i] / ws[i - 1]).powf(f);
            let ph = phase[i - 1] + f * (phase[i] - phase[i - 1]);
            let a = ph + 180.0;
            pm.push((w, a - 360.0 * (a / 360.0).round()));
        }
        let (p0, p1) = (phase[i - 1], phase[i]);
        let k0 = ((p0 + 180.0) / 360.0).floor();
        let k1 = ((p1 + 180.0) / 360.0).floor();
        if k0 != k1 {
            let target = -180.0 + 360.0 * k0.max(k1);
            let f = (target - p0) / (p1 - p0);
            let w = ws[i - 1] * (ws[i] / ws[i - 1]).powf(f);
            let mag = m0 + f * (m1 - m0);
            gm.push((w, -mag));
        }
    }
    let with_zoh = pm
        .iter()
        .map(|(w, p)| (*w, p - (w * 0.5e-3).to_degrees()))
        .collect();
    Margins {
        channel: channel.to_owned(),
        phase_margins: pm,
        phase_margins_with_zoh: with_zoh,
        gain_margins: gm,
    }
}

/// Everything `pida stability` reports.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// States of the closed loop.
    pub states: Vec<String>,
    /// |f(X_eq)| of the closed loop at the analysis point.
    pub equilibrium_residual: f64,
    /// Notes on what was left out.
    pub notes: Vec<String>,
    /// Closed-loop poles.
    pub closed_loop_poles: Vec<Pole>,
    /// Whether every closed-loop pole has a negative real part.
    pub closed_loop_stable: bool,
    /// Open-loop (plant) poles.
    pub open_loop_poles: Vec<Pole>,
    /// The closed loop's Lyapunov certificate, or why there is none.
    pub certificate: Result<Certificate, NoCertificate>,
    /// The open loop's Lyapunov equation: no certificate exists (all poles at 0).
    pub open_loop_certificate: Result<Certificate, NoCertificate>,
    /// Per-channel margins at hover.
    pub margins: Vec<Margins>,
}

/// The full analysis.
pub fn analyse(params: &Params, gains: &PidaGains, at: &State) -> Result<Report, StabilityError> {
    let cl = closed_loop(params, gains, at)?;
    let trim = plant::hover_trim(params);
    let ol = open_loop(params, at, &trim)?;
    let cl_poles = poles(&cl.a);
    let stable = cl_poles.iter().all(|p| p.re < 0.0);
    let q = DMatrix::identity(cl.a.nrows(), cl.a.nrows());
    let certificate = lyapunov(&cl.a, &q).map(|(_, c)| c);
    let open_loop_certificate = lyapunov(&ol, &DMatrix::identity(12, 12)).map(|(_, c)| c);
    let margins = vec![
        margins("roll", params.ixx, &gains.roll),
        margins("pitch", params.iyy, &gains.pitch),
        margins("yaw", params.izz, &gains.yaw),
        margins("altitude", params.mass, &gains.altitude),
    ];
    Ok(Report {
        states: cl.names,
        equilibrium_residual: cl.equilibrium_residual,
        notes: cl.notes,
        closed_loop_poles: cl_poles,
        closed_loop_stable: stable,
        open_loop_poles: poles(&ol),
        certificate,
        open_loop_certificate,
        margins,
    })
}

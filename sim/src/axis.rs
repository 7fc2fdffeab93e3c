//! One channel alone: its PIDA around a rigid axis J·ÿ = sat(u), for choosing kp and for tests.
//!
//! The paper's gains table has no kp. We choose it per channel by a 1-D search on this model: the
//! channel's own PIDA (the paper's ki, kd, ka, Tf), the axis inertia (Ixx, Iyy, Izz, or the mass for
//! altitude), the actuator range of that axis, and the size of the paper's step command on it,
//! minimising the paper's objective (overshoot − 5 %)² + (settling time − 2 s)².

use controller::{AntiWindup, ChannelGains, DerivativeOn, Pida};
use tuner::metrics::{overshoot_pct, settling_time};

/// A rigid axis with a saturating actuator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    /// Inertia (kg·m²) or mass (kg).
    pub inertia: f64,
    /// Smallest actuator output (torque N·m or thrust deviation N).
    pub u_min: f64,
    /// Largest actuator output.
    pub u_max: f64,
}

/// Settling time charged to a response that never settles, s.
const UNSETTLED: f64 = 100.0;

/// The step response y(t) of `axis` under the channel, for a step of `size` at t = 0 from rest,
/// simulated for `duration` at period `h` (exact integration of the double integrator with the
/// actuator held over each period).
pub fn step_response(
    axis: &Axis,
    gains: ChannelGains,
    derivative_on: DerivativeOn,
    size: f64,
    duration: f64,
    h: f64,
) -> (Vec<f64>, Vec<f64>) {
    let mut pida = Pida::new(gains, derivative_on, AntiWindup::Conditional);
    pida.set_limits(axis.u_min, axis.u_max);
    let n = (duration / h).round() as usize;
    let (mut y, mut v) = (0.0, 0.0);
    let mut t = Vec::with_capacity(n + 1);
    let mut ys = Vec::with_capacity(n + 1);
    // One sample at rest so the filter starts on the pre-step input.
    pida.update(0.0, 0.0, h);
    for k in 0..=n {
        t.push(k as f64 * h);
        ys.push(y);
        let u = pida.update(size, y, h).u;
        let a = u / axis.inertia;
        y += v * h + 0.5 * a * h * h;
        v += a * h;
    }
    (t, ys)
}

/// The paper's objective for one step response: (overshoot % − 5)² + (2 % settling time − 2 s)².
pub fn paper_objective(t: &[f64], y: &[f64], size: f64) -> f64 {
    let os = overshoot_pct(t, y, 0.0, size, 0.0).unwrap_or(0.0);
    let ts = settling_time(t, y, size, 0.02 * size.abs(), 0.0).unwrap_or(UNSETTLED);
    (os - 5.0).powi(2) + (ts - 2.0).powi(2)
}

/// The kp in a log-spaced grid over [lo, hi] (then refined around the best point) that minimises
/// [`paper_objective`] with the other gains fixed. Returns (kp, objective).
pub fn choose_kp(
    axis: &Axis,
    gains: ChannelGains,
    derivative_on: DerivativeOn,
    size: f64,
    (lo, hi): (f64, f64),
) -> (f64, f64) {
    let eval = |kp: f64| {
        let (t, y) = step_response(
            axis,
            ChannelGains { kp, ..gains },
            derivative_on,
            size,
            30.0,
            1e-3,
        );
        paper_objective(&t, &y, size)
    };
    let grid = |lo: f64, hi: f64, n: usize| -> (f64, f64) {
        (0..n)
            .map(|i| lo * (hi / lo).powf(i as f64 / (n - 1) as f64))
            .map(|kp| (kp, eval(kp)))
            .fold((lo, f64::INFINITY), |best, c| if c.1 < best.1 { c } else { best })
    };
    let (kp, _) = grid(lo, hi, 61);
    let step = (hi / lo).powf(1.0 / 60.0);
    let (kp, f) = grid(kp / step, kp * step, 21);
    // Three significant digits: what the gains file records.
    let digits = 10f64.powi(2 - kp.log10().floor() as i32);
    let kp = (kp * digits).round() / digits;
    let _ = f;
    (kp, eval(kp))
}

/// The four channels as single axes of `params`' airframe with `gains`' output limits, each with the
/// paper's step command on it (φ −5°, θ 10°, ψ 30°, altitude −30 m).
pub fn paper_axes(
    params: &plant::Params,
    gains: &controller::PidaGains,
) -> [(&'static str, Axis, ChannelGains, f64); 4] {
    let mg = params.mass * params.gravity;
    let rp = gains.limits.roll_pitch * params.arm_length * params.max_thrust;
    let yw = gains.limits.yaw * params.yaw_coefficient * mg;
    [
        (
            "roll",
            Axis {
                inertia: params.ixx,
                u_min: -rp,
                u_max: rp,
            },
            gains.roll,
            (-5f64).to_radians(),
        ),
        (
            "pitch",
            Axis {
                inertia: params.iyy,
                u_min: -rp,
                u_max: rp,
            },
            gains.pitch,
            10f64.to_radians(),
        ),
        (
            "yaw",
            Axis {
                inertia: params.izz,
                u_min: -yw,
                u_max: yw,
            },
            gains.yaw,
            30f64.to_radians(),
        ),
        (
            "altitude",
            Axis {
                inertia: params.mass,
                u_min: -mg,
                u_max: 4.0 * params.max_thrust - mg,
            },
            gains.altitude,
            -30.0,
        ),
    ]
}

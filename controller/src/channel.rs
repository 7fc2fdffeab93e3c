//! One PIDA channel: u = kp·e + ki·∫e + kd·sL(s)·x + ka·(sL(s))²·x, L(s) = 1/(1 + Tf·s) (paper eqs.
//! 21, 25), where x is the error e (the paper) or the negated measurement −y (no derivative kick).
//!
//! ## Discretisation
//! The filter L(s)² is realised with two states, z1 = L·x and z2 = L²·x, so that
//! sL·x = (x − z1)/Tf and (sL)²·x = (x − 2·z1 + z2)/Tf². The states are advanced by the exact
//! zero-order-hold discretisation of ż1 = (x − z1)/Tf, ż2 = (z1 − z2)/Tf (x held over the period), and
//! the integral by the rectangle rule. For a step input every term is therefore exact at the sampling
//! instants; for smoother inputs the error is O(h) (the tests check both against the continuous law).
//! Exact ZOH rather than Tustin because it stays exact and stable for any Tf/h, including the yaw
//! channel's Tf = 11.7 ms at h = 1 ms, where Tustin would warp the filter pole.

use serde::{Deserialize, Serialize};

/// The five numbers of one channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelGains {
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain, per second.
    pub ki: f64,
    /// Derivative gain, seconds.
    pub kd: f64,
    /// Acceleration gain, seconds².
    pub ka: f64,
    /// Derivative filter time constant Tf = T/N, s (> 0).
    pub tf: f64,
}

/// What the derivative and acceleration terms act on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DerivativeOn {
    /// The error r − y, as the paper writes the law: a reference step kicks both terms.
    Error,
    /// The measurement only (−y): reference steps act through kp and ki alone.
    #[default]
    Measurement,
}

/// How the integrator behaves while the output saturates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum AntiWindup {
    /// Integrate always.
    None,
    /// Conditional integration: stop integrating while the output is saturated and the error would
    /// push it further into saturation.
    #[default]
    Conditional,
    /// Back-calculation: feed the saturation excess back into the integrator with tracking time `tt`.
    BackCalculation {
        /// Tracking time constant, s (> 0).
        tt: f64,
    },
}

/// The terms of one update, for logging and tests.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, Default)]
pub struct ChannelOutput {
    /// The output after the limits.
    pub u: f64,
    /// The output before the limits.
    pub unlimited: f64,
    /// Proportional term.
    pub p: f64,
    /// Integral term.
    pub i: f64,
    /// Derivative term.
    pub d: f64,
    /// Acceleration term.
    pub a: f64,
}

/// The channel's memory: everything that affects future outputs. Snapshot and restore it to replay.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ChannelState {
    /// ∫e dt.
    pub integral: f64,
    /// First filter state, L·x.
    pub z1: f64,
    /// Second filter state, L²·x.
    pub z2: f64,
    /// False until the first update, which starts the filter at rest on its input (no start-up kick).
    pub started: bool,
    /// The integral increment of the last update, so that saturation found downstream (the mixer) can
    /// take it back.
    pub last_increment: f64,
    /// The last update's error and unlimited output, for the same purpose.
    pub last_error: f64,
    /// See `last_error`.
    pub last_unlimited: f64,
}

/// One PIDA channel with output limits and anti-windup.
#[derive(Debug, Clone, PartialEq)]
pub struct Pida {
    gains: ChannelGains,
    derivative_on: DerivativeOn,
    anti_windup: AntiWindup,
    limits: (f64, f64),
    state: ChannelState,
    /// (h, e^(−h/Tf)) of the last update: the period rarely changes, and exp is the channel's cost.
    decay_cache: (f64, f64),
}

impl Pida {
    /// A channel at rest. Gains are expected to be validated (see [`crate::PidaGains`]); limits default
    /// to none.
    pub fn new(gains: ChannelGains, derivative_on: DerivativeOn, anti_windup: AntiWindup) -> Self {
        Self {
            gains,
            derivative_on,
            anti_windup,
            limits: (f64::NEG_INFINITY, f64::INFINITY),
            state: ChannelState::default(),
            decay_cache: (f64::NAN, f64::NAN),
        }
    }

    /// Output limits [lo, hi]; the altitude channel moves them every step with the feed-forward.
    pub fn set_limits(&mut self, lo: f64, hi: f64) {
        self.limits = (lo, hi);
    }

    /// The gains in use.
    pub fn gains(&self) -> &ChannelGains {
        &self.gains
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.state = ChannelState::default();
    }

    /// The channel's memory.
    pub fn snapshot(&self) -> ChannelState {
        self.state
    }

    /// Restores a memory taken by [`Pida::snapshot`].
    pub fn restore(&mut self, state: ChannelState) {
        self.state = state;
    }

    /// One sample: reference r and measurement y at t_k, period h (> 0) until the next sample.
    /// Returns u_k and advances the memory to t_k + h.
    pub fn update(&mut self, r: f64, y: f64, h: f64) -> ChannelOutput {
        self.update_with_error(r - y, y, h)
    }

    /// As [`Pida::update`] with the error given (for angles that wrap, e.g. yaw) and the
    /// measurement y used by the derivative-on-measurement mode.
    pub fn update_with_error(&mut self, e: f64, y: f64, h: f64) -> ChannelOutput {
        let g = &self.gains;
        let x = match self.derivative_on {
            DerivativeOn::Error => e,
            DerivativeOn::Measurement => -y,
        };
        let s = &mut self.state;
        if !s.started {
            s.z1 = x;
            s.z2 = x;
            s.started = true;
        }
        let p = g.kp * e;
        let i = g.ki * s.integral;
        let d = g.kd * (x - s.z1) / g.tf;
        let a = g.ka * (x - 2.0 * s.z1 + s.z2) / (g.tf * g.tf);
        let unlimited = p + i + d + a;
        let (lo, hi) = self.limits;
        // max/min rather than clamp: clamp panics on NaN limits or an inverted range.
        let u = unlimited.max(lo).min(hi);

        // Integrator, with anti-windup.
        let increment = integral_increment(self.anti_windup, g.ki, e, unlimited, u, h);
        s.integral += increment;
        s.last_increment = increment;
        s.last_error = e;
        s.last_unlimited = unlimited;
        // Exact ZOH update of the filter chain (see the module docs).
        let ah = h / g.tf;
        if self.decay_cache.0 != h {
            self.decay_cache = (h, (-ah).exp());
        }
        let decay = self.decay_cache.1;
        let z1 = s.z1;
        s.z1 = decay * z1 + (1.0 - decay) * x;
        s.z2 = decay * s.z2 + (1.0 - decay) * x + ah * decay * (z1 - x);
        ChannelOutput {
            u,
            unlimited,
            p,
            i,
            d,
            a,
        }
    }

    /// Tells the channel what the actuator really delivered in its last update (e.g. after the mixer
    /// cut it), so the anti-windup acts on the real saturation and not only on the channel's own
    /// limits. The last integral increment is replaced by the one the delivered value implies.
    pub fn delivered(&mut self, delivered: f64, h: f64) {
        let s = &mut self.state;
        if delivered == s.last_unlimited || !delivered.is_finite() {
            return;
        }
        let increment = integral_increment(
            self.anti_windup,
            self.gains.ki,
            s.last_error,
            s.last_unlimited,
            delivered,
            h,
        );
        s.integral += increment - s.last_increment;
        s.last_increment = increment;
    }
}

/// ∫e increment of one period under the anti-windup scheme, given the unlimited and delivered output.
fn integral_increment(aw: AntiWindup, ki: f64, e: f64, unlimited: f64, delivered: f64, h: f64) -> f64 {
    match aw {
        AntiWindup::None => h * e,
        AntiWindup::Conditional => {
            let pushing_up = unlimited > delivered && ki * e > 0.0;
            let pushing_down = unlimited < delivered && ki * e < 0.0;
            if pushing_up || pushing_down { 0.0 } else { h * e }
        }
        AntiWindup::BackCalculation { tt } => {
            let excess = if ki != 0.0 {
                (delivered - unlimited) / (ki * tt)
            } else {
                0.0
            };
            h * (e + excess)
        }
    }
}

//! One step's integration: RK4 sub-steps split where the disturbance or the turbulence changes,
//! the paper's model or, with a powertrain or drag, the rotors and the wind at every stage.

use super::*;

/// Integrates [t0, t0 + h] from `x0` with thrusts `f`: sub-steps no longer than max_internal_step,
/// split where the disturbance sample (or the turbulence's) changes. With a powertrain `plan` or
/// drag, each sub-step evaluates the rotors and the wind at its stages ([`Rich`]); otherwise the
/// paper's model, unchanged. Returns the state, where an early return stopped, and the
/// powertrain's new state (when it acts).
pub(super) fn integrate(
    plant: &mut Plant,
    h: f64,
    f: &[f64; N_INPUTS],
    plan: Option<&Plan>,
    mut observe: Option<SubStepObserver<'_>>,
) -> Result<(StateVector, Option<f64>, Option<Powertrain>), PlantError> {
    let (p, disturbance, active) = (&plant.params, &mut plant.disturbance, plant.disturbance_active);
    let (x0, t0) = (&plant.state.x, plant.time);
    let rich_path = plan.is_some() || p.has_drag();
    // The paper's actuation (its square roots for the gyroscopic term) only where it is used.
    let act = if rich_path {
        Actuation::with_rotors(p, f, [0.0; N_INPUTS], [0.0; 3])
    } else {
        Actuation::new(p, f)
    };
    let mut rich = rich_path.then(|| Rich {
        plan,
        thrust: *f,
        omega: plant
            .powertrain
            .map_or_else(|| crate::dynamics::rotor_speeds(p, f), |pt| pt.omega),
        soc: plant.powertrain.map_or(1.0, |pt| pt.soc),
        wind: plant.wind.as_deref_mut(),
        input: plant.wind_input,
    });
    let mut x = *x0;
    let t_end = t0 + h;
    let mut t = t0;
    let c_old = x0[THETA].cos();
    while t < t_end {
        let (mut seg_end, d) = if p.disturbance_std > 0.0 {
            let seg_end = next_disturbance_change(p, t)
                .filter(|b| *b < t_end - boundary_tol(p))
                .unwrap_or(t_end);
            if seg_end <= t {
                return Err(PlantError::NoProgress { time: t });
            }
            let mid = 0.5 * (t + seg_end);
            let d = if mid < p.disturbance_start {
                0.0
            } else {
                // Non-negative and finite: `mid` is past the start and both are finite.
                let j = ((mid - p.disturbance_start) / p.disturbance_hold).floor() as u64;
                let d = disturbance.value_on_interval(j, p.disturbance_std);
                if active { d } else { 0.0 }
            };
            (seg_end, d)
        } else {
            (t_end, 0.0)
        };
        if let Some(r) = rich.as_mut() {
            seg_end = r.hold_turbulence(plant.wind_origin, t, seg_end, t_end)?;
        }
        let len = seg_end - t;
        let n = (len / p.max_internal_step).ceil().max(1.0);
        let hs = len / n;
        for i in 0..n as u64 {
            x = match rich.as_mut() {
                None => rk4_step_with(p, &x, &act, d, hs),
                Some(r) => r.sub_step(p, &x, t + i as f64 * hs, d, hs),
            };
            if !x.iter().all(|v| v.is_finite()) {
                return Err(PlantError::NonFiniteState {
                    time: t + (i + 1) as f64 * hs,
                });
            }
            // A sub-step can jump across ±90° without landing near it: a sign change of cos θ is the
            // singularity too.
            let c_new = x[THETA].cos();
            if c_new.abs() < MIN_COS_THETA || c_new.signum() != c_old.signum() {
                return Err(PlantError::EulerSingularity {
                    time: t + (i + 1) as f64 * hs,
                });
            }
            if let Some(obs) = observe.as_mut() {
                let last = seg_end >= t_end && i + 1 == n as u64;
                let now = if last { t_end } else { t + (i + 1) as f64 * hs };
                if obs(now, &x) && !last {
                    return Ok((x, Some(now), rich.and_then(|r| r.powertrain())));
                }
            }
        }
        t = seg_end;
    }
    Ok((x, None, rich.and_then(|r| r.powertrain())))
}

/// What a step with a powertrain heads for, fixed at its start: the thrusts the rotors can give
/// (the idle floor, the battery's sag), their speeds, the voltage.
#[derive(Debug, Clone, Copy)]
pub(super) struct Plan {
    /// The limited thrust commands, N.
    pub(super) thrust: [f64; N_INPUTS],
    /// The rotor speeds they need, rad/s.
    command: [f64; N_INPUTS],
    /// The battery's terminal voltage now, V (0 without one).
    voltage: f64,
    /// The battery's open-circuit voltage now, V (0 without one).
    open_circuit: f64,
}

impl Plan {
    pub(super) fn new(p: &Params, pt: &Powertrain, command: &[f64; N_INPUTS]) -> Self {
        let (fmax, voltage, open_circuit) = match Battery::of(p) {
            None => (p.max_thrust, 0.0, 0.0),
            Some(b) => {
                let e = b.open_circuit(pt.soc);
                let power = electrical_power(p, &pt.omega);
                let v = e - b.current_at(e, power) * p.battery_resistance;
                (p.max_thrust * b.thrust_fraction(v), v, e)
            }
        };
        let fmin = p.thrust_coefficient * p.min_rotor_speed * p.min_rotor_speed;
        let thrust = command.map(|c| c.clamp(fmin, fmax.max(fmin)));
        Self {
            thrust,
            command: thrust.map(|f| (f / p.thrust_coefficient).sqrt()),
            voltage,
            open_circuit,
        }
    }

    /// The mean thrust each rotor gave over `dt` s from the speeds `before` (the command itself
    /// for instant rotors).
    pub(super) fn applied(&self, p: &Params, before: &Powertrain, dt: f64) -> [f64; N_INPUTS] {
        let tau = p.motor_time_constant;
        if tau > 0.0 && dt > 0.0 {
            let e1 = (-dt / tau).exp();
            std::array::from_fn(|i| {
                mean_thrust_decayed(
                    p.thrust_coefficient,
                    before.omega[i],
                    self.command[i],
                    tau,
                    dt,
                    e1,
                )
            })
        } else {
            self.thrust
        }
    }
}

/// The rotors' electrical power at speeds `omega`, W.
fn electrical_power(p: &Params, omega: &[f64; N_INPUTS]) -> f64 {
    p.rotor_power_coefficient * omega.iter().map(|w| w * w * w).sum::<f64>()
}

/// The state a sub-step beyond the paper's model carries: the rotors, the battery, the wind.
struct Rich<'a> {
    plan: Option<&'a Plan>,
    /// The thrusts without a powertrain (the saturated commands).
    thrust: [f64; N_INPUTS],
    omega: [f64; N_INPUTS],
    soc: f64,
    wind: Option<&'a mut Wind>,
    input: [f64; 3],
}

impl Rich<'_> {
    /// Holds the turbulence of the sample [t, …) lies in and returns where this segment must end
    /// (at `seg_end` or the next turbulence sample, whichever is first).
    fn hold_turbulence(&mut self, origin: f64, t: f64, seg_end: f64, t_end: f64) -> Result<f64, PlantError> {
        let Some(w) = self.wind.as_deref_mut().filter(|w| w.has_turbulence()) else {
            return Ok(seg_end);
        };
        let period = w.settings().sample_period;
        let tol = 1e-9 * period;
        let j = ((t - origin) / period + 1e-9).floor().max(0.0);
        let mut b = origin + (j + 1.0) * period;
        if b - t <= tol {
            b += period;
        }
        let end = if b < seg_end - tol && b < t_end - tol {
            b
        } else {
            seg_end
        };
        if end.partial_cmp(&t) != Some(std::cmp::Ordering::Greater) {
            return Err(PlantError::NoProgress { time: t });
        }
        let mid = 0.5 * (t + end);
        w.hold_interval(((mid - origin) / period).floor().max(0.0) as u64);
        Ok(end)
    }

    /// One RK4 sub-step [t, t + hs] with the rotors and the wind evaluated at its stages. Written
    /// out without array maps: they did not inline here and cost a quarter of the sub-step.
    fn sub_step(&mut self, p: &Params, x: &StateVector, t: f64, d: f64, hs: f64) -> StateVector {
        let kf = p.thrust_coefficient;
        let tau = p.motor_time_constant;
        let mut speeds = [self.omega; 3];
        let mut thrusts = [self.thrust; 3];
        match self.plan {
            Some(plan) if tau > 0.0 => {
                // Ω(t) = Ω_cmd + (Ω₀ − Ω_cmd) e^{−t/τ} at the stages 0, hs/2, hs: one exponential.
                let half = (-0.5 * hs / tau).exp();
                let decay = [1.0, half, half * half];
                for k in 0..3 {
                    for i in 0..N_INPUTS {
                        let w = plan.command[i] + (self.omega[i] - plan.command[i]) * decay[k];
                        speeds[k][i] = w;
                        thrusts[k][i] = kf * w * w;
                    }
                }
            }
            Some(plan) => {
                speeds = [plan.command; 3];
                thrusts = [plan.thrust; 3];
            }
            None => {}
        }
        let mut held = self.wind.as_deref().map_or([0.0; 3], Wind::held);
        for (h, i) in held.iter_mut().zip(self.input) {
            *h += i;
        }
        let mut winds = [held; 3];
        if let Some(w) = self.wind.as_deref().filter(|w| w.has_gusts()) {
            for (k, ts) in [t, t + 0.5 * hs, t + hs].into_iter().enumerate() {
                let g = w.gusts_at(ts);
                for i in 0..3 {
                    winds[k][i] += g[i];
                }
            }
        }
        let acts = [
            Actuation::with_rotors(p, &thrusts[0], speeds[0], winds[0]),
            Actuation::with_rotors(p, &thrusts[1], speeds[1], winds[1]),
            Actuation::with_rotors(p, &thrusts[2], speeds[2], winds[2]),
        ];
        let next = rk4_step_varying(p, x, &acts, d, hs);
        // The charge by the midpoint rule, at the open-circuit voltage of the step's start: it
        // moves by about 1e-6 a millisecond, so the error is far below anything that acts.
        if let (Some(b), Some(plan)) = (Battery::of(p), self.plan) {
            let i = b.current_at(plan.open_circuit, electrical_power(p, &speeds[1]));
            self.soc = b.soc_after(self.soc, i, hs).max(0.0);
        }
        self.omega = speeds[2];
        next
    }

    fn powertrain(self) -> Option<Powertrain> {
        self.plan.map(|plan| Powertrain {
            omega: self.omega,
            soc: self.soc,
            voltage: plan.voltage,
        })
    }
}

pub(super) fn no_drag() -> PlantError {
    PlantError::InvalidParameter {
        name: "drag_x",
        value: 0.0,
        reason: "wind acts through drag, and this airframe has none (drag_x, drag_y, drag_z, rotor_drag and rotor_inflow are all 0): the wind would change nothing; give drag coefficients or an airframe that has them".into(),
    }
}

/// Tolerance for "this time is on a disturbance boundary", so that accumulated rounding in t never
/// creates sliver sub-steps.
pub(super) fn boundary_tol(p: &Params) -> f64 {
    1e-9 * p.disturbance_hold
}

/// The first time after `t` at which the disturbance sample changes.
pub(super) fn next_disturbance_change(p: &Params, t: f64) -> Option<f64> {
    let tol = boundary_tol(p);
    if t < p.disturbance_start - tol {
        return Some(p.disturbance_start);
    }
    let j = ((t - p.disturbance_start) / p.disturbance_hold).floor() + 1.0;
    let mut b = p.disturbance_start + j * p.disturbance_hold;
    if b - t <= tol {
        b += p.disturbance_hold;
    }
    b.is_finite().then_some(b)
}

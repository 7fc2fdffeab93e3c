//! The stateful plant: true state, time, actuators, the seeded disturbance and sensor noise.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::PlantError;
use crate::dynamics::{Actuation, rk4_step_varying, rk4_step_with, saturate};
use crate::params::Params;
use crate::rotors::{Battery, mean_thrust_decayed};
use crate::state::{N_INPUTS, P, PHI, PSI, Q, R, State, StateVector, THETA, X, Y, Z};
use crate::wind::{Wind, WindSettings};

mod integrate;
mod measurement;
use integrate::{Plan, boundary_tol, integrate, next_disturbance_change, no_drag};
pub use measurement::Measurement;

/// Smallest |cos θ| the Euler-angle kinematics accept; beyond it the inverse of eq. (1) blows up.
const MIN_COS_THETA: f64 = 1e-6;

/// RNG stream of the roll disturbance. Disturbance and sensors draw from separate streams of the same
/// seed, so switching sensor noise on or off leaves the disturbance sequence unchanged.
const STREAM_DISTURBANCE: u64 = 0;
/// RNG stream of the sensors.
const STREAM_SENSORS: u64 = 1;

/// The roll disturbance: a zero-order-held sequence of independent normal draws, one per hold
/// interval j = floor((t − start) / hold). Draws are made in interval order whatever the step lengths
/// the host uses, so the disturbance seen at a given time does not depend on how time was stepped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Disturbance {
    rng: ChaCha8Rng,
    /// Index of the interval `value` belongs to; `None` before the first draw.
    interval: Option<u64>,
    /// Current angular acceleration, rad/s².
    value: f64,
}

impl Disturbance {
    /// The value on interval `j`, drawing every interval up to `j` that was not drawn yet.
    fn value_on_interval(&mut self, j: u64, std: f64) -> f64 {
        while self.interval.is_none_or(|i| i < j) {
            let z: f64 = self.rng.sample(StandardNormal);
            self.value = std * z;
            self.interval = Some(self.interval.map_or(0, |i| i + 1));
        }
        self.value
    }
}

/// The quadcopter: parameters, true state, simulation time, the last applied (saturated) thrusts and
/// the seeded random streams. Cloning or serialising it captures everything that affects the future,
/// so a restored copy replays bit-identically.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plant {
    params: Params,
    state: State,
    time: f64,
    thrust: [f64; N_INPUTS],
    disturbance: Disturbance,
    /// False switches the roll disturbance off (an FMU input); the draws for the skipped intervals are
    /// still made when it comes back on, so the sequence stays tied to time.
    #[serde(default = "yes")]
    disturbance_active: bool,
    /// Boxed for the same reason as the wind: read only when the sensors are sampled.
    sensor_rng: Box<ChaCha8Rng>,
    /// Which sensor groups are inside a dropout burst (attitude, rates, altitude, position); `None`
    /// before the first sample, which is drawn from the chain's stationary distribution.
    #[serde(default)]
    missing: Option<[bool; 4]>,
    /// Samples taken but not delivered yet (at most `latency_periods`), oldest first.
    #[serde(default)]
    in_flight: VecDeque<Measurement>,
    /// The rotors' speeds and the battery's charge, when the powertrain model acts
    /// ([`Params::has_powertrain`]); `None` on the paper's model.
    #[serde(default)]
    powertrain: Option<Powertrain>,
    /// The wind model, when one blows. Boxed: it is large (its turbulence stream and gusts) and
    /// most plants have none, and a plant stepped among thousands (the vector environment) reads
    /// fewer cache lines a step without it inline (serde sees through the box: the same snapshot).
    #[serde(default)]
    wind: Option<Box<Wind>>,
    /// When the wind's turbulence sample 0 began (the plant's start time), s.
    #[serde(default)]
    wind_origin: f64,
    /// Wind from outside (an FMU's `wind.*` inputs), NED, m/s, added to the model's.
    #[serde(default)]
    wind_input: [f64; 3],
}

/// The powertrain's state: what the rotors turn at and what the battery holds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Powertrain {
    /// Rotor speeds Ω_i, rad/s.
    pub omega: [f64; N_INPUTS],
    /// State of charge, in [0, 1] (1 without a battery).
    pub soc: f64,
    /// The battery's terminal voltage at the last step's start, V (0 without a battery).
    pub voltage: f64,
}

fn yes() -> bool {
    true
}

impl Plant {
    /// A plant at `state` and time 0, with every random draw derived from `seed`.
    pub fn new(params: Params, state: State, seed: u64) -> Result<Self, PlantError> {
        params.validate()?;
        check_state(&state)?;
        let mut dist_rng = ChaCha8Rng::seed_from_u64(seed);
        dist_rng.set_stream(STREAM_DISTURBANCE);
        let mut sensor_rng = ChaCha8Rng::seed_from_u64(seed);
        sensor_rng.set_stream(STREAM_SENSORS);
        let powertrain = params.has_powertrain().then(|| {
            let w = params.hover_rotor_speed();
            Powertrain {
                omega: [w; N_INPUTS],
                soc: params.battery_soc,
                voltage: 0.0,
            }
        });
        Ok(Self {
            params,
            state,
            time: 0.0,
            thrust: [0.0; N_INPUTS],
            disturbance: Disturbance {
                rng: dist_rng,
                interval: None,
                value: 0.0,
            },
            disturbance_active: true,
            sensor_rng: Box::new(sensor_rng),
            missing: None,
            in_flight: VecDeque::new(),
            powertrain,
            wind: None,
            wind_origin: 0.0,
            wind_input: [0.0; 3],
        })
    }

    /// The same plant in `settings`' wind, drawn from the wind stream of `seed` (a calm
    /// `settings` leaves it windless, bit for bit). Call it before the first step: the turbulence's
    /// samples count from the plant's time now. Wind acts through drag only: an airframe without
    /// drag coefficients is refused (the wind would do nothing, silently).
    pub fn with_wind(mut self, settings: WindSettings, seed: u64) -> Result<Self, PlantError> {
        settings.check()?;
        if settings.is_calm() {
            return Ok(self);
        }
        if !self.params.has_drag() {
            return Err(no_drag());
        }
        let period = settings.sample_period;
        self.wind = Some(Box::new(Wind::new(settings, period, seed)?));
        self.wind_origin = self.time;
        Ok(self)
    }

    /// Sets the wind from outside (an FMU's inputs), NED, m/s, added to the model's from the next
    /// step on. Refused when not finite, or when it blows on an airframe without drag.
    pub fn set_wind_input(&mut self, wind: [f64; 3]) -> Result<(), PlantError> {
        if let Some(v) = wind.iter().find(|v| !v.is_finite()) {
            return Err(PlantError::InvalidParameter {
                name: "wind input",
                value: *v,
                reason: "must be finite".into(),
            });
        }
        if wind != [0.0; 3] && !self.params.has_drag() {
            return Err(no_drag());
        }
        self.wind_input = wind;
        Ok(())
    }

    /// The wind acting now (the model's and the input's), NED, m/s.
    pub fn wind(&self) -> [f64; 3] {
        let mut v = self.wind.as_ref().map_or([0.0; 3], |w| w.velocity(self.time));
        for (vi, ii) in v.iter_mut().zip(self.wind_input) {
            *vi += ii;
        }
        v
    }

    /// The rotor speeds, rad/s: the powertrain's when it acts, else those of the applied thrusts.
    pub fn rotor_speeds(&self) -> [f64; N_INPUTS] {
        match &self.powertrain {
            Some(pt) => pt.omega,
            None => crate::dynamics::rotor_speeds(&self.params, &self.thrust),
        }
    }

    /// The battery's state of charge, in [0, 1] (1 without a battery).
    pub fn state_of_charge(&self) -> f64 {
        match (&self.powertrain, self.params.battery_cells) {
            (Some(pt), 1..) => pt.soc,
            _ => 1.0,
        }
    }

    /// The battery's terminal voltage at the last step's start, V (0 without a battery).
    pub fn battery_voltage(&self) -> f64 {
        self.powertrain.map_or(0.0, |pt| pt.voltage)
    }

    /// The same plant starting at time `t0` instead of 0 (an FMU's start time). The disturbance
    /// start stays an absolute time.
    pub fn starting_at(mut self, t0: f64) -> Result<Self, PlantError> {
        if !t0.is_finite() {
            return Err(PlantError::InvalidState {
                reason: format!("start time {t0} is not finite"),
            });
        }
        self.time = t0;
        Ok(self)
    }

    /// Switches the roll disturbance on or off from the next step.
    pub fn set_disturbance_active(&mut self, active: bool) {
        self.disturbance_active = active;
    }

    /// The parameters in use.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The true state (not what the sensors see).
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Replaces the true state (e.g. to start from a perturbation); rejected if not finite or singular.
    pub fn set_state(&mut self, state: State) -> Result<(), PlantError> {
        check_state(&state)?;
        self.state = state;
        Ok(())
    }

    /// Simulation time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Rotor thrusts applied during the last step, after saturation, N.
    pub fn applied_thrust(&self) -> [f64; N_INPUTS] {
        self.thrust
    }

    /// Roll disturbance (angular acceleration, rad/s²) acting during the last sub-step.
    pub fn roll_disturbance(&self) -> f64 {
        if !self.disturbance_active
            || self.params.disturbance_std == 0.0
            || self.disturbance.interval.is_none()
        {
            0.0
        } else {
            self.disturbance.value
        }
    }

    /// Advances the plant by `h` seconds with the commanded rotor thrusts held constant (zero-order
    /// hold). Commands are saturated to [0, F_max]. The step is integrated by RK4 with sub-steps no
    /// longer than `max_internal_step`, split where the disturbance sample changes.
    ///
    /// On error nothing changes: the state, time and random streams are those before the call.
    pub fn step(&mut self, thrust_command: [f64; N_INPUTS], h: f64) -> Result<(), PlantError> {
        self.step_inner(thrust_command, h, None).map(|_| ())
    }

    /// [`Plant::step`], calling `observe(t, x)` after every internal RK4 sub-step with its end time
    /// and state (an FMI 3 FMU's intermediate update). When `observe` returns true the step ends
    /// there: the plant is left at that sub-step's time and state and `Ok(Some(t))` says where (an
    /// early return); otherwise `Ok(None)` and the plant is exactly where [`Plant::step`] leaves it.
    /// The sub-steps are the same with or without an observer, so the results are too.
    pub fn step_observed(
        &mut self,
        thrust_command: [f64; N_INPUTS],
        h: f64,
        observe: &mut dyn FnMut(f64, &StateVector) -> bool,
    ) -> Result<Option<f64>, PlantError> {
        self.step_inner(thrust_command, h, Some(observe))
    }

    fn step_inner(
        &mut self,
        thrust_command: [f64; N_INPUTS],
        h: f64,
        observe: Option<SubStepObserver<'_>>,
    ) -> Result<Option<f64>, PlantError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(PlantError::InvalidStepSize { h });
        }
        let limit = self.params.max_step();
        if h > limit {
            return Err(PlantError::StepTooLong { h, limit });
        }
        if let Some(i) = thrust_command.iter().position(|v| !v.is_finite()) {
            return Err(PlantError::NonFiniteInput {
                rotor: i + 1,
                value: thrust_command[i],
            });
        }
        let (f, plan) = match &self.powertrain {
            None => (saturate(&self.params, &thrust_command), None),
            Some(pt) => {
                let plan = Plan::new(&self.params, pt, &thrust_command);
                (plan.thrust, Some(plan))
            }
        };
        let wind_before = self.wind.as_deref().map(Wind::mark);
        // The disturbance is advanced in place (no copy of its RNG on the hot path); on error its
        // three fields are put back, so a refused step still changes nothing. Without a
        // disturbance the integrator never draws, so its stream's position is not read either.
        let saved = (
            self.disturbance.interval,
            self.disturbance.value,
            (self.params.disturbance_std > 0.0).then(|| self.disturbance.rng.get_word_pos()),
        );
        let result = integrate(self, h, &f, plan.as_ref(), observe);
        match result {
            Ok((x, early, powertrain)) => {
                self.state.x = x;
                let t0 = self.time;
                match early {
                    Some(t) => self.time = t,
                    None => self.time += h,
                }
                self.thrust = match (&plan, &self.powertrain) {
                    (Some(plan), Some(pt)) => plan.applied(&self.params, pt, self.time - t0),
                    _ => f,
                };
                if let Some(pt) = powertrain {
                    self.powertrain = Some(pt);
                }
                Ok(early)
            }
            Err(e) => {
                self.disturbance.interval = saved.0;
                self.disturbance.value = saved.1;
                if let Some(pos) = saved.2 {
                    self.disturbance.rng.set_word_pos(pos);
                }
                if let (Some(w), Some(m)) = (self.wind.as_mut(), wind_before) {
                    w.reset_to(&m);
                }
                Err(e)
            }
        }
    }

    /// Sets the simulation time (a Model Exchange host's `fmi2SetTime`); the state is not moved.
    pub fn set_time(&mut self, t: f64) -> Result<(), PlantError> {
        if !t.is_finite() {
            return Err(PlantError::InvalidState {
                reason: format!("time {t} is not finite"),
            });
        }
        self.time = t;
        Ok(())
    }

    /// Makes the roll disturbance the sample that acts just after time `t` (right-continuous: at a
    /// boundary, the new interval's), drawing every interval up to it. For hosts that integrate
    /// the dynamics themselves (Model Exchange): the disturbance is a discrete state that changes at
    /// the times [`Plant::next_disturbance_change`] gives, the same sample [`Plant::step`] uses on
    /// that interval. Before the disturbance starts, none acts.
    pub fn hold_disturbance_at(&mut self, t: f64) {
        let p = &self.params;
        if p.disturbance_std > 0.0 && t >= p.disturbance_start - boundary_tol(p) {
            let j = ((t - p.disturbance_start) / p.disturbance_hold + 1e-9)
                .floor()
                .max(0.0) as u64;
            self.disturbance.value_on_interval(j, p.disturbance_std);
        }
    }

    /// The first time after `t` at which the roll disturbance changes (`None` without one).
    pub fn next_disturbance_change(&self, t: f64) -> Option<f64> {
        (self.params.disturbance_std > 0.0)
            .then(|| next_disturbance_change(&self.params, t))
            .flatten()
    }

    /// The state derivative now, for rotor thrust commands `command` (saturated as [`Plant::step`]
    /// does) and the disturbance [`Plant::roll_disturbance`] reports.
    /// With drag, the rotors turn at the speeds of these thrusts and the wind is
    /// [`Plant::wind`] now (the powertrain's lag and battery need states of their own, which
    /// Model Exchange hosts do not integrate: [`Params::has_powertrain`] plants have none here).
    pub fn derivative(&self, command: &[f64; N_INPUTS]) -> StateVector {
        self.derivative_in(command, self.wind_input)
    }

    /// [`Plant::derivative`] with the outside wind `wind_input` (NED, m/s) in place of the one
    /// set by [`Plant::set_wind_input`]: a Model Exchange host changes its inputs between steps.
    pub fn derivative_in(&self, command: &[f64; N_INPUTS], wind_input: [f64; 3]) -> StateVector {
        let f = saturate(&self.params, command);
        if self.params.has_drag() {
            let omega = crate::dynamics::rotor_speeds(&self.params, &f);
            let mut wind = self.wind.as_ref().map_or([0.0; 3], |w| w.velocity(self.time));
            for (v, i) in wind.iter_mut().zip(wind_input) {
                *v += i;
            }
            let act = Actuation::with_rotors(&self.params, &f, omega, wind);
            return crate::dynamics::derivatives_with(
                &self.params,
                &self.state.x,
                &act,
                self.roll_disturbance(),
            );
        }
        crate::dynamics::derivatives(&self.params, &self.state.x, &f, self.roll_disturbance())
    }

    /// Samples every sensor from the current true state and returns the sample taken
    /// `latency_periods` calls ago (every group missing while nothing has arrived yet). A sample is
    /// the true value plus zero-mean normal noise of the configured level, each group missing as its
    /// burst chain says (see [`Params::dropout_burst_length`]). The same number of draws is made
    /// whatever the noise levels and dropout settings, so runs that differ only in them share random
    /// numbers.
    pub fn measure(&mut self) -> Measurement {
        let sample = self.sample();
        let n = self.params.latency_periods as usize;
        if n == 0 {
            return sample;
        }
        self.in_flight.push_back(sample);
        if self.in_flight.len() > n {
            self.in_flight.pop_front().unwrap_or(NOTHING)
        } else {
            NOTHING
        }
    }

    /// One sample of every sensor, now.
    fn sample(&mut self) -> Measurement {
        let p = &self.params;
        let x = &self.state.x;
        let rng = &mut self.sensor_rng;
        let mut noisy = |value: f64, std: f64| {
            let z: f64 = rng.sample(StandardNormal);
            value + std * z
        };
        let attitude = [
            noisy(x[PHI], p.noise_attitude),
            noisy(x[THETA], p.noise_attitude),
            noisy(x[PSI], p.noise_attitude),
        ];
        let rates = [
            noisy(x[P], p.noise_rates),
            noisy(x[Q], p.noise_rates),
            noisy(x[R], p.noise_rates),
        ];
        let altitude = noisy(-x[Z], p.noise_altitude);
        let position = [
            noisy(x[X], p.noise_position),
            noisy(x[Y], p.noise_position),
            noisy(x[Z], p.noise_position),
        ];
        let missing = self.next_missing();
        Measurement {
            attitude: (!missing[0]).then_some(attitude),
            rates: (!missing[1]).then_some(rates),
            altitude: (!missing[2]).then_some(altitude),
            position: (!missing[3]).then_some(position),
            // A sample with every group missing delivers nothing, not even a time.
            taken: missing.iter().any(|m| !m).then_some(self.time),
        }
    }

    /// Advances each group's two-state burst chain by one sample (one uniform draw per group).
    fn next_missing(&mut self) -> [bool; 4] {
        let fractions = self.params.dropout();
        let l = self.params.dropout_burst_length;
        let mut next = [false; 4];
        for (i, p) in fractions.into_iter().enumerate() {
            let u = self.sensor_rng.random::<f64>();
            next[i] = match self.missing.map(|m| m[i]) {
                // First sample: the stationary distribution.
                None => u < p,
                // Inside a burst: it goes on with probability 1 - 1/L.
                Some(true) => u < 1.0 - 1.0 / l,
                // Between bursts: one starts with probability p / (L (1 - p)).
                Some(false) => u < p / (l * (1.0 - p)),
            };
        }
        self.missing = Some(next);
        next
    }
}

/// Called after every RK4 sub-step with its end time and state; true ends the step there.
pub type SubStepObserver<'a> = &'a mut dyn FnMut(f64, &StateVector) -> bool;

/// What a sensor with latency delivers before its first sample arrives.
const NOTHING: Measurement = Measurement {
    attitude: None,
    rates: None,
    altitude: None,
    position: None,
    taken: None,
};

fn check_state(state: &State) -> Result<(), PlantError> {
    if !state.is_finite() {
        return Err(PlantError::InvalidState {
            reason: "a component is not finite".into(),
        });
    }
    if state.x[THETA].cos().abs() < MIN_COS_THETA {
        return Err(PlantError::InvalidState {
            reason: format!(
                "pitch {} rad is at the Euler-angle singularity (±90°)",
                state.x[THETA]
            ),
        });
    }
    Ok(())
}

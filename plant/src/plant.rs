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

/// Smallest |cos θ| the Euler-angle kinematics accept; beyond it the inverse of eq. (1) blows up.
const MIN_COS_THETA: f64 = 1e-6;

/// RNG stream of the roll disturbance. Disturbance and sensors draw from separate streams of the same
/// seed, so switching sensor noise on or off leaves the disturbance sequence unchanged.
const STREAM_DISTURBANCE: u64 = 0;
/// RNG stream of the sensors.
const STREAM_SENSORS: u64 = 1;

/// One sample of every sensor; `None` where the sensor group dropped out.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// Measured Euler angles (φ, θ, ψ), rad.
    pub attitude: Option<[f64; 3]>,
    /// Measured body rates (p, q, r), rad/s.
    pub rates: Option<[f64; 3]>,
    /// Measured altitude h, m.
    pub altitude: Option<f64>,
    /// Measured NED position (x, y, z), m.
    pub position: Option<[f64; 3]>,
    /// When the sample was taken, s (simulation time): a latency delays the sample's arrival, not
    /// its stamp, so a filter can fuse it at its own time. `None` where no sample arrived, or where
    /// the source does not say (a host that reads an FMU without the stamp output).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub taken: Option<f64>,
}

/// The sensor outputs in one flat order, as the FMU publishes them (`meas.*`) and hosts read them:
/// φ, θ, ψ, p, q, r, altitude, x, y, z; the validity flags in the order attitude, rates, altitude,
/// position. One place for that layout.
impl Measurement {
    /// Number of flat sensor values.
    pub const FLAT: usize = 10;

    /// What a noiseless, complete sample of `state` reads.
    pub fn noiseless(state: &State) -> Self {
        let x = &state.x;
        Self {
            attitude: Some([x[6], x[7], x[8]]),
            rates: Some([x[9], x[10], x[11]]),
            altitude: Some(-x[2]),
            position: Some([x[0], x[1], x[2]]),
            taken: None,
        }
    }

    /// The same sample stamped with the time it was taken.
    pub fn taken_at(mut self, taken: Option<f64>) -> Self {
        self.taken = taken;
        self
    }

    /// Whether any sensor group delivered.
    pub fn any(&self) -> bool {
        self.validity().iter().any(|v| *v)
    }

    /// Which groups delivered: attitude, rates, altitude, position.
    pub fn validity(&self) -> [bool; 4] {
        [
            self.attitude.is_some(),
            self.rates.is_some(),
            self.altitude.is_some(),
            self.position.is_some(),
        ]
    }

    /// Writes the groups that delivered into `flat`; a missing group keeps its earlier values (the
    /// FMU holds the last reading of a sensor that dropped out).
    pub fn store_into(&self, flat: &mut [f64; Self::FLAT]) {
        if let Some(a) = self.attitude {
            flat[0..3].copy_from_slice(&a);
        }
        if let Some(r) = self.rates {
            flat[3..6].copy_from_slice(&r);
        }
        if let Some(h) = self.altitude {
            flat[6] = h;
        }
        if let Some(p) = self.position {
            flat[7..10].copy_from_slice(&p);
        }
    }

    /// The sample from flat values and validity flags (a group whose flag is false is missing).
    pub fn from_flat(flat: &[f64], valid: [bool; 4]) -> Self {
        let three = |i: usize| [flat[i], flat[i + 1], flat[i + 2]];
        Self {
            attitude: valid[0].then(|| three(0)),
            rates: valid[1].then(|| three(3)),
            altitude: valid[2].then_some(flat[6]),
            position: valid[3].then(|| three(7)),
            taken: None,
        }
    }
}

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
    sensor_rng: ChaCha8Rng,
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
    /// The wind model, when one blows.
    #[serde(default)]
    wind: Option<Wind>,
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
            sensor_rng,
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
        self.wind = Some(Wind::new(settings, period, seed)?);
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
        let wind_before = self.wind.as_ref().map(Wind::mark);
        // The disturbance is advanced in place (no copy of its RNG on the hot path); on error its
        // three fields are put back, so a refused step still changes nothing.
        let saved = (
            self.disturbance.interval,
            self.disturbance.value,
            self.disturbance.rng.get_word_pos(),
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
                self.disturbance.rng.set_word_pos(saved.2);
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

/// Integrates [t0, t0 + h] from `x0` with thrusts `f`: sub-steps no longer than max_internal_step,
/// split where the disturbance sample (or the turbulence's) changes. With a powertrain `plan` or
/// drag, each sub-step evaluates the rotors and the wind at its stages ([`Rich`]); otherwise the
/// paper's model, unchanged. Returns the state, where an early return stopped, and the
/// powertrain's new state (when it acts).
fn integrate(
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
        wind: plant.wind.as_mut(),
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
struct Plan {
    /// The limited thrust commands, N.
    thrust: [f64; N_INPUTS],
    /// The rotor speeds they need, rad/s.
    command: [f64; N_INPUTS],
    /// The battery's terminal voltage now, V (0 without one).
    voltage: f64,
    /// The battery's open-circuit voltage now, V (0 without one).
    open_circuit: f64,
}

impl Plan {
    fn new(p: &Params, pt: &Powertrain, command: &[f64; N_INPUTS]) -> Self {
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
    fn applied(&self, p: &Params, before: &Powertrain, dt: f64) -> [f64; N_INPUTS] {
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

fn no_drag() -> PlantError {
    PlantError::InvalidParameter {
        name: "drag_x",
        value: 0.0,
        reason: "wind acts through drag, and this airframe has none (drag_x, drag_y, drag_z, rotor_drag and rotor_inflow are all 0): the wind would change nothing; give drag coefficients or an airframe that has them".into(),
    }
}

/// Tolerance for "this time is on a disturbance boundary", so that accumulated rounding in t never
/// creates sliver sub-steps.
fn boundary_tol(p: &Params) -> f64 {
    1e-9 * p.disturbance_hold
}

/// The first time after `t` at which the disturbance sample changes.
fn next_disturbance_change(p: &Params, t: f64) -> Option<f64> {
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

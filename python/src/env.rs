//! The reinforcement-learning core behind `pida.envs`: N vehicles stepped in Rust, across threads,
//! the GIL released, observations written into arrays the caller allocated once.
//!
//! Every vehicle is independent and draws only from its own seeded streams (the plant's, its
//! estimator's, its start's), and a thread only ever steps whole vehicles, so the results are the
//! same bits for any N, any partition and any thread count: vehicle i of a batch is the single
//! environment seeded with the batch's seed + i (pytest checks it).
//!
//! Tasks, observation, actions and reward are documented in docs/python.md; the constants here
//! are the documented values.

use controller::{Cascade, ControllerGains, ControllerKind, VelocitySource};
use numpy::{PyReadonlyArray2, PyReadwriteArray1, PyReadwriteArray2, PyUntypedArrayMethods};
use plant::{Plant, State};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scenario::Scenario;
use sim::{EstimatorComponent, EstimatorKind, EstimatorSlot};

use std::sync::Arc;

use crate::env_workers::{Job, Reply, Worker};
use crate::value_error;

/// Observation length: position error (3, NED, m), body velocity (3, m/s), roll, pitch and heading
/// error (3, rad), body rates (3, rad/s), the target's velocity (3, NED, m/s).
pub const OBS: usize = 15;
/// Beyond this distance from the target (m) the vehicle is lost: the episode terminates.
const LOST: f64 = 5.0;
/// Reward added at a termination.
const TERMINAL_PENALTY: f64 = -10.0;
/// Largest body-rate command of the `rates` action, rad/s.
const MAX_RATE: f64 = 4.0;
/// The position step of the `step` task (north, east, up, m) and when it comes, s.
const STEP: ([f64; 3], f64) = ([1.0, 1.0, 1.0], 1.0);

/// What the vehicle is asked to do.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Task {
    Hover,
    Step,
    Spiral,
}

/// What an action is.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Action {
    /// Four rotor thrusts, each in [−1, 1] ↦ [0, F_max].
    Thrust,
    /// Collective in [−1, 1] ↦ [0, 4 F_max] and body rates in [−1, 1] ↦ ±[`MAX_RATE`], flown by
    /// the cascade's rate loop.
    Rates,
}

/// Everything the vehicles of a batch share.
pub struct Common {
    task: Task,
    action: Action,
    estimator: Option<EstimatorKind>,
    scenario: Scenario,
    rate_gains: Option<controller::CascadeGains>,
    max_steps: u64,
    spread: f64,
}

/// One vehicle.
pub struct Vehicle {
    plant: Plant,
    estimator: Option<Box<EstimatorSlot>>,
    rate: Option<Box<Cascade>>,
    /// x̂ (or the truth) at step k: what the observation was made of and the rate loop flies on.
    x: State,
    k: u64,
    seed: u64,
    episode: u64,
    needs_reset: bool,
}

/// The seed of episode `episode` of a vehicle seeded with `seed`: SplitMix64's finaliser of the
/// pair, so that neighbouring seeds and episodes give unrelated streams.
fn episode_seed(seed: u64, episode: u64) -> u64 {
    let mut z = seed
        ^ episode
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Common {
    /// The target at t: position (NED, m), velocity (NED, m/s), heading (rad).
    fn target(&self, t: f64) -> ([f64; 3], [f64; 3], f64) {
        let i = &self.scenario.initial;
        let home = [i.position[0], i.position[1], -i.altitude];
        let yaw = i.attitude_deg[2].to_radians();
        match self.task {
            Task::Hover => (home, [0.0; 3], yaw),
            Task::Step if t < STEP.1 => (home, [0.0; 3], yaw),
            Task::Step => {
                let [n, e, up] = STEP.0;
                ([home[0] + n, home[1] + e, home[2] - up], [0.0; 3], yaw)
            }
            Task::Spiral => {
                let sp = self.scenario.reference.setpoint(t, i);
                let p = sp.position.unwrap_or([home[0], home[1]]);
                let v = sp.velocity.unwrap_or([0.0; 3]);
                ([p[0], p[1], -sp.altitude], [v[0], v[1], -v[2]], sp.attitude[2])
            }
        }
    }

    /// A vehicle at the start of episode `episode` of `seed`: the scenario's start moved by a
    /// uniform draw within ±spread m in each axis and ±spread/10 rad in roll and pitch.
    fn start(&self, seed: u64, episode: u64) -> Result<Vehicle, String> {
        let s = episode_seed(seed, episode);
        let mut rng = ChaCha8Rng::seed_from_u64(s);
        let mut sc = self.scenario.clone();
        let d = self.spread;
        let mut draw = || if d > 0.0 { rng.random_range(-d..=d) } else { 0.0 };
        sc.initial.position[0] += draw();
        sc.initial.position[1] += draw();
        sc.initial.altitude += draw();
        sc.initial.attitude_deg[0] += (draw() / 10.0).to_degrees();
        sc.initial.attitude_deg[1] += (draw() / 10.0).to_degrees();
        let plant = Plant::new(sc.plant_params(), sc.initial_state(), s)
            .and_then(|p| p.with_wind(sc.wind.clone(), s))
            .map_err(|e| e.to_string())?;
        let estimator = self
            .estimator
            .map(|kind| Box::new(EstimatorSlot::new(&sc, s, kind)));
        let rate = self
            .rate_gains
            .as_ref()
            .map(|g| Box::new(Cascade::new(g, &sc.model_params(), VelocitySource::Observer)));
        let x = *plant.state();
        Ok(Vehicle {
            x,
            plant,
            estimator,
            rate,
            k: 0,
            seed,
            episode,
            needs_reset: false,
        })
    }
}

impl Vehicle {
    /// x̂_k (or the truth): measures and estimates when an estimator observes.
    fn observe(&mut self) -> State {
        self.x = match &mut self.estimator {
            None => *self.plant.state(),
            Some(e) => {
                let y = self.plant.measure();
                e.estimate(self.k, &y, &self.plant.applied_thrust())
            }
        };
        self.x
    }

    /// The observation of x̂ at step k, and the distance to the target.
    fn write_obs(&self, c: &Common, x: &State, out: &mut [f32]) -> f64 {
        let t = self.k as f64 * c.scenario.period;
        let (p, v, yaw) = c.target(t);
        let e = [x.x[0] - p[0], x.x[1] - p[1], x.x[2] - p[2]];
        let (sy, cy) = (x.x[8] - yaw).sin_cos();
        let dpsi = sy.atan2(cy);
        let values = [
            e[0], e[1], e[2], x.x[3], x.x[4], x.x[5], x.x[6], x.x[7], dpsi, x.x[9], x.x[10], x.x[11], v[0],
            v[1], v[2],
        ];
        for (o, v) in out.iter_mut().zip(values) {
            *o = v as f32;
        }
        (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
    }

    /// The rotor thrusts an action asks for, N.
    fn thrust(&mut self, c: &Common, a: &[f64], x: &State) -> [f64; 4] {
        let fmax = self.plant.params().max_thrust;
        match (c.action, &mut self.rate) {
            (Action::Rates, Some(rate)) => {
                let total = 4.0 * fmax * (a[0].clamp(-1.0, 1.0) + 1.0) / 2.0;
                let rates = [1, 2, 3].map(|i| a[i].clamp(-1.0, 1.0) * MAX_RATE);
                rate.rate_step(rates, x, total, c.scenario.period).thrust
            }
            _ => [0, 1, 2, 3].map(|i| fmax * (a[i].clamp(-1.0, 1.0) + 1.0) / 2.0),
        }
    }

    /// One step with action `a`; writes the next observation, returns (reward, terminated,
    /// truncated). With autoreset (NEXT_STEP), a vehicle whose episode ended starts its next one
    /// instead, ignoring the action (reward 0).
    fn step(&mut self, c: &Common, a: &[f64], obs: &mut [f32]) -> (f64, bool, bool) {
        if self.needs_reset {
            self.reset(c, self.seed, self.episode + 1, obs);
            return (0.0, false, false);
        }
        // The rate loop flies on the x̂_k the observation was made of.
        let x = self.x;
        let u = self.thrust(c, a, &x);
        let refused = self.plant.step(u, c.scenario.period).is_err();
        if !refused {
            self.k += 1;
        }
        let x = self.observe();
        let dist = self.write_obs(c, &x, obs);
        let w = (x.x[9] * x.x[9] + x.x[10] * x.x[10] + x.x[11] * x.x[11]).sqrt();
        let dpsi = f64::from(obs[8]).abs();
        let mut reward = -(dist + 0.1 * dpsi + 0.01 * w);
        let terminated = refused || !dist.is_finite() || dist > LOST;
        if terminated {
            reward += TERMINAL_PENALTY;
        }
        let truncated = !terminated && self.k >= c.max_steps;
        self.needs_reset = terminated || truncated;
        (reward, terminated, truncated)
    }

    /// Starts episode 0 of `seed`, or without a seed the next episode, and writes the first
    /// observation.
    pub fn restart(&mut self, c: &Common, seed: Option<u64>, obs: &mut [f32]) -> Result<(), String> {
        let (s, e) = match seed {
            Some(s) => (s, 0),
            None => (self.seed, self.episode + 1),
        };
        *self = c.start(s, e)?;
        let x = self.observe();
        self.write_obs(c, &x, obs);
        Ok(())
    }

    fn reset(&mut self, c: &Common, seed: u64, episode: u64, obs: &mut [f32]) {
        match c.start(seed, episode) {
            Ok(v) => *self = v,
            // The scenario was checked when the batch was made; a start it refuses now would be a
            // defect, and the vehicle keeps its last state rather than panic across the boundary.
            Err(_) => self.needs_reset = false,
        }
        let x = self.observe();
        self.write_obs(c, &x, obs);
    }
}

/// `N` vehicles flying one task. Python's `pida.envs` wraps it as Gymnasium environments.
#[pyclass(module = "pida._core")]
pub struct VecEnv {
    common: Arc<Common>,
    /// The calling thread's share (the first vehicles). Behind a mutex only because a Python
    /// class must be shareable between threads (the estimators' boxed models are `Send`, not
    /// `Sync`); every method holds `&mut self`, so it is reached through `get_mut`, never locked.
    vehicles: std::sync::Mutex<Vec<Vehicle>>,
    /// The other shares, each owned by a worker thread (behind a mutex for the same reason: a
    /// channel's receiver is not `Sync`).
    workers: std::sync::Mutex<Vec<Worker>>,
    n: usize,
}

#[pymethods]
impl VecEnv {
    /// `n` vehicles on `task` (`hover`, `step`, `spiral`) with actions `action` (`thrust`,
    /// `rates`), observing through `estimator` (`truth` or one of the line-up), the plant and
    /// sensors of `scenario` (default: `hover` for hover and step, `spiral` for spiral),
    /// `max_steps` steps an episode, stepped by `threads` threads.
    #[new]
    #[pyo3(signature = (n, task="hover", action="thrust", estimator="truth", scenario=None, max_steps=None, spread=0.2, threads=1, seed=0))]
    #[allow(clippy::too_many_arguments)] // Python keyword arguments, each with its default
    fn new(
        n: usize,
        task: &str,
        action: &str,
        estimator: &str,
        scenario: Option<&str>,
        max_steps: Option<u64>,
        spread: f64,
        threads: usize,
        seed: u64,
    ) -> PyResult<Self> {
        if n == 0 || n > 1 << 20 {
            return Err(PyValueError::new_err(format!(
                "num_envs = {n}: between 1 and {}",
                1 << 20
            )));
        }
        if threads == 0 || threads > 256 {
            return Err(PyValueError::new_err(format!(
                "threads = {threads}: between 1 and 256"
            )));
        }
        if !(spread.is_finite() && (0.0..=1.0).contains(&spread)) {
            return Err(PyValueError::new_err(format!(
                "spread = {spread}: a distance in [0, 1] m"
            )));
        }
        let task = match task {
            "hover" => Task::Hover,
            "step" => Task::Step,
            "spiral" => Task::Spiral,
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown task `{other}`: hover, step or spiral"
                )));
            }
        };
        let action = match action {
            "thrust" => Action::Thrust,
            "rates" => Action::Rates,
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown action `{other}`: thrust or rates"
                )));
            }
        };
        let estimator = match estimator {
            "truth" => None,
            name => Some(
                name.parse::<EstimatorKind>()
                    .map_err(|e| value_error(format!("{e} (or `truth`)")))?,
            ),
        };
        let name = scenario.unwrap_or(if task == Task::Spiral { "spiral" } else { "hover" });
        let scenario = Scenario::load(name).map_err(value_error)?;
        let default_seconds = match task {
            Task::Hover | Task::Step => 5.0,
            Task::Spiral => scenario.duration,
        };
        let max_steps = max_steps.unwrap_or((default_seconds / scenario.period).round() as u64);
        if max_steps == 0 {
            return Err(PyValueError::new_err("max_steps = 0: at least one step"));
        }
        let rate_gains = match (action, ControllerGains::shipped(ControllerKind::Cascade)) {
            (Action::Rates, ControllerGains::Cascade(g)) => Some(g),
            _ => None,
        };
        let common = Common {
            task,
            action,
            estimator,
            scenario,
            rate_gains,
            max_steps,
            spread,
        };
        let mut vehicles = (0..n as u64)
            .map(|i| common.start(seed.wrapping_add(i), 0))
            .collect::<Result<Vec<_>, _>>()
            .map_err(value_error)?;
        // Below 256 vehicles a thread a share is too small to pay for the hand-over (two thread
        // wake-ups a step, tens of µs on this virtual machine).
        let threads = if n >= 256 * threads { threads } else { 1 };
        let chunk = n.div_ceil(threads);
        let common = Arc::new(common);
        let mut workers = Vec::new();
        let cores = core_affinity::get_core_ids().unwrap_or_default();
        let mut start = n;
        while start > chunk {
            let from = ((start - 1) / chunk) * chunk;
            let share = vehicles.split_off(from);
            // Worker w (counted from the last share) on core w + 1; the caller keeps core 0's share.
            let core = cores.get((workers.len() + 1) % cores.len().max(1)).copied();
            workers.push(Worker::spawn(common.clone(), share, from, core).map_err(value_error)?);
            start = from;
        }
        workers.reverse();
        Ok(Self {
            common,
            vehicles: std::sync::Mutex::new(vehicles),
            workers: std::sync::Mutex::new(workers),
            n,
        })
    }

    /// Number of vehicles.
    #[getter]
    fn num_envs(&self) -> usize {
        self.n
    }

    /// Steps of an episode before it is truncated.
    #[getter]
    fn max_steps(&self) -> u64 {
        self.common.max_steps
    }

    /// The control period, s.
    #[getter]
    fn period(&self) -> f64 {
        self.common.scenario.period
    }

    /// Starts vehicle `i`'s episode 0 of `seed` (or, without a seed, its next episode) and writes
    /// its observation into `obs` (shape (N, 15), float32).
    #[pyo3(signature = (i, obs, seed=None))]
    fn reset_one(
        &mut self,
        i: usize,
        mut obs: PyReadwriteArray2<'_, f32>,
        seed: Option<u64>,
    ) -> PyResult<()> {
        let n = self.n;
        check_shape(obs.shape(), n, OBS, "obs")?;
        if i >= n {
            return Err(PyValueError::new_err(format!("vehicle {i} of {n}")));
        }
        let out = &mut obs.as_slice_mut().map_err(value_error)?[i * OBS..(i + 1) * OBS];
        let local = vehicles_mut(&mut self.vehicles);
        if let Some(v) = local.get_mut(i) {
            return v.restart(&self.common, seed, out).map_err(value_error);
        }
        let w = vehicles_mut(&mut self.workers)
            .iter()
            .find(|w| (w.start..w.start + w.len).contains(&i))
            .ok_or_else(|| PyValueError::new_err(format!("vehicle {i} of {n}")))?;
        w.send(Job::Reset { i: i - w.start, seed }).map_err(value_error)?;
        match w.receive().map_err(value_error)? {
            Reply::Reset(r) => out.copy_from_slice(&r.map_err(value_error)?),
            Reply::Step(..) => return Err(PyValueError::new_err("a worker answered out of turn")),
        }
        Ok(())
    }

    /// Steps every vehicle with its row of `actions` (shape (N, 4), each in [−1, 1]; NaN or
    /// infinity refused before anything moves) and writes the observations, rewards and flags
    /// into the arrays given (allocated once by the caller).
    fn step(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray2<'_, f64>,
        mut obs: PyReadwriteArray2<'_, f32>,
        mut rewards: PyReadwriteArray1<'_, f64>,
        mut terminated: PyReadwriteArray1<'_, bool>,
        mut truncated: PyReadwriteArray1<'_, bool>,
    ) -> PyResult<()> {
        let n = self.n;
        check_shape(actions.shape(), n, 4, "actions")?;
        check_shape(obs.shape(), n, OBS, "obs")?;
        for (what, len) in [
            ("rewards", rewards.shape()),
            ("terminated", terminated.shape()),
            ("truncated", truncated.shape()),
        ] {
            if len != [n] {
                return Err(PyValueError::new_err(format!(
                    "{what} has shape {len:?}, expected ({n},)"
                )));
            }
        }
        let a = actions.as_slice().map_err(value_error)?;
        if let Some(j) = a.iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "action of vehicle {} element {} is {}: actions are finite (nothing was stepped)",
                j / 4,
                j % 4,
                a[j]
            )));
        }
        let o = obs.as_slice_mut().map_err(value_error)?;
        let r = rewards.as_slice_mut().map_err(value_error)?;
        let te = terminated.as_slice_mut().map_err(value_error)?;
        let tr = truncated.as_slice_mut().map_err(value_error)?;
        let (common, local) = (&self.common, vehicles_mut(&mut self.vehicles));
        let workers = vehicles_mut(&mut self.workers);
        py.detach(move || -> Result<(), String> {
            for w in workers.iter_mut() {
                let mut b = w.spare.take().ok_or("a worker's buffers are lost")?;
                b.a.copy_from_slice(&a[w.start * 4..(w.start + w.len) * 4]);
                w.send(Job::Step(b))?;
            }
            let m = local.len();
            step_share(
                common,
                local,
                &a[..m * 4],
                &mut o[..m * OBS],
                &mut r[..m],
                &mut te[..m],
                &mut tr[..m],
            );
            for w in workers.iter_mut() {
                let (s, e) = (w.start, w.start + w.len);
                match w.receive()? {
                    Reply::Step(b) => {
                        o[s * OBS..e * OBS].copy_from_slice(&b.o);
                        r[s..e].copy_from_slice(&b.r);
                        te[s..e].copy_from_slice(&b.te);
                        tr[s..e].copy_from_slice(&b.tr);
                        w.spare = Some(b);
                    }
                    Reply::Reset(_) => return Err("a worker answered out of turn".into()),
                }
            }
            Ok(())
        })
        .map_err(PyValueError::new_err)?;
        Ok(())
    }
}

/// The vehicles (or workers), without locking (a `&mut` proves no one else holds them); a
/// poisoned lock (a panic while stepping, which does not happen) still holds whole vehicles.
fn vehicles_mut<T>(m: &mut std::sync::Mutex<Vec<T>>) -> &mut Vec<T> {
    m.get_mut().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Steps a share of the vehicles: `a` holds 4 actions a vehicle, `o` 15 observations.
pub fn step_share(
    common: &Common,
    vehicles: &mut [Vehicle],
    a: &[f64],
    o: &mut [f32],
    r: &mut [f64],
    te: &mut [bool],
    tr: &mut [bool],
) {
    for (j, v) in vehicles.iter_mut().enumerate() {
        let (rw, t1, t2) = v.step(common, &a[j * 4..j * 4 + 4], &mut o[j * OBS..(j + 1) * OBS]);
        r[j] = rw;
        te[j] = t1;
        tr[j] = t2;
    }
}

fn check_shape(shape: &[usize], n: usize, m: usize, what: &str) -> PyResult<()> {
    if shape != [n, m] {
        return Err(PyValueError::new_err(format!(
            "{what} has shape {shape:?}, expected ({n}, {m})"
        )));
    }
    Ok(())
}

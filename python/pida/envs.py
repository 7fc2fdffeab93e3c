"""Gymnasium environments of the quadcopter (docs/python.md).

``import pida`` registers six ids: ``pida/Hover-v0``, ``pida/Step-v0``, ``pida/Spiral-v0`` (actions:
four rotor thrusts) and ``pida/HoverRates-v0``, ``pida/StepRates-v0``, ``pida/SpiralRates-v0``
(actions: collective thrust and body rates, flown by the cascade controller's rate loop). Each id's
``vector_entry_point`` is :class:`PidaVecEnv`, N vehicles stepped in Rust across threads with the
GIL released::

    env = gymnasium.make("pida/Hover-v0")
    envs = gymnasium.make_vec("pida/Hover-v0", num_envs=1024, vectorization_mode="vector_entry_point",
                              threads=2)

Observation (15 float32): the position error to the target (north, east, down, m), the body
velocity (u, v, w, m/s), roll, pitch and the heading error (rad), the body rates (p, q, r, rad/s)
and the target's velocity (north, east, down, m/s), all of x̂ from the ``estimator`` chosen (default
``truth``: the true state). Reward per step: ``-(|e_p| + 0.1 |e_psi| + 0.01 |omega|)``, and -10 when the
episode terminates (the vehicle is more than 5 m from its target, or the plant refused the step);
an episode is truncated after ``max_steps`` steps (default 5 s for hover and step, the scenario's
60 s for the spiral, at the scenario's 1 ms period).
"""
import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core

OBS = 15
TASKS = {"Hover": "hover", "Step": "step", "Spiral": "spiral"}
ACTIONS = {"": "thrust", "Rates": "rates"}


def _spaces():
    obs = spaces.Box(-np.inf, np.inf, (OBS,), np.float32)
    act = spaces.Box(-1.0, 1.0, (4,), np.float32)
    return obs, act


def _seed_from(rng):
    return int(rng.integers(0, 2**63 - 1))


class PidaEnv(gym.Env):
    """One vehicle on a task. ``reset(seed=s)`` starts episode 0 of seed s (the same first
    observation and episode, bit for bit, for the same seed and actions); ``reset()`` without a
    seed starts the next episode of the same seed."""

    metadata = {"render_modes": []}

    def __init__(self, task="hover", action="thrust", estimator="truth", scenario=None, max_steps=None,
                 spread=0.2, render_mode=None):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: these environments do not render (plot pida.fly's samples)")
        self._core = _core.VecEnv(1, task, action, estimator, scenario, max_steps, spread, 1, 0)
        self.observation_space, self.action_space = _spaces()
        self.task, self.action, self.estimator = task, action, estimator
        self.max_steps, self.period = self._core.max_steps, self._core.period
        self._obs = np.zeros((1, OBS), np.float32)
        self._act = np.zeros((1, 4), np.float64)
        self._rew = np.zeros(1, np.float64)
        self._term = np.zeros(1, bool)
        self._trunc = np.zeros(1, bool)
        self._seeded = False

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            seed = _seed_from(self.np_random)
        self._core.reset_one(0, self._obs, None if seed is None else int(seed))
        self._seeded = True
        return self._obs[0].copy(), {}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,):
            raise ValueError(f"an action is 4 values in [-1, 1], got shape {a.shape}")
        self._act[0] = a
        self._core.step(self._act, self._obs, self._rew, self._term, self._trunc)
        return self._obs[0].copy(), float(self._rew[0]), bool(self._term[0]), bool(self._trunc[0]), {}


class PidaVecEnv(VectorEnv):
    """N vehicles on a task, stepped in Rust by ``threads`` threads with the GIL released.
    Vehicle i is the :class:`PidaEnv` seeded with seed + i, bit for bit, for any N and thread
    count. Autoreset is NEXT_STEP: the step after a vehicle's episode ended starts its next one
    (reward 0, the action ignored). With ``copy=False`` the arrays returned are the ones the next
    step overwrites (no copy per step)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs=1, task="hover", action="thrust", estimator="truth", scenario=None,
                 max_steps=None, spread=0.2, threads=1, copy=True, render_mode=None):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: these environments do not render")
        self.num_envs = int(num_envs)
        self._core = _core.VecEnv(self.num_envs, task, action, estimator, scenario, max_steps, spread,
                                  int(threads), 0)
        self.single_observation_space, self.single_action_space = _spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.max_steps, self.period, self.copy = self._core.max_steps, self._core.period, copy
        n = self.num_envs
        self._obs = np.zeros((n, OBS), np.float32)
        self._rew = np.zeros(n, np.float64)
        self._term = np.zeros(n, bool)
        self._trunc = np.zeros(n, bool)
        self._seeded = False

    def reset(self, *, seed=None, options=None):
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
            if not self._seeded:
                base = _seed_from(np.random.default_rng())
                seeds = [base + i for i in range(n)]
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"{len(seeds)} seeds for {n} environments")
        for i, s in enumerate(seeds):
            self._core.reset_one(i, self._obs, None if s is None else int(s))
        self._seeded = True
        return (self._obs.copy() if self.copy else self._obs), {}

    def step(self, actions):
        a = np.ascontiguousarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 4):
            raise ValueError(f"actions have shape {a.shape}, expected ({self.num_envs}, 4)")
        self._core.step(a, self._obs, self._rew, self._term, self._trunc)
        if self.copy:
            return self._obs.copy(), self._rew.copy(), self._term.copy(), self._trunc.copy(), {}
        return self._obs, self._rew, self._term, self._trunc, {}


def ids():
    """The registered ids."""
    return [f"pida/{t}{a}-v0" for t in TASKS for a in ACTIONS]


def register():
    """Registers every id (idempotent): ``import pida`` calls it."""
    for t, task in TASKS.items():
        for a, action in ACTIONS.items():
            env_id = f"pida/{t}{a}-v0"
            if env_id in gym.registry:
                continue
            gym.register(
                id=env_id,
                entry_point="pida.envs:PidaEnv",
                vector_entry_point="pida.envs:PidaVecEnv",
                kwargs={"task": task, "action": action},
                disable_env_checker=False,
            )

"""The Gymnasium environments: Gymnasium's own checker, determinism, the vector env against N
single envs bit for bit, bad input, and physics through both action spaces."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pida
from pida.envs import PidaEnv, PidaVecEnv


@pytest.mark.filterwarnings("ignore:.*infinity")
@pytest.mark.parametrize("env_id", pida.envs.ids())
def test_gymnasiums_checker_passes_on_every_registered_id(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)


def episode(env, seed, actions):
    obs = [env.reset(seed=seed)[0]]
    for a in actions:
        o, r, te, tr, _ = env.step(a)
        obs.append(o)
        if te or tr:
            obs.append(env.reset()[0])
    return np.array(obs)


def test_the_same_seed_gives_the_same_first_observation_and_episode_bit_for_bit():
    rng = np.random.default_rng(7)
    actions = rng.uniform(-0.2, 0.2, (400, 4)) + (2 * 0.8 * 9.81 / 4 / 4.0 - 1)
    a = episode(PidaEnv("spiral", estimator="ekf", max_steps=150), 11, actions)
    b = episode(PidaEnv("spiral", estimator="ekf", max_steps=150), 11, actions)
    assert a.tobytes() == b.tobytes()
    c = episode(PidaEnv("spiral", estimator="ekf", max_steps=150), 12, actions)
    assert a[0].tobytes() != c[0].tobytes()
    # Without a seed, the next reset starts the next episode: another start.
    e = PidaEnv()
    first = e.reset(seed=3)[0]
    assert e.reset()[0].tobytes() != first.tobytes()
    assert e.reset(seed=3)[0].tobytes() == first.tobytes()


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("action", ["thrust", "rates"])
def test_the_vector_env_is_n_single_envs_bit_for_bit(threads, action):
    # 600 vehicles: with 2 threads the second half is stepped by the worker thread.
    n, steps, seed = 600, 120, 100
    rng = np.random.default_rng(5)
    # Random actions around hover: some vehicles get lost (terminated), all are truncated at 50.
    actions = rng.uniform(-1, 1, (steps, n, 4)) * 0.5
    envs = gym.make_vec("pida/Step-v0" if action == "thrust" else "pida/StepRates-v0", num_envs=n,
                        vectorization_mode="vector_entry_point", threads=threads, max_steps=50, estimator="kf")
    assert isinstance(envs, PidaVecEnv)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, _ = envs.reset(seed=seed)
    got = [obs]
    ends = 0
    for t in range(steps):
        o, r, te, tr, _ = envs.step(actions[t])
        got.append(np.concatenate([o, r[:, None], te[:, None], tr[:, None]], axis=1).astype(np.float64))
        ends += int(te.sum() + tr.sum())
    assert ends >= n, "the episodes must end inside the test for the autoreset to be checked"
    for i in range(n):
        single = PidaEnv("step", action=action, max_steps=50, estimator="kf")
        o = single.reset(seed=seed + i)[0]
        assert o.tobytes() == got[0][i].tobytes()
        done = False
        for t in range(steps):
            if done:  # NEXT_STEP: this step starts the next episode, the action ignored
                o, r, te, tr = single.reset()[0], 0.0, False, False
            else:
                o, r, te, tr, _ = single.step(actions[t, i])
            done = te or tr
            row = np.concatenate([o.astype(np.float64), [r, te, tr]])
            assert row.tobytes() == got[t + 1][i].tobytes(), (i, t)


def test_bad_input_raises_and_leaves_the_env_usable():
    with pytest.raises(ValueError, match="unknown task `loop`"):
        PidaEnv("loop")
    with pytest.raises(ValueError, match="unknown scenario|no such|not found"):
        PidaEnv(scenario="nowhere")
    with pytest.raises(ValueError, match="unknown estimator `gps`"):
        PidaEnv(estimator="gps")
    env, twin = PidaEnv(), PidaEnv()
    env.reset(seed=4), twin.reset(seed=4)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        env.step([0.0, np.nan, 0.0, 0.0])
    venv = PidaVecEnv(3)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 4\), expected \(3, 4\)"):
        venv.step(np.zeros((2, 4)))
    # Nothing moved: the env continues exactly as its twin that never saw the bad actions.
    a = np.full(4, 0.1)
    assert env.step(a)[0].tobytes() == twin.step(a)[0].tobytes()


def hover_action(env):
    """The thrust action that holds hover: F = F_max (a + 1) / 2 = m g / 4."""
    p = pida.setup("hover")["params"]
    return np.full(4, 2 * p["mass"] * p["gravity"] / 4 / p["max_thrust"] - 1)


def test_hover_trim_holds_the_start_exactly_and_the_rate_loop_levels_the_vehicle():
    env = PidaEnv("hover", spread=0.0)
    obs = env.reset(seed=0)[0]
    assert not obs[:12].any()
    for _ in range(2000):
        obs, r, te, tr, _ = env.step(hover_action(env))
    # Level, at rest, on its target: the trim is an equilibrium (float32 of zero errors).
    assert np.abs(obs[:12]).max() < 1e-6 and not te
    # Collective for hover and a rate command that levels the attitude: the cascade's rate loop
    # brings a tilted start back to level (rates ~ -4 * angle).
    env = PidaEnv("hover", action="rates", spread=0.5)
    obs = env.reset(seed=9)[0]
    tilt0 = np.abs(obs[6:8]).max()
    p = pida.setup("hover")["params"]
    collective = 2 * p["mass"] * p["gravity"] / (4 * p["max_thrust"]) - 1
    for _ in range(1500):
        rates = np.clip(-4.0 * obs[6:9] / 4.0, -1, 1)
        obs, r, te, tr, _ = env.step(np.concatenate([[collective], rates]))
    assert tilt0 > 0.01 and np.abs(obs[6:8]).max() < 0.05 * tilt0 and not te

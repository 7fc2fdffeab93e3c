"""What the Python door costs, measured in one run: ``python -m pida.bench --out results``.

Writes ``python_bench.json`` and ``python_bench.md`` (through temporary names renamed when
complete): single-environment steps/s from a Python ``step`` loop (the environment alone and as
``gymnasium.make`` wraps it), vector-environment vehicle-steps/s at N = 1, 64, 1,024 and 4,096
with 1 and 2 threads, and the cost per step of a controller written in Python in the in-process
loop over the same loop without it. Every figure is the median of ``--rounds`` rounds, taken in
alternation so that a busy neighbour slows all of them alike; read the ratios, not the absolutes
(a shared machine).
"""
import argparse
import json
import os
import pathlib
import platform
import statistics
import time

import gymnasium as gym
import numpy as np

import pida
from pida.envs import PidaEnv, PidaVecEnv


def hover_action():
    p = pida.setup("hover")["params"]
    return np.full(4, 2 * p["mass"] * p["gravity"] / 4 / p["max_thrust"] - 1, np.float32)


def single(env, steps, action):
    env.reset(seed=0)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, te, tr, _ = env.step(action)
        if te or tr:
            env.reset()
    return steps / (time.perf_counter() - t)


def vector(n, threads, vehicle_steps, action):
    env = PidaVecEnv(n, threads=threads, copy=False)
    env.reset(seed=0)
    actions = np.tile(action.astype(np.float64), (n, 1))
    steps = max(20, vehicle_steps // n)
    t = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    return n * steps / (time.perf_counter() - t)


class Trim:
    """The cheapest controller: hover trim, what `control = "none"` does in Rust."""

    def setup(self, setup):
        p = setup["params"]
        self.f = [p["mass"] * p["gravity"] / 4] * 4

    def control(self, setpoint, estimate):
        return self.f


def flight_seconds(**kwargs):
    t = time.perf_counter()
    f = pida.fly("hover", **kwargs)
    return time.perf_counter() - t, len(f)


def measure(rounds, quick):
    action = hover_action()
    n_single = 20_000 if quick else 200_000
    vehicle_steps = 200_000 if quick else 4_000_000
    sizes = [1, 64, 1024, 4096]
    rows = {"single": [], "single_make": [], "vector": {f"{n}x{t}": [] for n in sizes for t in (1, 2)},
            "flight_rust": [], "flight_python": []}
    raw, made = PidaEnv(), gym.make("pida/Hover-v0")
    for _ in range(rounds):
        rows["single"].append(single(raw, n_single, action))
        rows["single_make"].append(single(made, n_single, action))
        for n in sizes:
            for t in (1, 2):
                rows["vector"][f"{n}x{t}"].append(vector(n, t, vehicle_steps, action))
        rust, steps = flight_seconds()
        python, _ = flight_seconds(controller=Trim())
        rows["flight_rust"].append(rust)
        rows["flight_python"].append(python)
    med = statistics.median
    out = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "pida": pida.__version__},
        "rounds": rounds,
        "single_env_steps_per_s": med(rows["single"]),
        "single_env_make_steps_per_s": med(rows["single_make"]),
        "vector_env_vehicle_steps_per_s": {k: med(v) for k, v in rows["vector"].items()},
        "flight_steps": steps,
        "flight_rust_s": med(rows["flight_rust"]),
        "flight_python_controller_s": med(rows["flight_python"]),
    }
    out["python_controller_us_per_step"] = (out["flight_python_controller_s"] - out["flight_rust_s"]) / steps * 1e6
    out["rust_loop_us_per_step"] = out["flight_rust_s"] / steps * 1e6
    v = out["vector_env_vehicle_steps_per_s"]
    out["thread_scaling_4096"] = v["4096x2"] / v["4096x1"]
    return out


def markdown(r):
    v = r["vector_env_vehicle_steps_per_s"]
    lines = [
        "# The Python door: throughput and cost",
        "",
        f"`python -m pida.bench`, medians of {r['rounds']} alternated rounds, {r['machine']['cpus']} CPUs, "
        f"Python {r['machine']['python']}.",
        "",
        "| what | figure |",
        "| --- | --- |",
        f"| single env, `PidaEnv.step` loop | {r['single_env_steps_per_s']:,.0f} steps/s |",
        f"| single env, `gymnasium.make` (its wrappers) | {r['single_env_make_steps_per_s']:,.0f} steps/s |",
        f"| `pida.fly('hover')`: the Rust loop with hover trim, the columns and metrics | {r['rust_loop_us_per_step']:.2f} µs/step |",
        f"| the same loop with the trim as a Python controller | +{r['python_controller_us_per_step']:.2f} µs/step |",
        "",
        "| vector env N | 1 thread (vehicle-steps/s) | 2 threads | 2 / 1 |",
        "| --- | --- | --- | --- |",
    ]
    for n in (1, 64, 1024, 4096):
        a, b = v[f"{n}x1"], v[f"{n}x2"]
        lines.append(f"| {n:,} | {a:,.0f} | {b:,.0f} | {b / a:.2f} |")
    return "\n".join(lines) + "\n"


def write_atomically(path, text):
    tmp = path.with_name(path.name + ".incomplete")
    tmp.write_text(text)
    tmp.replace(path)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results"))
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--quick", action="store_true", help="a tenth of the steps (a smoke run, not a measurement)")
    a = p.parse_args(argv)
    if a.rounds < 1:
        p.error("--rounds: at least 1")
    a.out.mkdir(parents=True, exist_ok=True)
    r = measure(a.rounds, a.quick)
    write_atomically(a.out / "python_bench.json", json.dumps(r, indent=2) + "\n")
    md = markdown(r)
    write_atomically(a.out / "python_bench.md", md)
    print(md, end="")


if __name__ == "__main__":
    main()

"""Components written in Python: in the in-process loop, and the same objects as zenoh peers of
`pida bridge`, byte for byte."""
import math
import os
import pathlib
import socket
import subprocess
import threading

import numpy as np
import pytest

import pida
from components import PD, Hold

ROOT = pathlib.Path(__file__).resolve().parents[2]
PIDA = os.environ.get("PIDA_BIN", str(ROOT / "target" / "release" / "pida"))


def short(tmp_path, name, seconds):
    """A built-in scenario cut to `seconds`, as a file."""
    text = (ROOT / "scenarios" / f"{name}.toml").read_text()
    lines = [f"duration = {seconds:.1f}" if l.startswith("duration") else l for l in text.splitlines()]
    path = tmp_path / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_python_controller_flies_the_spiral_in_process():
    f = pida.fly("spiral", controller=PD(), estimator="ekf")
    m = f.metrics
    # The spiral grows to about 8 m across; a controller that lost it would be metres off.
    assert len(f) == 60_001
    assert m["position_rmse"] < 0.3 and m["position_max_error"] < 1.0, m
    # What it returned as its record is in the samples, as a Rust controller's is.
    assert np.isfinite(f["u_T [N]"]).all()


def test_the_same_objects_fly_the_same_flight_over_zenoh_byte_for_byte(tmp_path):
    scenario = short(tmp_path, "spiral", 3.0)
    here = tmp_path / "in-process.csv"
    pida.fly(str(scenario), controller=PD(), estimator=Hold()).to_csv(here)
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "zenoh"
    bridge = subprocess.Popen([PIDA, "bridge", str(scenario), "--run-id", "pyobj", "--listen", ep, "--out", str(out)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    results, errors = {}, []

    def run(role, obj):
        try:
            results[role] = pida.peer.serve(obj, role, "pyobj", connect=[ep], timeout=60)
        except BaseException as e:  # reported below
            errors.append(f"{role}: {e!r}")

    peers = [threading.Thread(target=run, args=a) for a in (("controller", PD()), ("estimator", Hold()))]
    for p in peers:
        p.start()
    try:
        log = bridge.communicate(timeout=300)[0].decode()
    finally:
        bridge.kill()
    for p in peers:
        p.join(60)
    assert bridge.returncode == 0 and not errors, f"{log}\n{errors}"
    assert here.read_bytes() == (out / "spiral.csv").read_bytes()
    # Every step answered, nothing refused.
    for role in ("controller", "estimator"):
        r = results[role]
        assert r["steps"] == 3001 and r["malformed"] == r["stale"] == r["foreign_run"] == r["version"] == 0, r


class Raises:
    def control(self, r, x):
        if r["altitude"] > 0 and x[0] > -1e9 and self.k >= 5:
            raise RuntimeError("my controller broke")
        self.k += 1
        return [0.6] * 4

    k = 0


class NotFinite:
    def control(self, r, x):
        return [0.6, 0.6, float("nan"), 0.6]


class Short:
    def estimate(self, y, applied):
        return [0.0] * 11


def test_a_component_that_fails_raises_naming_the_step():
    with pytest.raises(RuntimeError, match="my controller broke") as e:
        pida.fly("hover", controller=Raises())
    assert "step 5" in str(e.value.__cause__)
    with pytest.raises(ValueError, match=r"`thrust`\[2\] = NaN is not finite"):
        pida.fly("hover", controller=NotFinite())
    with pytest.raises(ValueError, match="`estimate` must be 12 numbers"):
        pida.fly("hover", controller="cascade", estimator=Short())
    with pytest.raises(ValueError, match=r"needs a method control\(setpoint, estimate\)"):
        pida.fly("hover", controller=object())
    with pytest.raises(ValueError, match="pida.peer.serve"):
        pida.fly("hover", controller=PD(), transport="zenoh")


def test_the_setup_a_component_gets_is_the_runs():
    s = pida.setup("spiral", controller="cascade")
    assert s["period"] == 0.001 and s["steps"] == 60_000
    assert s["initial_state"][2] == -50.0 and s["params"]["mass"] > 0
    assert s["gains"]["controller"] == "cascade"


@pytest.mark.parametrize("controller,estimator", [("cascade", "ekf"), ("pida", "gf-params")])
def test_the_lineup_one_step_at_a_time_is_the_lineup_in_the_loop(tmp_path, controller, estimator):
    # pida.Controller and pida.Estimator have a Python component's methods: flown as Python objects
    # (every value through the protocol's dicts and back) they fly the flight of the names.
    scenario = str(short(tmp_path, "step-payload", 4.0))
    objects = pida.fly(scenario, controller=pida.Controller(controller, scenario, estimator=estimator),
                       estimator=pida.Estimator(estimator, scenario))
    names = pida.fly(scenario, controller=controller, estimator=estimator)
    objects.to_csv(tmp_path / "objects.csv"), names.to_csv(tmp_path / "names.csv")
    assert (tmp_path / "objects.csv").read_bytes() == (tmp_path / "names.csv").read_bytes()


def test_a_controller_snapshot_continues_bit_for_bit():
    c = pida.Controller("cascade", "spiral")
    sp = {"attitude": [0.0, 0.0, 0.0], "altitude": 50.5, "position": [0.3, -0.2], "acceleration": None, "velocity": None}
    x = pida.setup("spiral")["initial_state"]
    for _ in range(50):
        c.control(sp, x)
    saved = c.snapshot()
    a = [c.control(sp, x)[0] for _ in range(20)]
    c.restore(saved)
    assert [c.control(sp, x)[0] for _ in range(20)] == a
    with pytest.raises(ValueError, match="setpoint"):
        c.control({"altitude": 1.0}, x)
    with pytest.raises(ValueError, match="12 states"):
        c.control(sp, x[:11])


def test_stability_is_what_pida_stability_writes(tmp_path):
    import json
    subprocess.run([PIDA, "stability", "--out", str(tmp_path)], check=True, capture_output=True)
    cli = json.loads((tmp_path / "stability.json").read_text())
    mine = pida.stability()
    assert mine == cli
    assert mine["closed_loop_stable"] is True
    assert pida.stability("cascade")["spectral_radius"] < 1.0


def test_a_jacobi_run_refuses_a_peer_that_does_not_declare_the_schedule(tmp_path):
    """`pida bridge --schedule jacobi`: the Python peer runtime does not hold x̂ a period (it
    declares no `jacobi` at its join), so the coordinator refuses it naming the schedule instead of
    letting it fly another run; the bridge ends at its startup time-out without a result."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "out"
    bridge = subprocess.Popen([PIDA, "bridge", "step", "--schedule", "jacobi", "--run-id", "pyjac", "--listen", ep,
                               "--startup-timeout", "4", "--out", str(out)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        with pytest.raises(BaseException) as refused:
            pida.peer.serve(PD(), "controller", "pyjac", connect=[ep], timeout=20)
        log = bridge.communicate(timeout=120)[0].decode()
    finally:
        bridge.kill()
    assert "jacobi schedule" in str(refused.value) and "does not declare" in str(refused.value), refused.value
    assert bridge.returncode != 0, log
    assert not (out / "step.csv").exists()

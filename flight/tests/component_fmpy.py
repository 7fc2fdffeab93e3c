"""FMPy runs our component FMUs: validate_fmu finds no problem, simulate_fmu steps each.

Usage: component_fmpy.py CONTROLLER.fmu ESTIMATOR.fmu [CONTROLLER3.fmu ESTIMATOR3.fmu] (from
flight/tests/component_fmus.rs): pairs of a controller and an estimator FMU, each pair of one FMI
version (2.0, then its 3.0 twins), all built for a closed-loop scenario at a 1 ms period.
"""
import sys

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

H = 0.001
REAL = ("Real", "Float64")


def check(controller, estimator):
    versions = set()
    for path in (controller, estimator):
        problems = validate_fmu(path)
        assert not problems, f"{path}: {problems}"
        md = read_model_description(path, validate=True)
        versions.add(md.fmiVersion)
        outputs = [v for v in md.modelVariables if v.causality == "output"]
        for o in md.outputs:
            assert o.dependencies == [], f"{path}: output {o.variable.name} declares dependencies {o.dependencies}"
        assert outputs, path
    assert len(versions) == 1, versions
    version = versions.pop()

    # The controller on the hover estimate at the hover reference: the four hover thrusts it starts
    # from (its model's trim, m g / 4 each), held.
    md = read_model_description(controller)
    start = {v.name: float(v.start) for v in md.modelVariables if v.causality == "output" and v.type in REAL}
    trim = [start[f"F{i}"] for i in range(1, 5)]
    t = np.arange(0.0, 0.5 + H / 2, H)
    names = ["time", "ref.altitude", "xhat.z"]
    signal = np.array([(x, 0.0, 0.0) for x in t], dtype=[(n, np.float64) for n in names])
    r = simulate_fmu(controller, stop_time=0.5, step_size=H, output_interval=H, input=signal,
                     output=["F1", "F2", "F3", "F4", "cmd.u_T", "cmd.valid"])
    thrust = np.array([r[f"F{i}"] for i in range(1, 5)])
    assert np.all(np.isfinite(thrust)), "non-finite thrust"
    assert np.allclose(thrust[:, -1], trim, rtol=1e-6), (thrust[:, -1], trim)
    weight = sum(trim)
    assert r["cmd.valid"][-1], "no command record from a closed-loop controller"
    assert abs(r["cmd.u_T"][-1] - weight) < 1e-6 * weight, (r["cmd.u_T"][-1], weight)
    print(f"FMI {version} controller ok", thrust[:, -1])

    # The estimator on a constant, noiseless reading at 1 m, level, every group valid, stamped now,
    # the hover thrust applied: its altitude estimate goes to 1 m (-z), σ stated and finite.
    names = ["time", "meas.altitude", "meas.z", "meas.taken"] + [f"applied.F{i}" for i in range(1, 5)] + [
        "meas.attitude_valid", "meas.rates_valid", "meas.altitude_valid", "meas.position_valid"]
    rows = [(x, 1.0, -1.0, x, *trim, True, True, True, True) for x in t]
    types = [(n, np.float64) for n in names[:8]] + [(n, np.bool_) for n in names[8:]]
    signal = np.array(rows, dtype=types)
    r = simulate_fmu(estimator, stop_time=0.5, step_size=H, output_interval=H, input=signal,
                     output=["xhat.z", "sigma.z", "sigma_valid"])
    z = r["xhat.z"]
    assert np.all(np.isfinite(z)), "non-finite estimate"
    assert abs(z[-1] + 1.0) < 0.05, z[-1]
    assert r["sigma_valid"][-1] and 0.0 < r["sigma.z"][-1] < 0.1, (r["sigma_valid"][-1], r["sigma.z"][-1])
    print(f"FMI {version} estimator ok", z[-1], r["sigma.z"][-1])


args = sys.argv[1:]
assert args and len(args) % 2 == 0, "pairs of CONTROLLER.fmu ESTIMATOR.fmu"
for i in range(0, len(args), 2):
    check(args[i], args[i + 1])

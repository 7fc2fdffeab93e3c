"""quadcopter-fmi3.fmu in FMPy (tests/fmi3.rs runs this): FMPy's validation of the FMI 3 model
description finds no problem, and FMPy's simulation of the FMI 3 FMU with a 60 s input signal
equals its simulation of the FMI 2 FMU (quadcopter.fmu) with the same signal, bit for bit, on every
output. Prints one line per check; exits non-zero on any failure.
"""
import sys

import numpy as np
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

fmu2, fmu3 = sys.argv[1], sys.argv[2]
problems = validate_fmu(fmu3)
assert not problems, problems
md = read_model_description(fmu3)
assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is None
assert md.guid == read_model_description(fmu2).guid
print("validate fmi3: ok")

# Piecewise-constant thrusts on the 10 ms grid for 60 s: trim, roll/pitch/yaw differentials, a climb.
trim = 0.8 * 9.81 / 4
t = np.arange(0, 60.0 + 1e-9, 0.01)
rows = []
for ti in t:
    phase = ti % 6.0
    d = 0.02 * trim
    delta = [0, 0, 0, 0]
    if 1.0 <= phase < 1.5:
        delta = [0, -d, 0, d]
    elif 2.5 <= phase < 3.0:
        delta = [-d, 0, d, 0]
    elif 4.0 <= phase < 4.5:
        delta = [d, -d, d, -d]
    elif phase >= 5.0:
        delta = [0.05 * trim] * 4
    rows.append((ti, *[trim + x for x in delta]))
signal = np.array(rows, dtype=[("time", np.float64), ("F1", np.float64), ("F2", np.float64),
                               ("F3", np.float64), ("F4", np.float64)])
outputs = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r", "altitude",
           "meas.phi", "meas.q", "meas.altitude", "meas.x", "applied.F1", "roll_disturbance"]
common = dict(stop_time=60.0, step_size=0.001, output_interval=0.001, input=signal, output=outputs,
              start_values={"param.seed": 11})
a = simulate_fmu(fmu2, fmi_type="CoSimulation", **common)
b = simulate_fmu(fmu3, fmi_type="CoSimulation", **common)
assert len(a) == len(b) == 60001, (len(a), len(b))
for o in ["time"] + outputs:
    same = a[o].view(np.uint64) == b[o].view(np.uint64)
    assert same.all(), f"{o} differs first at row {int(np.argmin(same))}: {a[o][~same][0]} vs {b[o][~same][0]}"
assert np.max(np.abs(a["roll_disturbance"])) > 0.1 and np.ptp(a["altitude"]) > 0.1
print(f"simulate fmi3 = fmi2: ok, {len(a)} rows, {len(outputs)} outputs, bit for bit")

"""quadcopter.fmu's Model Exchange interface in FMPy (tests/model_exchange.rs runs this):

1. FMPy's model-description validation finds no problem (both interfaces, the ModelStructure);
2. FMPy's own ME simulation (CVode, rtol 1e-12) matches the Co-Simulation run (RK4, 1 ms) within
   1e-6 of each signal's scale, noise-free, with the roll disturbance acting (time events);
3. through FMPy's low-level ME API, fmi2GetDirectionalDerivative equals central differences of
   fmi2GetDerivatives within 1e-6, at hover and at a tilted spinning state.

Prints one line per check; exits non-zero on any failure.
"""
import ctypes
import shutil
import sys
import tempfile

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Model
from fmpy.validation import validate_fmu

fmu = sys.argv[1]
STATES = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"]
INPUTS = ["F1", "F2", "F3", "F4"]

problems = validate_fmu(fmu)
assert not problems, problems
md = read_model_description(fmu)
assert md.modelExchange is not None and md.coSimulation is not None
assert md.modelExchange.providesDirectionalDerivative
assert [d.variable.name for d in md.derivatives] == [f"der({s})" for s in STATES]
print("validate: ok")

quiet = {"param.noise_attitude": 0.0, "param.noise_rates": 0.0, "param.noise_altitude": 0.0,
         "param.noise_position": 0.0, "F1": 1.99, "F2": 1.97, "F3": 1.96, "F4": 1.965}
outputs = STATES + ["altitude", "meas.phi", "meas.q", "meas.altitude", "meas.x", "roll_disturbance", "applied.F1"]
stop = 3.0
cs = simulate_fmu(fmu, fmi_type="CoSimulation", stop_time=stop, step_size=0.001, output_interval=0.001,
                  start_values=quiet, output=outputs)
me = simulate_fmu(fmu, fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-12, stop_time=stop,
                  step_size=0.001, output_interval=0.001, start_values=quiet, output=outputs)
# Compare at the times between the disturbance's holds (every 10 ms from 1 s), where the CS output is
# the step's end and the ME one the same instant; at a hold the two report the two sides of the jump.
worst = 0.0
n = 0
for k in range(1, int(round(stop / 0.001))):
    if k % 10 == 0:
        continue
    t = k * 0.001
    i = np.flatnonzero(np.abs(cs["time"] - t) < 1e-9)[-1]
    j = np.flatnonzero(np.abs(me["time"] - t) < 1e-9)[-1]
    for o in outputs:
        scale = max(1.0, float(np.max(np.abs(cs[o]))))
        err = abs(float(me[o][j]) - float(cs[o][i])) / scale
        worst = max(worst, err)
        assert err <= 1e-6, f"{o} at t = {t}: ME {me[o][j]} vs CS {cs[o][i]}"
    n += 1
assert max(abs(cs["roll_disturbance"])) > 0.1, "the disturbance never acted"
print(f"simulate: ok, {n} instants, worst relative difference {worst:.2e}")

unzipdir = extract(fmu)
vr = {v.name: v.valueReference for v in md.modelVariables}
der = [vr[f"der({s})"] for s in STATES]


def instance(x, f):
    m = FMU2Model(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.modelExchange.modelIdentifier,
                  instanceName="dd")
    m.instantiate()
    m.setupExperiment(startTime=0.0)
    m.enterInitializationMode()
    initial = [x[0], x[1], -x[2], x[6], x[7], x[8], x[3], x[4], x[5], x[9], x[10], x[11]]
    names = ["north", "east", "altitude", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]
    m.setReal([vr[f"initial.{n}"] for n in names], initial)
    m.setReal([vr[i] for i in INPUTS], f)
    m.exitInitializationMode()
    m.newDiscreteStates()
    m.enterContinuousTimeMode()
    return m


def derivatives(m, x, f):
    m.setContinuousStates((ctypes.c_double * 12)(*x), 12)
    m.setReal([vr[i] for i in INPUTS], list(f))
    dx = (ctypes.c_double * 12)()
    m.getDerivatives(dx, 12)
    return np.array(dx)


trim = 0.8 * 9.81 / 4
points = {
    "hover": ([0, 0, -50, 0, 0, 0, 0, 0, 0, 0, 0, 0], [trim] * 4),
    "tilted spinning": ([3.0, -2.0, -40.0, 1.5, -0.8, 0.4, 0.35, -0.25, 0.7, 0.9, -0.6, 1.4],
                        [trim * 1.1, trim * 0.9, trim * 1.05, trim * 0.97]),
}
for name, (x, f) in points.items():
    m = instance(x, f)
    for j, known in enumerate(STATES + INPUTS):
        got = np.array(m.getDirectionalDerivative(der, [vr[known]], [1.0]))
        base_x, base_f = np.array(x, float), np.array(f, float)
        if j < 12:
            d = 1e-5 * max(1.0, abs(base_x[j]))
            xp, xm = base_x.copy(), base_x.copy()
            xp[j] += d
            xm[j] -= d
            want = (derivatives(m, xp, base_f) - derivatives(m, xm, base_f)) / (2 * d)
        else:
            d = 1e-5 * max(1.0, abs(base_f[j - 12]))
            fp, fm = base_f.copy(), base_f.copy()
            fp[j - 12] += d
            fm[j - 12] -= d
            want = (derivatives(m, base_x, fp) - derivatives(m, base_x, fm)) / (2 * d)
        derivatives(m, base_x, base_f)
        scale = max(1.0, float(np.max(np.abs(want))))
        assert np.all(np.abs(got - want) <= 1e-6 * scale), f"{name}, d/d{known}: {got} vs {want}"
    m.terminate()
    m.freeInstance()
    print(f"directional derivatives at {name}: ok, 16 columns")
shutil.rmtree(unzipdir, ignore_errors=True)

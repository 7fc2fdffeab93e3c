"""Runs quadcopter.fmu in two real FMI 2.0 hosts, fmpy and libcosim (libcosimpy), and writes what they
saw to a JSON file for the Rust test (fmu/host/tests/python_hosts.rs) to compare with the native plant.

usage: check_fmu.py FMU OUT.json STOP_TIME F1 F2 F3 F4

The thrust varies every step around F1..F4 (a different sinusoid per rotor, so the vehicle rolls,
pitches and yaws); the inputs applied at each step are written to the JSON too, for the native run.
Both hosts are read at every step.
"""
import json
import math
import sys

import numpy as np
import fmpy
from fmpy.validation import validate_fmu
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimManipulator import CosimManipulator
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

OUTPUTS = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r", "altitude",
           "meas.phi", "meas.theta", "meas.psi", "meas.altitude", "meas.x"]


def inputs_at(k, base):
    """Thrust for step k: around `base`, a sinusoid of its own per rotor."""
    t = k * 1e-3
    return [base[0] + 0.02 * math.sin(1.3 * t), base[1] + 0.03 * math.cos(0.7 * t),
            base[2] - 0.01 * math.sin(t), base[3] + 0.015 * math.sin(2.1 * t)]


def main():
    path, out, stop = sys.argv[1], sys.argv[2], float(sys.argv[3])
    base = [float(v) for v in sys.argv[4:8]]
    steps = int(round(stop / 1e-3))
    inputs = [inputs_at(k, base) for k in range(steps + 1)]
    result = {"inputs": inputs}

    problems = validate_fmu(path)
    result["fmpy_validate"] = [str(p) for p in problems]

    # fmpy with input signals: one row per step time t_k = k h, where fmpy's clock (k steps of h from
    # 0) reads exactly, so its interpolation returns u_k. (Two rows at one time would make a step
    # event, which fmpy answers by splitting the macro step.)
    rows = [(k * 1e-3, *inputs[k]) for k in range(steps + 1)]
    signals = np.array(rows, dtype=[("time", np.float64), ("F1", np.float64), ("F2", np.float64),
                                    ("F3", np.float64), ("F4", np.float64)])
    res = fmpy.simulate_fmu(path, start_time=0.0, stop_time=stop, step_size=1e-3, output_interval=1e-3,
                            input=signals, output=OUTPUTS, fmi_type="CoSimulation")
    result["fmpy"] = {name: [float(v) for v in res[name]] for name in ["time"] + OUTPUTS}

    # libcosim: fixed-step master at 1 ms (times in nanoseconds).
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(step_size=1_000_000)
    slave = CosimLocalSlave(fmu_path=path, instance_name="quadcopter")
    index = execution.add_local_slave(local_slave=slave)
    f_vrs = [vr[n] for n in ["F1", "F2", "F3", "F4"]]
    for ref, value in zip(f_vrs, inputs[0]):
        execution.real_initial_value(slave_index=index, variable_reference=ref, value=value)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator=manipulator)
    out_vrs = [vr[n] for n in OUTPUTS]
    series = {n: [] for n in OUTPUTS}
    ok = True
    # One macro step at a time, the step's input set before it, every output read after it.
    for k in range(steps):
        ok = manipulator.slave_real_values(slave_index=index, variable_references=f_vrs,
                                           values=inputs[k]) and ok
        ok = execution.step() and ok
        values = observer.last_real_values(slave_index=index, variable_references=out_vrs)
        for n, v in zip(OUTPUTS, values):
            series[n].append(float(v))
    result["libcosim"] = {"ok": bool(ok), "series": series}

    with open(out, "w") as f:
        json.dump(result, f)


if __name__ == "__main__":
    main()

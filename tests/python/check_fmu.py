"""Runs quadcopter.fmu in two real FMI 2.0 hosts, fmpy and libcosim (libcosimpy), and writes what they
saw to a JSON file for the Rust test (fmu/tests/python_hosts.rs) to compare with the native plant.

usage: check_fmu.py FMU OUT.json STOP_TIME F1 F2 F3 F4
"""
import json
import sys

import numpy as np
import fmpy
from fmpy.validation import validate_fmu
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

OUTPUTS = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r", "altitude",
           "meas.phi", "meas.theta", "meas.psi", "meas.altitude", "meas.x"]


def main():
    path, out, stop = sys.argv[1], sys.argv[2], float(sys.argv[3])
    thrust = [float(v) for v in sys.argv[4:8]]
    result = {}

    problems = validate_fmu(path)
    result["fmpy_validate"] = [str(p) for p in problems]

    # fmpy with input signals (constant, so fmpy's interpolation is exact).
    signals = np.array([(0.0, *thrust), (stop, *thrust)],
                       dtype=[("time", np.float64), ("F1", np.float64), ("F2", np.float64),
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
    for name, value in zip(["F1", "F2", "F3", "F4"], thrust):
        execution.real_initial_value(slave_index=index, variable_reference=vr[name], value=value)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    ok = execution.simulate_until(target_time=int(round(stop * 1e9)))
    values = observer.last_real_values(slave_index=index, variable_references=[vr[n] for n in OUTPUTS])
    result["libcosim"] = {"ok": bool(ok), "final": {n: float(v) for n, v in zip(OUTPUTS, values)}}

    with open(out, "w") as f:
        json.dump(result, f)


if __name__ == "__main__":
    main()

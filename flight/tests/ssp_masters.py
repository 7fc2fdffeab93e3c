"""Runs `pida ssp`'s system in two real masters and writes what they saw to a JSON file for
flight/tests/ssp.rs: libcosim (libcosimpy) from the SSP folder and from OspSystemStructure.xml, the
plant's true state after every step; FMPy's simulate_ssp from the zipped package, its connectors.

usage: ssp_masters.py SSP_DIR ARCHIVE.ssp STEPS OUT.json
"""
import json
import sys

import numpy as np
from fmpy import read_model_description
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

ssp_dir, archive, steps, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
STATE = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"]
result = {}

md = read_model_description(f"{ssp_dir}/resources/plant.fmu")
vr = {v.name: v.valueReference for v in md.modelVariables}
state_vrs = [vr[n] for n in STATE]


def run_libcosim(execution):
    """Steps `execution` and records the plant's state after each step (at t_1 … t_N)."""
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    plant = execution.slave_index_from_instance_name("plant")
    ok = True
    states = []
    for _ in range(steps):
        ok = execution.step() and ok
        states.append([float(v) for v in observer.last_real_values(slave_index=plant, variable_references=state_vrs)])
    return {"ok": bool(ok), "states": states}


# The SSD against the SSP 1.0 schema (FMPy's reader, validating).
from fmpy.ssp.ssd import read_ssd  # noqa: E402

read_ssd(archive, validate=True)

log_output_level(CosimLogLevel.ERROR)
result["ssp"] = run_libcosim(CosimExecution.from_ssp_file(ssp_path=ssp_dir))
result["osp"] = run_libcosim(CosimExecution.from_osp_config_file(osp_path=f"{ssp_dir}/OspSystemStructure.xml"))

# FMPy's SSP runner: SSP 1.0, FMI 2 CS, Jacobi; it applies no parameter binding and starts every
# connector at 0.0, so its plant flies the FMU's defaults. Only connectors are recorded.
from fmpy.ssp.simulation import simulate_ssp  # noqa: E402

h = 0.001
r = simulate_ssp(archive, stop_time=steps * h, step_size=h)
names = r.dtype.names
pick = lambda suffix: r[[n for n in names if n.endswith(suffix)][0]]
x, y = pick("estimator.meas.x"), pick("estimator.meas.y")
rn, re = pick("controller.ref.north"), pick("controller.ref.east")
result["fmpy"] = {
    "rows": int(len(r)),
    "meas_x": [float(v) for v in x[::100]],
    "meas_y": [float(v) for v in y[::100]],
    "ref_north": [float(v) for v in rn[::100]],
    "ref_east": [float(v) for v in re[::100]],
    "finite": bool(np.all(np.isfinite(x)) and np.all(np.isfinite(y))),
}
with open(out, "w") as f:
    json.dump(result, f)
print("masters ran", steps, "steps")

"""Our FMU in FMPy with wind from two sources: the built-in steady wind (parameters
param.wind_north|east|down) and, in a second run, the same wind from outside, read from a CSV file
into the wind.north|east|down inputs (the way a master connects a wind or turbulence source). Writes
both runs' outputs to a JSON file for the Rust test (python_hosts.rs) to compare bit for bit and with
the native plant.

usage: wind_fmpy.py FMU WORKDIR STOP_TIME NORTH EAST DOWN [AIRFRAME_FMU]

With AIRFRAME_FMU (an FMU packaged for an airframe) it is validated by FMPy too and its
parameters' start values are written out.
"""
import csv
import json
import os
import sys

import numpy as np
import fmpy
from fmpy.validation import validate_fmu

OUTPUTS = ["x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r",
           "rotor.omega1", "battery.soc", "battery.voltage"]

# A windy airframe: frame and rotor drag, motor lag, a 3-cell battery (the Rust test flies the same).
AIRFRAME = {
    "param.drag_x": 0.01, "param.drag_y": 0.01, "param.drag_z": 0.02,
    "param.rotor_drag": 1.2e-4, "param.rotor_inflow": 2.3e-4,
    "param.motor_time_constant": 0.02, "param.battery_cells": 3,
    "param.disturbance_std": 0.0,
}


def main():
    path, work, stop = sys.argv[1], sys.argv[2], float(sys.argv[3])
    wind = [float(v) for v in sys.argv[4:7]]
    steps = int(round(stop / 1e-3))

    built_in = dict(AIRFRAME)
    built_in.update({"param.wind_north": wind[0], "param.wind_east": wind[1], "param.wind_down": wind[2]})
    a = fmpy.simulate_fmu(path, start_time=0.0, stop_time=stop, step_size=1e-3, output_interval=1e-3,
                          start_values=built_in, output=OUTPUTS, fmi_type="CoSimulation")

    # The second source: a CSV file of the wind, one row per step time, read back as FMPy's input.
    table = os.path.join(work, "wind.csv")
    with open(table, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", "wind.north", "wind.east", "wind.down"])
        for k in range(steps + 1):
            w.writerow([repr(k * 1e-3), repr(wind[0]), repr(wind[1]), repr(wind[2])])
    signals = fmpy.util.read_csv(table)
    b = fmpy.simulate_fmu(path, start_time=0.0, stop_time=stop, step_size=1e-3, output_interval=1e-3,
                          start_values=dict(AIRFRAME), input=signals, output=OUTPUTS,
                          fmi_type="CoSimulation")
    result = {
        "built_in": {n: [float(v) for v in a[n]] for n in ["time"] + OUTPUTS},
        "input": {n: [float(v) for v in b[n]] for n in ["time"] + OUTPUTS},
    }
    if len(sys.argv) > 7:
        other = sys.argv[7]
        md = fmpy.read_model_description(other)
        result["airframe"] = {
            "validate": [str(p) for p in validate_fmu(other)],
            "starts": {v.name: v.start for v in md.modelVariables if v.start is not None},
        }
    with open(os.path.join(work, "wind.json"), "w") as f:
        json.dump(result, f)


if __name__ == "__main__":
    main()

"""Test helper: checks `pida fmu --cross-check DIR` the way the fmi-cross-check project does, with FMPy
as the importing tool: the vendor repository's rules (`validate_repo`: the layout, file sizes, the
model description, `_ref.opt`, the CSVs and their variable names), then FMPy simulates the FMU with
`_in.csv` and `_ref.opt` and its result must cover the experiment and equal `_ref.csv` at every
sample to 1e-9 relative (the same FMU, the same steps): stricter than the project's band check
(`fmpy.cross_check.validate_result`, which needs SciPy, not installed for this alone).

    python cross_check.py DIR
Prints `cross-check: ok, N FMUs, M rows` or fails with the problems.
"""
import glob
import os
import sys

import numpy as np
from fmpy import simulate_fmu
from fmpy.cross_check.validate_vendor_repo import validate_repo
from fmpy.util import read_csv, read_ref_opt_file

vendor = sys.argv[1]
fmu_count, _, problems = validate_repo(vendor)
assert fmu_count >= 1, "no FMU in the layout"
assert not problems, problems
for fmu in glob.glob(os.path.join(vendor, "fmus", "*", "*", "*", "*", "*", "*", "*.fmu")):
    base = fmu[: -len(".fmu")]
    opts = read_ref_opt_file(base + "_ref.opt")
    ref = read_csv(base + "_ref.csv")
    res = simulate_fmu(fmu, start_time=opts["StartTime"], stop_time=opts["StopTime"],
                       step_size=opts["StepSize"], output_interval=opts["StepSize"],
                       input=read_csv(base + "_in.csv"), output=list(ref.dtype.names[1:]))
    t, t_ref = res[res.dtype.names[0]], ref[ref.dtype.names[0]]
    assert t[0] <= opts["StartTime"] and t[-1] >= opts["StopTime"], (t[0], t[-1])
    assert len(res) == len(ref) and np.abs(t - t_ref).max() < 1e-9, (len(res), len(ref))
    for name in ref.dtype.names[1:]:
        err = np.abs(res[name] - ref[name]) / (1.0 + np.abs(ref[name]))
        assert err.max() <= 1e-9, (name, err.max(), int(err.argmax()))
    moved = max(np.ptp(ref[n]) for n in ("phi", "theta", "psi"))
    assert moved > 1e-3, "the input signal does not move the vehicle"
print(f"cross-check: ok, {fmu_count} FMUs, {len(ref)} rows")

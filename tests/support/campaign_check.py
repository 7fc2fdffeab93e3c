"""An independent reading of a merged campaign (tests/campaign.rs): pyarrow's view of
results.parquet must be results.csv value for value, and every median and percentile of
summary.md must be numpy's of the CSV's completed runs (to the summary's four significant digits).

Usage: campaign_check.py MERGED_DIR; prints "checked N rows, M cells" or fails with the difference.
"""

import csv
import math
import re
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

d = Path(sys.argv[1])
table = pq.read_table(d / "results.parquet")
with open(d / "results.csv", newline="") as f:
    rows = list(csv.DictReader(f))
assert table.num_rows == len(rows), (table.num_rows, len(rows))
assert table.column_names == list(rows[0].keys()), (table.column_names, list(rows[0].keys()))
for name in table.column_names:
    col = table.column(name).to_pylist()
    for i, (p, c) in enumerate(zip(col, (r[name] for r in rows))):
        if p is None:
            assert c == "", (name, i, p, c)
        elif isinstance(p, float):
            assert float(c) == p, (name, i, p, c)
        else:
            assert str(p) == c, (name, i, p, c)

# summary.md: "## scenario" sections whose first table is controller | estimator | runs | lost | metrics.
groups = defaultdict(list)
for r in rows:
    groups[(r["scenario"], r["controller"], r["estimator"])].append(r)
md = (d / "summary.md").read_text()
cells = 0
scenario = None
header = None
for line in md.splitlines():
    if line.startswith("## "):
        scenario, header = line[3:].strip(), None
        continue
    if not line.startswith("|") or scenario is None:
        if not line.strip():
            continue
        header = None if line.startswith("By ") else header
        continue
    parts = [p.strip() for p in line.strip("|").split("|")]
    if parts[0] == "controller" and parts[1] == "estimator":
        header = [re.sub(r" \(.*\)$", "", h) for h in parts]
        continue
    if header is None or parts[0].startswith("---"):
        continue
    runs = groups[(scenario, parts[0], parts[1])]
    assert int(parts[2]) == len(runs), (scenario, parts, len(runs))
    lost = sum(1 for r in runs if r["outcome"] != "completed")
    assert int(parts[3]) == lost, (scenario, parts, lost)
    for metric, cell in zip(header[4:], parts[4:]):
        values = np.array(
            [float(r[metric]) for r in runs if r["outcome"] == "completed" and r[metric] != ""]
        )
        if cell == "–":
            assert len(values) == 0, (scenario, parts[:2], metric)
            continue
        got = [float(x) for x in re.findall(r"-?[0-9.]+(?:e-?[0-9]+)?", cell)]
        want = np.percentile(values, [50, 10, 90])
        for g, w in zip(got, want):
            tol = 5e-4 * abs(w) if w != 0 else 1e-12
            assert math.isclose(g, w, abs_tol=max(tol, 1e-9)) or abs(g - w) <= tol, (
                scenario, parts[:2], metric, cell, list(want))
        cells += 1
assert cells > 0, "no summary cell read"
print(f"checked {len(rows)} rows, {cells} cells")

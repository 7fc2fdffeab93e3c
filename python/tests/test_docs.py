"""Every Python example of docs/python.md runs as written (each in a fresh folder, `pida` on PATH)."""
import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
PIDA = os.environ.get("PIDA_BIN", str(ROOT / "target" / "release" / "pida"))
DOC = (ROOT / "docs" / "python.md").read_text()
EXAMPLES = re.findall(r"```python\n(.*?)```", DOC, flags=re.S)


def test_the_doc_has_its_examples():
    # fly and plot, errors, a controller, an estimator, over zenoh, the plant, RL single and vector
    assert len(EXAMPLES) == 8


@pytest.mark.parametrize("i", range(len(EXAMPLES)))
def test_the_example_runs(tmp_path, i):
    env = dict(os.environ, PATH=f"{pathlib.Path(PIDA).parent}{os.pathsep}{os.environ['PATH']}")
    r = subprocess.run([sys.executable, "-c", EXAMPLES[i]], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, f"example {i}:\n{EXAMPLES[i]}\nstdout:\n{r.stdout}\nstderr:\n{r.stderr}"

#!/usr/bin/env bash
# Builds the Python package `pida` (python/: PyO3 + maturin, abi3) from this tree and installs it
# into the project's venv (.venv, made by scripts/setup.sh). What a user runs instead:
#   pip install ./python        (needs the Rust toolchain; maturin comes from PyPI)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh >/dev/null
if ! .venv/bin/python -c "import maturin" >/dev/null 2>&1 || ! .venv/bin/python -m pytest --version >/dev/null 2>&1; then
    echo "python: installing maturin and pytest into .venv"
    .venv/bin/pip install -q --disable-pip-version-check "maturin>=1.9,<2" pytest
fi
# maturin is found on PATH by pip's build hook; the venv's own, without build isolation, so the
# wheel builds from the same cargo target (no second compile of the workspace).
PATH="$PWD/.venv/bin:$PATH" .venv/bin/pip install -q --disable-pip-version-check --no-build-isolation --force-reinstall --no-deps ./python
echo "python: $(.venv/bin/python -c 'import pida; print("pida", pida.__version__, "from", pida.__file__)')"

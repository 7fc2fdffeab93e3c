#!/usr/bin/env bash
# Installs what the project's commands need on a machine that has only the Rust toolchain and python3.
# Both README commands call it; it is idempotent and quick when everything is present.
set -euo pipefail
cd "$(dirname "$0")/.."

command -v cargo >/dev/null || { echo "setup: cargo not found; install the Rust toolchain (rustup)" >&2; exit 1; }
command -v python3 >/dev/null || { echo "setup: python3 not found" >&2; exit 1; }
rustup component list --installed 2>/dev/null | grep -q '^clippy' || rustup component add clippy rustfmt 2>/dev/null || true

# libclang for bindgen (fmi-sys, used by the FMU's ABI test).
if ! ls /usr/lib/llvm-*/lib/libclang.so* /usr/lib/x86_64-linux-gnu/libclang-*.so.* >/dev/null 2>&1 \
    || ! ls /usr/lib/llvm-*/lib/libclang.so >/dev/null 2>&1; then
    echo "setup: installing libclang-dev (apt)"
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libclang-dev >/dev/null
fi

# iproute2 for the network-namespace test (three simulated hosts), where we are root and can install.
if ! command -v ip >/dev/null && [ "$(id -u)" -eq 0 ]; then
    echo "setup: installing iproute2 (apt)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq iproute2 >/dev/null
fi

# The Python FMI hosts the tests use (fmpy, libcosimpy) and the FMU builder a controller of theirs is
# written with (pythonfmu), in a venv of the project's own.
PY_REQS="FMPy==0.3.32 libcosimpy==0.0.6 eclipse-zenoh==1.10.2 numpy mcap==1.6.0 zstandard==0.26.0 websockets==15.0.1 gymnasium==1.2.2 matplotlib==3.10.8 pyarrow==22.0.0 pythonfmu==0.7.0"
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import fmpy, libcosimpy, zenoh, mcap, zstandard, websockets, gymnasium, matplotlib, pyarrow, pythonfmu" >/dev/null 2>&1; then
    echo "setup: creating .venv with $PY_REQS"
    python3 -m venv .venv
    .venv/bin/pip install -q --disable-pip-version-check $PY_REQS
fi
echo "setup: $(cargo --version), $(python3 --version), fmpy $(.venv/bin/python -c 'import fmpy; print(fmpy.__version__)')"

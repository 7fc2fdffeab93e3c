#!/usr/bin/env bash
# Installs what the project's commands need on a machine that has only the Rust toolchain and python3.
# Both README commands call it; it is idempotent and quick when everything is present.
# Later additions go here (apt packages such as libclang for bindgen, the Python venv for FMI hosts).
set -euo pipefail
cd "$(dirname "$0")/.."

command -v cargo >/dev/null || { echo "setup: cargo not found; install the Rust toolchain (rustup)" >&2; exit 1; }
command -v python3 >/dev/null || { echo "setup: python3 not found" >&2; exit 1; }
rustup component list --installed 2>/dev/null | grep -q '^clippy' || rustup component add clippy rustfmt 2>/dev/null || true
echo "setup: $(cargo --version), $(python3 --version)"

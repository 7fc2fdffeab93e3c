#!/usr/bin/env bash
# Builds quadcopter.fmu (FMI 2.0 Co-Simulation and Model Exchange, linux64) and beside it
# quadcopter-fmi3.fmu (FMI 3.0 Co-Simulation).  Usage: bash scripts/fmu.sh [OUT.fmu]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p fmu -p component-fmu -p pida
out="${1:-target/fmu/quadcopter.fmu}"
target/release/pida fmu --lib target/release/libfmu.so --out "$out"
target/release/pida fmu --fmi 3 --lib target/release/libfmu.so --out "$(dirname "$out")/quadcopter-fmi3.fmu"

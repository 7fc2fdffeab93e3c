#!/usr/bin/env bash
# Builds quadcopter.fmu (FMI 2.0 Co-Simulation, linux64).  Usage: bash scripts/fmu.sh [OUT.fmu]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -p fmu -p cli
target/release/pida fmu --lib target/release/libfmu.so --out "${1:-target/fmu/quadcopter.fmu}"

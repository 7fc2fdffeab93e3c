#!/usr/bin/env bash
# The main job: the paper's experiments, every component a zenoh peer in one process (the plant being
# quadcopter.fmu hosted by the coordinator), results in one folder.
# Usage: bash scripts/paper.sh [RESULTS_DIR]   (default: results)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo build --release -p fmu -p component-fmu -p pida
target/release/pida fmu --lib target/release/libfmu.so --out target/fmu/quadcopter.fmu
target/release/pida paper --out "${1:-results}"

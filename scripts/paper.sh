#!/usr/bin/env bash
# The main job: the paper's experiments, every component in one process, results in one folder.
# Usage: bash scripts/paper.sh [RESULTS_DIR]   (default: results)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo run --release -p cli --bin pida -- paper --out "${1:-results}"

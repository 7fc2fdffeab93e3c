#!/usr/bin/env bash
# All tests: formatting, lints, and every test of the workspace. CI runs exactly this.
# Tests run in the release profile so they share one build with the main command (zenoh is slow to build).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --release -- -D warnings
cargo test --workspace --release

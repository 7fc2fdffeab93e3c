#!/usr/bin/env bash
# All tests: formatting, lints, and every test of the workspace. CI runs exactly this.
# Tests run in the release profile so they share one build with the main command (zenoh is slow to build).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo fmt --all -- --check
cargo clippy --workspace --all-targets --release -- -D warnings
# Skipped tests (only for a named missing privilege) leave their reason here; counted at the end.
rm -rf target/tmp/skips
# The main job's build first: the component FMU's library (component-fmu) is a cdylib that no test
# links, so `cargo test` alone never builds it, and the tests package FMUs from it (a fresh clone's
# target/ has none). The same command as the main job's, so the two still share one build.
cargo build --release -p fmu -p component-fmu -p pida
cargo test --workspace --release
# The FMU's panic guard, on a library built with test-only fault injection, in its own target directory
# so that the libfmu.so the FMU is packaged from is never the instrumented one.
cargo test -p fmu-host --release --features fault-injection --target-dir target/fault-injection --test panic
# The Python package (python/): built from this tree into the venv (the extension shares the release
# build above), then its pytest suite against the `pida` binary and physics.
bash scripts/python.sh
PIDA_BIN="$PWD/target/release/pida" .venv/bin/python -m pytest -q python/tests
# The skips, by reason, so a run that skipped never looks like one that ran everything.
skips=$(cat target/tmp/skips/* 2>/dev/null | sort | uniq -c || true)
echo "skipped tests: $(ls target/tmp/skips 2>/dev/null | wc -l)${skips:+ (by reason:)}"
[ -n "$skips" ] && echo "$skips"
exit 0

#!/usr/bin/env bash
# Long fuzzing runs of tests/fuzz.rs on the stable toolchain: PROPTEST_CASES cases per target
# (default 1 000 000), in release mode. Failures are shrunk and recorded in
# tests/fuzz.proptest-regressions, which every later `cargo test` replays.
#   tools/fuzz.sh [CASES]
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/deskrange/target}"
export PROPTEST_CASES="${1:-1000000}"
time cargo test --release --no-default-features --features cli --test fuzz -- --test-threads 2

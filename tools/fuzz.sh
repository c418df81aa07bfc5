#!/usr/bin/env bash
# Long fuzzing runs of tests/fuzz.rs on the stable toolchain: PROPTEST_CASES cases per target
# (default 1 000 000; ~100 000 per target per 50 s on two cores). The dev profile is used: its
# dependencies are already optimised (opt-level 2) and a release build would rebuild the whole
# GUI stack for the dev-dependencies. Failures are shrunk and recorded in
# tests/fuzz.proptest-regressions, which every later `cargo test` replays.
#   tools/fuzz.sh [CASES]
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/deskrange/target}"
export PROPTEST_CASES="${1:-1000000}"
time cargo test --test fuzz -- --test-threads 2

#!/usr/bin/env bash
# Long fuzzing runs on the stable toolchain (cargo fuzz needs nightly): the havoc-style mutation
# fuzzer of src/bin/fuzz_drive.rs over every target of tests/fuzz_targets (profile TOML,
# detections JSONL, MOT, YOLO txt, ROS camera_info, OpenCV YAML, the solver on arbitrary floats),
# EXECS executions each (default 10 000 000), two targets at a time (two cores); by default only
# YOLO txt, the one target where it still finds what libFuzzer does not. Crashes go to
# tests/fuzz-crashes/, new error classes to tests/fuzz-corpus/ with --save-corpus; both are
# replayed by every `cargo test --test fuzz`.
#   tools/fuzz.sh [EXECS] [--save-corpus]
# The proptest harness runs longer with PROPTEST_CASES=N cargo test --test fuzz.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/deskrange/target}"
execs="${1:-10000000}"
extra="${2:-}"
cargo build --release --no-default-features --features fuzzing --bin fuzz_drive
bin="$CARGO_TARGET_DIR/release/fuzz_drive"
log="$(mktemp -d)"
# Only YOLO txt by default: on every other target libFuzzer's corpus (tools/fuzz-cov.sh) already
# covers all this driver's corpus does (docs/robustness.md, "The havoc driver");
# FUZZ_TARGETS="profile mot …" runs others.
read -r -a targets <<<"${FUZZ_TARGETS:-yolo_txt}"
pids=()
start=$(date +%s)
for i in "${!targets[@]}"; do
  t="${targets[$i]}"
  "$bin" --target "$t" --execs "$execs" --seed "$((i + 1))" $extra >"$log/$t.txt" 2>&1 &
  pids+=($!)
  # Two at a time.
  if [ "${#pids[@]}" -ge 2 ]; then
    wait "${pids[0]}" || true
    pids=("${pids[@]:1}")
  fi
done
for p in "${pids[@]}"; do wait "$p" || true; done
echo "| target | executions | crashes | corpus | error classes | time | execs/s |"
echo "|---|---:|---:|---:|---:|---:|---:|"
fail=0
for t in "${targets[@]}"; do
  grep "^| $t |" "$log/$t.txt" | tail -n 1 || { echo "| $t | did not finish |"; cat "$log/$t.txt"; fail=1; }
  if grep -q CRASH "$log/$t.txt"; then grep CRASH "$log/$t.txt"; fail=1; fi
done
echo "wall time: $(( $(date +%s) - start )) s"
exit "$fail"

#!/usr/bin/env bash
# Coverage-guided fuzzing: libFuzzer (cargo-fuzz, nightly toolchain, no sanitizer: the targets are
# safe Rust; a panic, a broken invariant, a run over 10 s or over 2 GB is the crash) over every
# target of fuzz/ — the seven file parsers, the MJPEG response and HTTP chunked/URL parsers, the
# Foxglove client messages, the --serve-tcp token line, the Zenoh payload (rmw_zenoh attachment +
# Detection3DArray CDR) and the MCAP reader of `fuse`. Two targets at a time (two cores). The
# corpus grows in fuzz/corpus/<target>/ from the seeds in fuzz/seeds/<target>/; crashes land in
# fuzz/artifacts/<target>/; `cargo test fuzz` replays the corpus.
#   tools/fuzz-cov.sh [--runs N (default 10000000) | --seconds S] [--cmin] [--havoc] [TARGET…]
# --cmin minimises each corpus afterwards (libFuzzer -merge=1), as committed; --havoc then
# measures what the old havoc driver's corpus (tests/fuzz-corpus/) adds to libFuzzer's coverage.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/deskrange/fuzz-target}"
limit="-runs=10000000"
cmin=0
havoc=0
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) limit="-runs=$2"; shift 2 ;;
    --seconds) limit="-max_total_time=$2"; shift 2 ;;
    --cmin) cmin=1; shift ;;
    --havoc) havoc=1; shift ;;
    *) targets+=("$1"); shift ;;
  esac
done
[ ${#targets[@]} -gt 0 ] || targets=(profile detections_jsonl mot yolo_txt ros_camera_info opencv_yaml \
  solver mjpeg_stream http_chunked foxglove_client tcp_token zenoh_payload fuse_mcap)
# Coverage only where the targets run (tools/fuzz-rustc-wrapper.sh): 5× the executions a second.
RUSTC_WRAPPER="$PWD/tools/fuzz-rustc-wrapper.sh" cargo +nightly fuzz build -s none --codegen-units 16 >&2
bindir="$CARGO_TARGET_DIR/x86_64-unknown-linux-gnu/release"
log="$(mktemp -d)"
start=$(date +%s)
run_one() {
  local t="$1"
  mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
  local extra=()
  [ -d "fuzz/seeds/$t" ] && extra+=("fuzz/seeds/$t")
  local t0; t0=$(date +%s)
  set +e
  "$bindir/$t" "fuzz/corpus/$t" "${extra[@]}" "$limit" -timeout=10 -rss_limit_mb=2048 \
    -max_len=16384 -print_final_stats=1 -artifact_prefix="fuzz/artifacts/$t/" >"$log/$t.txt" 2>&1
  local rc=$?
  set -e
  echo "$rc $(( $(date +%s) - t0 ))" >"$log/$t.rc"
}
pids=()
for t in "${targets[@]}"; do
  run_one "$t" &
  pids+=($!)
  if [ "${#pids[@]}" -ge 2 ]; then wait "${pids[0]}"; pids=("${pids[@]:1}"); fi
done
for p in "${pids[@]}"; do wait "$p"; done
echo "| target | executions | crashes | coverage (cov / ft) | corpus | execs/s | time |"
echo "|---|---:|---:|---:|---:|---:|---:|"
fail=0
for t in "${targets[@]}"; do
  read -r rc secs <"$log/$t.rc"
  f="$log/$t.txt"
  execs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$f" | awk '{print $2}' | tail -1)
  speed=$(grep -o 'stat::average_exec_per_sec: [0-9]*' "$f" | awk '{print $2}' | tail -1)
  cov=$(grep -o 'cov: [0-9]* ft: [0-9]*' "$f" | tail -1 | awk '{print $2 " / " $4}')
  corpus=$(ls "fuzz/corpus/$t" | wc -l)
  crashes=$(ls "fuzz/artifacts/$t" | wc -l)
  echo "| $t | ${execs:-?} | $crashes | ${cov:-?} | $corpus | ${speed:-?} | ${secs} s |"
  if [ "$rc" != 0 ] || [ "$crashes" != 0 ]; then
    fail=1
    grep -E "panicked|ERROR|SUMMARY|Test unit written" "$f" | head -5
  fi
done
echo "wall time: $(( $(date +%s) - start )) s"
if [ "$cmin" = 1 ]; then
  for t in "${targets[@]}"; do
    tmp="$(mktemp -d)"
    "$bindir/$t" -merge=1 "$tmp" "fuzz/corpus/$t" -max_len=16384 -timeout=10 >/dev/null 2>&1
    rm -rf "fuzz/corpus/$t"; mv "$tmp" "fuzz/corpus/$t"
    echo "$t: corpus minimised to $(ls "fuzz/corpus/$t" | wc -l) inputs"
  done
fi
if [ "$havoc" = 1 ]; then
  echo "| target | havoc corpus inputs | of them adding coverage to libFuzzer's corpus | new features |"
  echo "|---|---:|---:|---:|"
  for t in "${targets[@]}"; do
    [ -d "tests/fuzz-corpus/$t" ] || continue
    tmp="$(mktemp -d)"
    cp "fuzz/corpus/$t"/* "$tmp"/
    out=$("$bindir/$t" -merge=1 "$tmp" "tests/fuzz-corpus/$t" -max_len=16384 -timeout=10 2>&1 \
      | grep -o 'MERGE-OUTER: [0-9]* new files with [0-9]* new features' | tail -1)
    files=$(echo "$out" | awk '{print $2}'); feats=$(echo "$out" | awk '{print $6}')
    echo "| $t | $(ls "tests/fuzz-corpus/$t" | wc -l) | ${files:-?} | ${feats:-?} |"
    rm -rf "$tmp"
  done
fi
exit "$fail"

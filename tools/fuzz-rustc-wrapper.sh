#!/usr/bin/env bash
# RUSTC_WRAPPER for tools/fuzz-cov.sh: libFuzzer's coverage instrumentation (cargo-fuzz's
# -Cpasses=sancov-module and -Cllvm-args=-sanitizer-coverage-*) only in the crates whose code the
# targets parse with — deskrange, the fuzz targets and the parser crates below. The rest of the
# stack (Rerun, Arrow, zenoh, ONNX Runtime's bindings: ~840 000 counters) is never run by a
# target, but libFuzzer scans every counter after every execution: with it instrumented, that
# scan took 35–60 % of the time.
rustc="$1"
shift
crate=""
prev=""
for a in "$@"; do
  if [ "$prev" = "--crate-name" ]; then crate="$a"; fi
  prev="$a"
done
case "$crate" in
  deskrange | deskrange_fuzz | profile | detections_jsonl | mot | yolo_txt | ros_camera_info | \
  opencv_yaml | solver | mjpeg_stream | http_chunked | foxglove_client | tcp_token | \
  zenoh_payload | fuse_mcap | toml | toml_parser | toml_datetime | winnow | serde_json | \
  serde_saphyr | saphyr_parser | mcap | cdr | lz4_flex | build_script_build | "")
    exec "$rustc" "$@" ;;
esac
args=()
skip=0
for a in "$@"; do
  if [ "$skip" = 1 ]; then
    skip=0
    case "$a" in passes=sancov* | llvm-args=-sanitizer-coverage*) continue ;; esac
    args+=("-C" "$a")
    continue
  fi
  case "$a" in
    -C) skip=1 ;;
    -Cpasses=sancov* | -Cllvm-args=-sanitizer-coverage*) ;;
    *) args+=("$a") ;;
  esac
done
exec "$rustc" "${args[@]}"

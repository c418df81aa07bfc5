#!/usr/bin/env bash
# Detector speed through the release CLI (`deskrange detect`, which reports the mean time per frame
# spent in the detector): the workspace background model on the demo's 1280×800 frames, the palm
# detector on the hand photos, and a YOLOv8n-size model (random weights, made by
# tools/make-yolov8n-random.py) at 640×640 on the demo frames — each on ONNX Runtime and tract.
# The criterion bench `cargo bench --bench detect` measures the same with more statistics.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/deskrange/target}"
cargo build --release --no-default-features --features cli --bin deskrange
bin="$CARGO_TARGET_DIR/release/deskrange"
yolo="${DESKRANGE_BENCH_YOLO:-$HOME/.cache/deskrange/bench/yolov8n-random.onnx}"
run() { echo "== $*"; "$bin" detect "$@" --output /dev/null 2>&1 | tail -n 2; }
for rep in 1 2; do
  run --images assets/demo --backend workspace --background assets/demo/background/empty.png --no-hands
done
for engine in ort tract; do
  run --images tests/data/hands --backend palm --engine "$engine"
  run --images assets/demo --backend workspace --background assets/demo/background/empty.png --engine "$engine"
  if [ -f "$yolo" ]; then
    run --images assets/demo --backend yolo --model "$yolo" --score-min 0.5 --engine "$engine"
  else
    echo "$yolo missing: run tools/make-yolov8n-random.py"
  fi
done

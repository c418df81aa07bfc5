#!/usr/bin/env bash
# Reproduces assets/models/palm_detection_full.onnx from MediaPipe's Apache-2.0 palm detector.
#
# Offline apart from PyPI: downloads the mediapipe==0.10.21 wheel (without installing it), takes
# `mediapipe/modules/palm_detection/palm_detection_full.tflite` out of it, and converts it with
# tf2onnx in a throw-away virtual environment (tensorflow-cpu + tf2onnx + onnx). Then checks the
# ONNX model against the TFLite interpreter on random input: every output must match within
# MAX_DIFF (the largest absolute difference; default 1e-3, the shipped model is ~1.4e-4 off), or
# the script fails and leaves assets/models/ as it was.
#
#   tools/convert-palm-detector.sh [WORKDIR]
#   MAX_DIFF=1e-4 tools/convert-palm-detector.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="${1:-$HOME/.cache/deskrange/palm-convert}"
max_diff="${MAX_DIFF:-1e-3}"
mkdir -p "$work"
cd "$work"

[ -d venv ] || python3 -m venv venv
venv/bin/pip install -q tensorflow-cpu tf2onnx onnx numpy
[ -f wheels/mediapipe-0.10.21-cp311-cp311-manylinux_2_28_x86_64.whl ] ||
  venv/bin/pip download -q --no-deps mediapipe==0.10.21 -d wheels
rm -rf mp && mkdir mp
(cd mp && unzip -q ../wheels/mediapipe-0.10.21-*.whl 'mediapipe/modules/palm_detection/palm_detection_full.tflite' 'mediapipe-0.10.21.dist-info/LICENSE')

venv/bin/python -m tf2onnx.convert --opset 13 \
  --tflite mp/mediapipe/modules/palm_detection/palm_detection_full.tflite \
  --output palm_detection_full.onnx

venv/bin/python - "$max_diff" <<'PY'
import sys
import numpy as np, onnx, tensorflow as tf
from onnx import reference
max_diff = float(sys.argv[1])
m = onnx.load("palm_detection_full.onnx")
interp = tf.lite.Interpreter(model_path="mp/mediapipe/modules/palm_detection/palm_detection_full.tflite")
interp.allocate_tensors()
x = np.random.default_rng(0).uniform(-1, 1, (1, 192, 192, 3)).astype(np.float32)
interp.set_tensor(interp.get_input_details()[0]["index"], x)
interp.invoke()
want = {d["name"]: interp.get_tensor(d["index"]) for d in interp.get_output_details()}
sess = reference.ReferenceEvaluator(m)
got = sess.run(None, {m.graph.input[0].name: x})
names = [o.name for o in m.graph.output]
print("inputs:", [(i.name, [d.dim_value for d in i.type.tensor_type.shape.dim]) for i in m.graph.input])
if len(got) != len(want):
    sys.exit(f"FAIL: the ONNX model has {len(got)} outputs, the TFLite model {len(want)}")
worst = 0.0
for n, g in zip(names, got):
    # The TFLite output of the same shape that this one is closest to (outputs may be renamed).
    diffs = [float(np.abs(w - g).max()) for w in want.values() if w.shape == g.shape]
    if not diffs:
        sys.exit(f"FAIL: ONNX output {n} {g.shape} has no TFLite output of that shape "
                 f"(TFLite: {[w.shape for w in want.values()]})")
    d = min(diffs, key=lambda v: v if np.isfinite(v) else np.inf)
    if not np.isfinite(d):
        sys.exit(f"FAIL: ONNX output {n} is not finite")
    print("output", n, g.shape, "max |onnx - tflite| =", d)
    worst = max(worst, d)
if not worst <= max_diff:
    sys.exit(f"FAIL: the ONNX model differs from the TFLite model by up to {worst:.3g} "
             f"(> MAX_DIFF = {max_diff:g}); assets/models/ left as it was")
print(f"OK: max |onnx - tflite| = {worst:.3g} <= MAX_DIFF = {max_diff:g}")
PY
cp palm_detection_full.onnx "$root/assets/models/palm_detection_full.onnx"
cp mp/mediapipe-0.10.21.dist-info/LICENSE "$root/assets/models/LICENSE-mediapipe-Apache-2.0"
echo "wrote $root/assets/models/palm_detection_full.onnx"

#!/usr/bin/env bash
# Reproduces assets/models/palm_detection_full.onnx from MediaPipe's Apache-2.0 palm detector.
#
# Offline apart from PyPI: downloads the mediapipe==0.10.21 wheel (without installing it), takes
# `mediapipe/modules/palm_detection/palm_detection_full.tflite` out of it, and converts it with
# tf2onnx in a throw-away virtual environment (tensorflow-cpu + tf2onnx + onnx). Then checks the
# ONNX model against the TFLite interpreter on random input.
#
#   tools/convert-palm-detector.sh [WORKDIR]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="${1:-$HOME/.cache/deskrange/palm-convert}"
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

venv/bin/python - <<'PY'
import numpy as np, onnx, tensorflow as tf
from onnx import reference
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
for n, g in zip(names, got):
    w = min(want.values(), key=lambda w: (w.shape != g.shape, float(np.abs(w - g).max()) if w.shape == g.shape else 0))
    print("output", n, g.shape, "max |onnx - tflite| =", float(np.abs(w - g).max()))
PY
cp palm_detection_full.onnx "$root/assets/models/palm_detection_full.onnx"
cp mp/mediapipe-0.10.21.dist-info/LICENSE "$root/assets/models/LICENSE-mediapipe-Apache-2.0"
echo "wrote $root/assets/models/palm_detection_full.onnx"

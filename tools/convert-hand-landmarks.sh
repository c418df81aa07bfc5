#!/usr/bin/env bash
# Reproduces assets/models/hand_landmark_full.onnx (VARIANT=lite: hand_landmark_lite.onnx, the
# smaller model MediaPipe runs with model_complexity=0) from MediaPipe's Apache-2.0 hand landmark
# models.
#
# The same route as tools/convert-palm-detector.sh: offline apart from PyPI, downloads the
# mediapipe==0.10.21 wheel (without installing it), takes
# `mediapipe/modules/hand_landmark/hand_landmark_full.tflite` out of it, and converts it with
# tf2onnx in a throw-away virtual environment (tensorflow-cpu + tf2onnx + onnx). Then checks the
# ONNX model against the TFLite interpreter on random input in the model's range (float RGB in
# [0, 1], [1, 224, 224, 3]): every output (21 landmarks × xyz in input pixels, hand presence,
# handedness, world landmarks) must match within MAX_DIFF (the largest absolute difference;
# default 1e-3 as for the palm detector: the landmarks are in 224-pixel units of the input crop;
# the shipped model is ~1.4e-4 off), or the script fails and leaves assets/models/ as it was.
#
#   tools/convert-hand-landmarks.sh [WORKDIR]
#   VARIANT=lite tools/convert-hand-landmarks.sh
#   MAX_DIFF=1e-4 tools/convert-hand-landmarks.sh
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="${1:-$HOME/.cache/deskrange/landmark-convert}"
max_diff="${MAX_DIFF:-1e-3}"
variant="${VARIANT:-full}"
case "$variant" in full | lite) ;; *) echo "VARIANT must be full or lite, got $variant" >&2; exit 2 ;; esac
name="hand_landmark_$variant"
tflite="mp/mediapipe/modules/hand_landmark/$name.tflite"
mkdir -p "$work"
cd "$work"

[ -d venv ] || python3 -m venv venv
venv/bin/pip install -q tensorflow-cpu tf2onnx onnx numpy
[ -f wheels/mediapipe-0.10.21-cp311-cp311-manylinux_2_28_x86_64.whl ] ||
  venv/bin/pip download -q --no-deps mediapipe==0.10.21 -d wheels
rm -rf mp && mkdir mp
(cd mp && unzip -q ../wheels/mediapipe-0.10.21-*.whl \
  "mediapipe/modules/hand_landmark/$name.tflite" 'mediapipe-0.10.21.dist-info/LICENSE')

venv/bin/python -m tf2onnx.convert --opset 13 --tflite "$tflite" --output "$name.onnx"

venv/bin/python - "$max_diff" "$tflite" "$name.onnx" <<'PY'
import sys
import numpy as np, onnx, tensorflow as tf
from onnx import reference
max_diff, tflite, onnx_path = float(sys.argv[1]), sys.argv[2], sys.argv[3]
m = onnx.load(onnx_path)
interp = tf.lite.Interpreter(model_path=tflite)
interp.allocate_tensors()
inp = interp.get_input_details()[0]
print("TFLite input:", inp["name"], inp["shape"].tolist(), inp["dtype"].__name__)
if inp["shape"].tolist() != [1, 224, 224, 3] or inp["dtype"] != np.float32:
    sys.exit(f"FAIL: expected a float32 [1, 224, 224, 3] input, the TFLite model takes {inp}")
# The model's input range: RGB scaled to [0, 1] (MediaPipe's ImageToTensorCalculator, range 0..1).
x = np.random.default_rng(0).uniform(0, 1, (1, 224, 224, 3)).astype(np.float32)
interp.set_tensor(inp["index"], x)
interp.invoke()
want = {d["name"]: interp.get_tensor(d["index"]) for d in interp.get_output_details()}
print("TFLite outputs:", [(n, list(w.shape)) for n, w in want.items()])
sess = reference.ReferenceEvaluator(m)
got = sess.run(None, {m.graph.input[0].name: x})
names = [o.name for o in m.graph.output]
print("ONNX inputs:", [(i.name, [d.dim_value for d in i.type.tensor_type.shape.dim]) for i in m.graph.input])
if len(got) != len(want):
    sys.exit(f"FAIL: the ONNX model has {len(got)} outputs, the TFLite model {len(want)}")
worst = 0.0
for n, g in zip(names, got):
    # The TFLite output of the same name; else the one of the same shape it is closest to.
    if n in want and want[n].shape == g.shape:
        d = float(np.abs(want[n] - g).max())
    else:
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
cp "$name.onnx" "$root/assets/models/$name.onnx"
# The same licence file as the palm detector's (same wheel).
cp mp/mediapipe-0.10.21.dist-info/LICENSE "$root/assets/models/LICENSE-mediapipe-Apache-2.0"
echo "wrote $root/assets/models/$name.onnx"

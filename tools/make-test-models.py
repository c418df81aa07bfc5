#!/usr/bin/env python3
"""Writes the tiny constant-output YOLO models the decoding tests use (tests/models/).

Each model takes an image tensor, multiplies its mean by zero and adds a constant, so its output
is known exactly whatever the input: the tests check letterboxing, layout detection, score
thresholds, NMS and the mapping back to image pixels against these numbers.

    python3 -m venv /tmp/v && /tmp/v/bin/pip install onnx numpy
    /tmp/v/bin/python tools/make-test-models.py
"""
import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "models")
SIZE = 320
NAMES = "{0: 'hand', 1: 'cup'}"

# Boxes in model-input pixels (cx, cy, w, h) with per-class scores [hand, cup].
BOXES = [
    ((100.0, 120.0, 40.0, 60.0), (0.05, 0.90)),  # a cup
    ((102.0, 121.0, 40.0, 60.0), (0.04, 0.80)),  # the same cup again: NMS removes it
    ((200.0, 160.0, 80.0, 40.0), (0.70, 0.10)),  # a hand
    ((250.0, 250.0, 30.0, 30.0), (0.10, 0.20)),  # below the score threshold
    ((160.0, 60.0, 20.0, 20.0), (0.10, 0.60)),   # a second cup, apart
]


def constant_model(name, value, layout):
    x = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, SIZE, SIZE])
    y = helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(value.shape))
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["mean"], keepdims=0),
        helper.make_node("Mul", ["mean", "zero"], ["nothing"]),
        helper.make_node("Add", ["nothing", "table"], ["output0"]),
    ]
    inits = [
        numpy_helper.from_array(np.array(0.0, dtype=np.float32), "zero"),
        numpy_helper.from_array(value.astype(np.float32), "table"),
    ]
    graph = helper.make_graph(nodes, name, [x], [y], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    for k, v in {"names": NAMES, "imgsz": f"[{SIZE}, {SIZE}]", "task": "detect",
                 "description": f"deskrange test model ({layout}, constant output)"}.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.checker.check_model(model)
    path = os.path.join(OUT, name)
    onnx.save(model, path)
    print("wrote", path, value.shape)


def main():
    os.makedirs(OUT, exist_ok=True)
    # YOLOv8/11: [1, 4 + C, N], no objectness.
    v8 = np.array([[*b, *s] for b, s in BOXES], dtype=np.float64).T[None]
    constant_model("yolov8-const.onnx", v8, "yolov8")
    # YOLOv5: [1, N, 5 + C], score = objectness x class probability (objectness 0.9 here, the
    # class columns divided by it, so the final scores are the same as above).
    v5 = np.array([[*b, 0.9, *(c / 0.9 for c in s)] for b, s in BOXES], dtype=np.float64)[None]
    constant_model("yolov5-const.onnx", v5, "yolov5")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Builds a YOLOv8n-architecture ONNX model with random weights, for speed measurements only.

No pretrained YOLO weights can be downloaded here, so the detector benchmark runs this: the same
layers, channel widths and output layout as Ultralytics' YOLOv8n export (input `images`
[1, 3, 640, 640], output `output0` [1, 84, 8400], 3.2 M parameters, BatchNorm folded into the
convolutions, DFL decoding in the graph). Its boxes are meaningless.

    python3 -m venv /tmp/v && /tmp/v/bin/pip install onnx numpy
    /tmp/v/bin/python tools/make-yolov8n-random.py [OUT.onnx] [SIZE]
"""
import os
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

rng = np.random.default_rng(0)
nodes, inits = [], []
count = [0]


def name(prefix):
    count[0] += 1
    return f"{prefix}_{count[0]}"


def const(value, prefix="c"):
    n = name(prefix)
    inits.append(numpy_helper.from_array(np.asarray(value), n))
    return n


def op(kind, inputs, **attrs):
    out = name(kind.lower())
    nodes.append(helper.make_node(kind, inputs, [out], **attrs))
    return out


def conv(x, c1, c2, k=1, s=1, act=True):
    w = (rng.standard_normal((c2, c1, k, k)) * np.sqrt(2.0 / (c1 * k * k))).astype(np.float32)
    b = (rng.standard_normal(c2) * 0.01).astype(np.float32)
    y = op("Conv", [x, const(w, "w"), const(b, "b")], kernel_shape=[k, k], strides=[s, s],
           pads=[k // 2] * 4)
    return op("Mul", [y, op("Sigmoid", [y])]) if act else y


def bottleneck(x, c, shortcut):
    y = conv(conv(x, c, c, 3), c, c, 3)
    return op("Add", [x, y]) if shortcut else y


def c2f(x, c1, c2, n, shortcut):
    c = c2 // 2
    y = conv(x, c1, 2 * c, 1)
    a = op("Slice", [y, const(np.array([0])), const(np.array([c])), const(np.array([1]))])
    b = op("Slice", [y, const(np.array([c])), const(np.array([2 * c])), const(np.array([1]))])
    parts = [a, b]
    for _ in range(n):
        parts.append(bottleneck(parts[-1], c, shortcut))
    return conv(op("Concat", parts, axis=1), (2 + n) * c, c2, 1)


def sppf(x, c1, c2):
    c = c1 // 2
    y = conv(x, c1, c, 1)
    pools = [y]
    for _ in range(3):
        pools.append(op("MaxPool", [pools[-1]], kernel_shape=[5, 5], strides=[1, 1], pads=[2] * 4))
    return conv(op("Concat", pools, axis=1), 4 * c, c2, 1)


def up(x):
    return op("Resize", [x, "", const(np.array([1, 1, 2, 2], dtype=np.float32))], mode="nearest")


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.expanduser(
        "~/.cache/deskrange/bench/yolov8n-random.onnx")
    size = int(sys.argv[2]) if len(sys.argv) > 2 else 640
    nc, reg = 80, 16
    x = "images"
    p1 = conv(x, 3, 16, 3, 2)
    p2 = c2f(conv(p1, 16, 32, 3, 2), 32, 32, 1, True)
    p3 = c2f(conv(p2, 32, 64, 3, 2), 64, 64, 2, True)
    p4 = c2f(conv(p3, 64, 128, 3, 2), 128, 128, 2, True)
    p5 = sppf(c2f(conv(p4, 128, 256, 3, 2), 256, 256, 1, True), 256, 256)
    h12 = c2f(op("Concat", [up(p5), p4], axis=1), 384, 128, 1, False)
    h15 = c2f(op("Concat", [up(h12), p3], axis=1), 192, 64, 1, False)
    h18 = c2f(op("Concat", [conv(h15, 64, 64, 3, 2), h12], axis=1), 192, 128, 1, False)
    h21 = c2f(op("Concat", [conv(h18, 128, 128, 3, 2), p5], axis=1), 384, 256, 1, False)
    levels, anchors, strides = [], [], []
    for feat, c, stride in [(h15, 64, 8), (h18, 128, 16), (h21, 256, 32)]:
        box = conv(conv(conv(feat, c, 64, 3), 64, 64, 3), 64, 4 * reg, 1, act=False)
        cls = conv(conv(conv(feat, c, 80, 3), 80, 80, 3), 80, nc, 1, act=False)
        y = op("Concat", [box, cls], axis=1)
        levels.append(op("Reshape", [y, const(np.array([1, 4 * reg + nc, -1]))]))
        g = size // stride
        ys, xs = np.meshgrid(np.arange(g) + 0.5, np.arange(g) + 0.5, indexing="ij")
        anchors.append(np.stack([xs.ravel(), ys.ravel()]))
        strides.append(np.full(g * g, stride))
    y = op("Concat", levels, axis=1 + 1)
    n = sum(a.shape[1] for a in anchors)
    box = op("Slice", [y, const(np.array([0])), const(np.array([4 * reg])), const(np.array([1]))])
    cls = op("Slice", [y, const(np.array([4 * reg])), const(np.array([4 * reg + nc])), const(np.array([1]))])
    # DFL: softmax over 16 bins, expectation by a 1×1 convolution with weights 0..15.
    d = op("Reshape", [box, const(np.array([1, 4, reg, n]))])
    d = op("Softmax", [op("Transpose", [d], perm=[0, 2, 1, 3])], axis=1)
    d = op("Conv", [d, const(np.arange(reg, dtype=np.float32).reshape(1, reg, 1, 1))])
    d = op("Reshape", [d, const(np.array([1, 4, n]))])
    lt = op("Slice", [d, const(np.array([0])), const(np.array([2])), const(np.array([1]))])
    rb = op("Slice", [d, const(np.array([2])), const(np.array([4])), const(np.array([1]))])
    a = const(np.concatenate(anchors, axis=1)[None].astype(np.float32))
    s = const(np.concatenate(strides)[None, None].astype(np.float32))
    x1y1, x2y2 = op("Sub", [a, lt]), op("Add", [a, rb])
    cxy = op("Div", [op("Add", [x1y1, x2y2]), const(np.array(2.0, dtype=np.float32))])
    wh = op("Sub", [x2y2, x1y1])
    xywh = op("Mul", [op("Concat", [cxy, wh], axis=1), s])
    final = op("Concat", [xywh, op("Sigmoid", [cls])], axis=1)
    nodes.append(helper.make_node("Identity", [final], ["output0"]))
    graph = helper.make_graph(
        nodes, "yolov8n-random",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, size, size])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 4 + nc, n])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    names = "{" + ", ".join(f"{i}: 'class{i}'" for i in range(nc)) + "}"
    for k, v in {"names": names, "imgsz": f"[{size}, {size}]", "stride": "32",
                 "description": "YOLOv8n architecture, random weights (deskrange benchmark)"}.items():
        e = model.metadata_props.add()
        e.key, e.value = k, v
    onnx.checker.check_model(model)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    onnx.save(model, out)
    params = sum(int(np.prod(t.dims)) for t in model.graph.initializer)
    print(f"wrote {out}: {params / 1e6:.2f} M parameters, output [1, {4 + nc}, {n}]")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""The YOLO path's own work — the letterbox before the model and the decoding and NMS after it —
against OpenCV doing the same on the same frames and the same model output, alternated in one run
(issue #27: "the YOLO path's own work (letterbox, decode, NMS) ≤ 5 ms per frame with random
weights' boxes counted, reported separately from inference").

Each round runs `deskrange detect --backend yolo` on the demo's 12 frames and reads the stages it
prints (means over frames 2–12: preprocess, inference, postprocess, and how many boxes were over
the score threshold), then does the same two stages in this process the way OpenCV users write
them, on the same 12 frames (timed over frames 2–12):
- preprocess: `cv2.resize` (bilinear) into the 640×640 letterbox, `cv2.copyMakeBorder` with 114,
  `cv2.dnn.blobFromImage` (1/255, BGR→RGB, NCHW float32);
- postprocess, on the model's own output for that frame (`cv2.dnn` runs the model, untimed): the
  best class per candidate (`numpy` over the `[84, 8400]` output), the 0.25 threshold, centre
  boxes to corners in image pixels, `cv2.dnn.NMSBoxesBatched` (per class, IoU 0.45), at most 300.

  python3 tools/bench-yolo-stages.py --bin target/release/deskrange [--model M.onnx] [--rounds 5]

Needs `opencv-python-headless` and `numpy` (the venv .ci/run makes: ~/.cache/deskrange/py/cv);
deskrange needs ONNX Runtime (ORT_DYLIB_PATH); the model is tools/make-yolov8n-random.py's.
"""

import argparse
import glob
import os
import re
import statistics
import subprocess
import time

import cv2
import numpy as np

SIZE = 640


def deskrange_stages(binary, model):
    cmd = [binary, "detect", "--images", "assets/demo", "--backend", "yolo", "--model", model,
           "--output", os.devnull]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stderr
    m = re.search(r"preprocess ([0-9.]+) ms .*inference ([0-9.]+) ms .*postprocess ([0-9.]+) ms "
                  r"\(decoding ([0-9]+) boxes", out)
    if not m:
        raise SystemExit(f"no stages in deskrange's output:\n{out}")
    return [float(m.group(i)) for i in range(1, 4)] + [int(m.group(4))]


def letterbox(frame):
    h, w = frame.shape[:2]
    scale = min(SIZE / w, SIZE / h)
    nw, nh = round(w * scale), round(h * scale)
    resized = cv2.resize(frame, (nw, nh), interpolation=cv2.INTER_LINEAR)
    top, left = (SIZE - nh) // 2, (SIZE - nw) // 2
    padded = cv2.copyMakeBorder(resized, top, SIZE - nh - top, left, SIZE - nw - left,
                                cv2.BORDER_CONSTANT, value=(114, 114, 114))
    blob = cv2.dnn.blobFromImage(padded, 1 / 255.0, swapRB=True)
    return blob, scale, left, top


def postprocess(output, scale, left, top, score_min=0.25, iou_max=0.45, max_boxes=300):
    rows = output[0]  # [4 + classes, candidates]
    scores = rows[4:]
    classes = scores.argmax(axis=0)
    best = scores[classes, np.arange(scores.shape[1])]
    keep = best >= score_min
    cx, cy, w, h = (rows[i][keep] for i in range(4))
    x0 = (cx - 0.5 * w - left) / scale
    y0 = (cy - 0.5 * h - top) / scale
    boxes = np.stack([x0, y0, w / scale, h / scale], axis=1)
    kept = cv2.dnn.NMSBoxesBatched(boxes.tolist(), best[keep].tolist(), classes[keep].tolist(),
                                   score_min, iou_max, top_k=max_boxes)
    return int(keep.sum()), len(kept)


def opencv_stages(net, frames):
    pre, post, over = [], [], []
    for i, frame in enumerate(frames):
        t0 = time.perf_counter()
        blob, scale, left, top = letterbox(frame)
        t1 = time.perf_counter()
        net.setInput(blob)
        output = net.forward()
        t2 = time.perf_counter()
        n, _ = postprocess(output, scale, left, top)
        t3 = time.perf_counter()
        if i > 0:
            pre.append(1e3 * (t1 - t0))
            post.append(1e3 * (t3 - t2))
            over.append(n)
    return statistics.mean(pre), statistics.mean(post), statistics.mean(over)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--bin", required=True)
    p.add_argument("--model", default=os.path.expanduser(
        "~/.cache/deskrange/bench/yolov8n-random.onnx"))
    p.add_argument("--rounds", type=int, default=5)
    a = p.parse_args()
    frames = [cv2.imread(f) for f in sorted(glob.glob("assets/demo/frame_*.png"))]
    net = cv2.dnn.readNetFromONNX(a.model)
    own, cv_pre, cv_post = [], [], []
    for r in range(a.rounds):
        pre, inference, post, boxes = deskrange_stages(a.bin, a.model)
        opre, opost, oboxes = opencv_stages(net, frames)
        own.append(pre + post)
        cv_pre.append(opre)
        cv_post.append(opost)
        print(f"round {r + 1}: deskrange preprocess {pre:.2f} ms, postprocess {post:.2f} ms "
              f"({boxes} boxes over 0.25), together {pre + post:.2f} ms (inference {inference:.1f} "
              f"ms); OpenCV preprocess {opre:.2f} ms, postprocess {opost:.2f} ms ({oboxes:.0f} "
              f"boxes), together {opre + opost:.2f} ms; ratio {(pre + post) / (opre + opost):.2f}")
    print(f"median: deskrange's own work {statistics.median(own):.2f} ms, OpenCV's "
          f"{statistics.median([x + y for x, y in zip(cv_pre, cv_post)]):.2f} ms")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""deskrange's YOLO detector against ONNX Runtime's own `session.run` on the same model, alternated
in one run so that both see the same machine (issue #27: "YOLO at ONNX Runtime's own speed").

Each round runs `deskrange detect --backend yolo` on the demo's 12 frames (its mean per frame in
the detector over frames 2–12: letterbox, inference, decoding and NMS) and then, in this process,
ONNX Runtime's Python `session.run` on one 640×640 input, 11 timed runs after one warm-up, with the
same thread settings (2 intra-op threads, spinning as ORT's default, or blocking with --no-spin on
both sides). Prints one line a round and the median ratio.

  python3 tools/bench-yolo-vs-ort.py --bin target/release/deskrange [--model M.onnx] [--rounds 5] [--no-spin]

Needs `onnxruntime` and `numpy` (the venv .ci/run makes: ~/.cache/deskrange/py/ort); the model is
tools/make-yolov8n-random.py's (random weights: the speed is the architecture's).
"""

import argparse
import os
import re
import statistics
import subprocess
import time

import numpy as np
import onnxruntime as ort


def deskrange_ms(binary, model, spin):
    cmd = [binary, "detect", "--images", "assets/demo", "--backend", "yolo", "--model", model,
           "--score-min", "0.5", "--output", os.devnull]
    if not spin:
        cmd.append("--no-spin")
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stderr
    m = re.search(r"([0-9.]+) ms per frame in the detector", out)
    if not m:
        raise SystemExit(f"no detector time in deskrange's output:\n{out}")
    return float(m.group(1))


def ort_ms(model, spin, runs=11):
    options = ort.SessionOptions()
    options.intra_op_num_threads = 2
    options.inter_op_num_threads = 1
    if not spin:
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    session = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    x = np.random.default_rng(0).random((1, 3, 640, 640), dtype=np.float32)
    session.run(None, {name: x})
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        session.run(None, {name: x})
        times.append(1e3 * (time.perf_counter() - t))
    return statistics.mean(times)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", required=True)
    p.add_argument("--model", default=os.path.expanduser("~/.cache/deskrange/bench/yolov8n-random.onnx"))
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--no-spin", action="store_true")
    a = p.parse_args()
    spin = not a.no_spin
    print(f"ONNX Runtime {ort.__version__}, {'spinning' if spin else 'blocking'} threads")
    ratios = []
    for r in range(1, a.rounds + 1):
        d = deskrange_ms(a.bin, a.model, spin)
        o = ort_ms(a.model, spin)
        ratios.append(d / o)
        print(f"round {r}: deskrange {d:.1f} ms, ORT session.run {o:.1f} ms, ratio {d / o:.2f}", flush=True)
    print(f"median ratio {statistics.median(ratios):.2f} (min {min(ratios):.2f}, max {max(ratios):.2f})")


if __name__ == "__main__":
    main()

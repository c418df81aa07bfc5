#!/usr/bin/env python3
"""OpenCV's AprilTag detection time on the frame deskrange's tag bench wrote
(target/bench-frames/tag_1280x800.gray, 1280x800 grey): the baseline of docs/benchmarks.md.

    cargo bench --bench tag && python3 tools/bench-opencv-tag.py
"""
import time

import cv2
import numpy as np

img = np.fromfile("target/bench-frames/tag_1280x800.gray", np.uint8).reshape(800, 1280)
d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
for name, method in [("CORNER_REFINE_APRILTAG", cv2.aruco.CORNER_REFINE_APRILTAG),
                     ("CORNER_REFINE_NONE", cv2.aruco.CORNER_REFINE_NONE)]:
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = method
    det = cv2.aruco.ArucoDetector(d, p)
    c, ids, _ = det.detectMarkers(img)
    assert ids is not None and 17 in ids.ravel(), "tag not found"
    times = []
    for _ in range(30):
        t = time.perf_counter()
        det.detectMarkers(img)
        times.append(time.perf_counter() - t)
    print(f"OpenCV {cv2.__version__} aruco {name}: median {np.median(times) * 1e3:.2f} ms "
          f"(threads {cv2.getNumThreads()})")

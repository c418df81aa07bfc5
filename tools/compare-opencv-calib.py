#!/usr/bin/env python3
"""OpenCV reference for the chessboard + intrinsics modules.

Usage:
  compare-opencv-calib.py [--cols 9 --rows 6 --square 0.025] IMAGE...      -> prints OpenCV's JSON
  compare-opencv-calib.py --compare OURS.json [same options] IMAGE...      -> also compares

Runs findChessboardCorners + cornerSubPix(winSize=(11,11), i.e. a 23x23 window, as the OpenCV
tutorial) + calibrateCamera (default flags: k1 k2 p1 p2 k3) and prints JSON with fx fy cx cy dist
rms and which images were found. With --compare it reads the Rust example's JSON (same fields)
and prints the ratios, the RMS difference and the largest difference of the two distortion
displacement fields over a grid on the image.
"""
import argparse
import json
import sys
import time

import cv2
import numpy as np


def opencv_calib(paths, cols, rows, square):
    objp = np.zeros((rows * cols, 3), np.float32)
    objp[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    obj, img_pts, found, size = [], [], [], None
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
    t0 = time.perf_counter()
    for p in paths:
        g = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
        size = (g.shape[1], g.shape[0])
        ok, corners = cv2.findChessboardCorners(g, (cols, rows), None)
        found.append(bool(ok))
        if ok:
            corners = cv2.cornerSubPix(g, corners, (11, 11), (-1, -1), crit)
            obj.append(objp)
            img_pts.append(corners)
    t1 = time.perf_counter()
    rms, k, dist, rvecs, tvecs, std_in, _, per_view = cv2.calibrateCameraExtended(obj, img_pts, size, None, None)
    t2 = time.perf_counter()
    d = dist.ravel()[:5]
    s = std_in.ravel()
    return {
        "tool": "opencv " + cv2.__version__,
        "images": paths,
        "found": found,
        "width": size[0],
        "height": size[1],
        "fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2], "cy": k[1, 2],
        "dist": [float(x) for x in d],
        "sigma": [float(x) for x in s[:9]],
        "rms": rms,
        "per_view_rms": [float(x) for x in per_view.ravel()],
        "detect_s": t1 - t0,
        "calib_s": t2 - t1,
    }


def distort_field(r, xs, ys):
    """Displacement (pixels) of the distortion at ideal pixels (xs, ys) for result r."""
    fx, fy, cx, cy = r["fx"], r["fy"], r["cx"], r["cy"]
    k1, k2, p1, p2, k3 = r["dist"]
    x = (xs - cx) / fx
    y = (ys - cy) / fy
    r2 = x * x + y * y
    rad = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
    xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return fx * xd + cx - xs, fy * yd + cy - ys


def compare(cv, ours):
    out = {}
    for k in ("fx", "fy", "cx", "cy"):
        out[k + "_ratio"] = ours[k] / cv[k]
        out[k + "_rel_diff_pct"] = 100 * (ours[k] / cv[k] - 1)
    out["rms_cv"] = cv["rms"]
    out["rms_ours"] = ours["rms"]
    out["rms_diff"] = ours["rms"] - cv["rms"]
    w, h = cv["width"], cv["height"]
    xs, ys = np.meshgrid(np.linspace(0, w - 1, 65), np.linspace(0, h - 1, 49))
    ux, uy = distort_field(ours, xs, ys)
    vx, vy = distort_field(cv, xs, ys)
    diff = np.hypot(ux - vx, uy - vy)
    out["dist_field_max_diff_px"] = float(diff.max())
    out["dist_field_rms_diff_px"] = float(np.sqrt((diff ** 2).mean()))
    out["dist_field_max_cv_px"] = float(np.hypot(vx, vy).max())
    out["found_cv"] = cv["found"]
    out["found_ours"] = ours["found"]
    out["found_everywhere_cv_found"] = all(o or not c for c, o in zip(cv["found"], ours["found"]))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cols", type=int, default=9)
    ap.add_argument("--rows", type=int, default=6)
    ap.add_argument("--square", type=float, default=0.025)
    ap.add_argument("--compare", help="JSON printed by the Rust example")
    ap.add_argument("images", nargs="+")
    a = ap.parse_args()
    cv = opencv_calib(sorted(a.images), a.cols, a.rows, a.square)
    res = {"opencv": cv}
    if a.compare:
        with open(a.compare) as f:
            ours = json.load(f)
        res["ours"] = ours
        res["comparison"] = compare(cv, ours)
    json.dump(res, sys.stdout, indent=1, default=float)
    print()


if __name__ == "__main__":
    main()

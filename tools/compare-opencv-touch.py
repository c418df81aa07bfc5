#!/usr/bin/env python3
"""OpenCV's peer of `deskrange calibrate robot --touch`: cv2.estimateAffine3D(src, dst,
force_rotation=True) — Umeyama's method, rotation, translation and a scale — on the touch file's
point pairs (tests/it/robot.rs).

usage: compare-opencv-touch.py POINTS.csv   (header world_x_m,world_y_m,world_z_m,robot_x_m,
robot_y_m,robot_z_m)
stdout: {"robot_from_world": [16 numbers, row-major], "scale": s}
"""

import csv
import json
import sys

import cv2
import numpy as np


def main():
    with open(sys.argv[1], newline="") as f:
        rows = [[float(v) for v in r] for r in list(csv.reader(f))[1:] if r]
    pts = np.array(rows, float)
    world, robot = np.ascontiguousarray(pts[:, :3]), np.ascontiguousarray(pts[:, 3:])
    transform, scale = cv2.estimateAffine3D(world, robot, force_rotation=True)
    m = np.eye(4)
    m[:3, :4] = transform
    json.dump({"robot_from_world": m.ravel().tolist(), "scale": float(scale)}, sys.stdout)


if __name__ == "__main__":
    main()

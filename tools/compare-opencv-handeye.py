#!/usr/bin/env python3
"""OpenCV's eye-to-hand registration on the views deskrange's test gives it (the peer of
`deskrange calibrate robot --gripper-tag`, tests/it/hand_eye.rs).

stdin: one JSON object {fx, fy, cx, cy, dist: [k1, k2, p1, p2, k3], size_m, views: [{corners_px:
[[x, y] x 4] (AprilTag's order: bottom-left, bottom-right, top-right, top-left of the print; the
tag's x right, y up), base_from_gripper: 16 numbers row-major}]}.

Per view, the tag's pose by cv2.solvePnP(SOLVEPNP_IPPE_SQUARE) refined by cv2.solvePnPRefineLM;
then cv2.calibrateRobotWorldHandEye with Shah's and Li's methods. OpenCV's equation is
A X = Z B with A = cam_T_world, X = world_T_base, Z = cam_T_gripper, B = gripper_T_base; for a
fixed camera and a tag on the gripper its "world" is our camera and its "cam" our tag.

stdout: {"shah": {"base_from_camera": [16], "gripper_from_tag": [16]}, "li": {...}}.
"""

import json
import sys

import cv2
import numpy as np


def homogeneous(r, t):
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = np.ravel(t)
    return m


def main():
    data = json.load(sys.stdin)
    k = np.array([[data["fx"], 0, data["cx"]], [0, data["fy"], data["cy"]], [0, 0, 1]], float)
    dist = np.array(data["dist"], float)
    h = 0.5 * data["size_m"]
    # IPPE_SQUARE's order: (-h, h), (h, h), (h, -h), (-h, -h) = top-left, top-right,
    # bottom-right, bottom-left of ours.
    square = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], float)
    tag_from_camera_r, tag_from_camera_t = [], []
    gripper_from_base_r, gripper_from_base_t = [], []
    for view in data["views"]:
        c = np.array(view["corners_px"], float)
        image = np.array([c[3], c[2], c[1], c[0]], float)
        ok, rvec, tvec = cv2.solvePnP(square, image, k, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if not ok:
            raise SystemExit("solvePnP failed on a view")
        rvec, tvec = cv2.solvePnPRefineLM(square, image, k, dist, rvec, tvec)
        camera_from_tag = homogeneous(cv2.Rodrigues(rvec)[0], tvec)
        tag_from_camera = np.linalg.inv(camera_from_tag)
        tag_from_camera_r.append(tag_from_camera[:3, :3])
        tag_from_camera_t.append(tag_from_camera[:3, 3].reshape(3, 1))
        base_from_gripper = np.array(view["base_from_gripper"], float).reshape(4, 4)
        gripper_from_base = np.linalg.inv(base_from_gripper)
        gripper_from_base_r.append(gripper_from_base[:3, :3])
        gripper_from_base_t.append(gripper_from_base[:3, 3].reshape(3, 1))
    out = {}
    for name, method in [("shah", cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH),
                         ("li", cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI)]:
        r_x, t_x, r_z, t_z = cv2.calibrateRobotWorldHandEye(
            tag_from_camera_r, tag_from_camera_t, gripper_from_base_r, gripper_from_base_t,
            method=method)
        camera_from_base = homogeneous(r_x, t_x)
        tag_from_gripper = homogeneous(r_z, t_z)
        out[name] = {
            "base_from_camera": np.linalg.inv(camera_from_base).ravel().tolist(),
            "gripper_from_tag": np.linalg.inv(tag_from_gripper).ravel().tolist(),
        }
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""The table from one printed AprilTag on real RGB-D frames: deskrange against OpenCV.

For every frame of ../shared/data/rgbd (read in place): the table plane is fitted to the depth
map (RANSAC), a tag36h11 tag (OpenCV's drawing, id 17, with its white margin) is laid on it at
a free table spot and rendered into the colour image (4x supersampled, area-averaged), and the
table is then measured from the tag alone, twice on the same image:

  * OpenCV: ArucoDetector(DICT_APRILTAG_36h11, CORNER_REFINE_APRILTAG) + solvePnP(IPPE_SQUARE)
    + solvePnPRefineLM, every table pixel's depth by ray-plane intersection;
  * deskrange: `deskrange calibrate tag` writes the profile, `deskrange solve` gives the depth of
    an on-desk contact point at each of the same table pixels.

Both against the sensor's depth at those pixels: the median and p95 of |z − z_sensor| / z_sensor
per frame. One JSON line per frame and size on stdout, then a summary line.

Usage: python3 tools/compare-opencv-tag.py DESKRANGE_BIN [RGBD_DIR] [--sizes 0.10,0.05]
(needs numpy and opencv-python-headless >= 4.7)
"""

import json
import pathlib
import subprocess
import sys
import tempfile

import cv2
import numpy as np

TAG_ID = 17


def fit_table(depth_m, k):
    h, w = depth_m.shape
    vs, us = np.nonzero(depth_m > 0)
    z = depth_m[vs, us]
    x = (us - k[0, 2]) / k[0, 0] * z
    y = (vs - k[1, 2]) / k[1, 1] * z
    pts = np.stack([x, y, z], 1)
    rng = np.random.default_rng(7)
    best, best_n = None, 0
    for _ in range(400):
        s = pts[rng.choice(len(pts), 3, replace=False)]
        n = np.cross(s[1] - s[0], s[2] - s[0])
        if np.linalg.norm(n) < 1e-9:
            continue
        n /= np.linalg.norm(n)
        d = -n @ s[0]
        inl = np.abs(pts @ n + d) < 0.008
        if inl.sum() > best_n:
            best, best_n = inl, inl.sum()
    p = pts[best]
    c = p.mean(0)
    n = np.linalg.svd(p - c, full_matrices=False)[2][2]
    if n @ c > 0:
        n = -n  # towards the camera
    inl = np.abs((pts - c) @ n) < 0.008
    return n, c, us[inl], vs[inl], z[inl]


def tag_image(px_per_cell=60):
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    img = cv2.aruco.generateImageMarker(d, TAG_ID, 8 * px_per_cell)
    return cv2.copyMakeBorder(img, px_per_cell, px_per_cell, px_per_cell, px_per_cell,
                              cv2.BORDER_CONSTANT, value=255), px_per_cell


def place(n, c, us, vs, k, size_m, shape):
    """A tag centre on the table, its axes, and its outer corners in pixels (None if no room)."""
    h, w = shape
    # Printed x along the camera's x projected on the plane, printed y down-the-image on it.
    ex = np.array([1.0, 0.0, 0.0]) - n * n[0]
    ex /= np.linalg.norm(ex)
    ey = np.cross(n, ex)
    if ey[1] < 0:
        ey = -ey
    # Candidates: table pixels from the image's lower middle outwards.
    order = np.argsort(np.hypot(us - w / 2, (vs - 0.7 * h) * 1.5))
    mask = np.zeros(shape, bool)
    mask[vs, us] = True
    for i in order[::37]:
        ray = np.linalg.inv(k) @ np.array([us[i], vs[i], 1.0])
        centre = ray * ((n @ c) / (n @ ray))
        half = 0.5 * size_m * 10 / 8  # the white margin included
        outer = [centre + half * (a * ex + b * ey) for a, b in [(-1, -1), (1, -1), (1, 1), (-1, 1)]]
        px = np.array([(k @ p)[:2] / p[2] for p in outer])
        if (px < 8).any() or (px[:, 0] > w - 9).any() or (px[:, 1] > h - 9).any():
            continue
        # Its whole footprint on seen table.
        poly = np.zeros(shape, np.uint8)
        cv2.fillConvexPoly(poly, np.round(px).astype(np.int32), 1)
        if (mask[poly > 0]).mean() > 0.9:
            return centre, ex, ey, px
    return None


def render(color, k, centre, ex, ey, size_m):
    tag, cell = tag_image()
    side = tag.shape[0]
    half = 0.5 * size_m * 10 / 8
    # Tag image corners (pixel-centre convention) -> image pixels, at 4x.
    s = 4
    ks = k.copy()
    ks[:2] *= s
    ks[0, 2] = k[0, 2] * s + (s - 1) / 2
    ks[1, 2] = k[1, 2] * s + (s - 1) / 2
    src = np.array([[-0.5, -0.5], [side - 0.5, -0.5], [side - 0.5, side - 0.5], [-0.5, side - 0.5]],
                   np.float32)
    world = [centre + half * (a * ex + b * ey) for a, b in [(-1, -1), (1, -1), (1, 1), (-1, 1)]]
    dst = np.array([(ks @ p)[:2] / p[2] for p in world], np.float32)
    hmat = cv2.getPerspectiveTransform(src, dst)
    h, w = color.shape[:2]
    big = cv2.warpPerspective(tag, hmat, (w * s, h * s), flags=cv2.INTER_LINEAR, borderValue=0)
    m = cv2.warpPerspective(np.full_like(tag, 255), hmat, (w * s, h * s), flags=cv2.INTER_LINEAR)
    big = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA).astype(np.float64)
    m = cv2.resize(m, (w, h), interpolation=cv2.INTER_AREA).astype(np.float64) / 255.0
    # Ink and paper under the scene's light: scaled to the table's own brightness range.
    out = color.astype(np.float64)
    ink, paper = 30.0, 225.0
    val = ink + (paper - ink) * big / 255.0
    out = out * (1 - m[..., None]) + val[..., None] * m[..., None]
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def opencv_depths(gray, k, size_m, us, vs):
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    corners, ids, _ = cv2.aruco.ArucoDetector(d, p).detectMarkers(gray)
    if ids is None or TAG_ID not in ids.ravel():
        return None, None
    c = corners[list(ids.ravel()).index(TAG_ID)].reshape(4, 2).astype(np.float64)
    h = size_m / 2
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, c, k, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    rvec, tvec = cv2.solvePnPRefineLM(obj, c, k, None, rvec, tvec)
    r = cv2.Rodrigues(rvec)[0]
    n, t = r[:, 2], tvec.ravel()
    rays = np.linalg.inv(k) @ np.stack([us, vs, np.ones_like(us)]).astype(np.float64)
    return (n @ t) / (n @ rays), float(np.max(np.linalg.norm(c - np.roll(c, 1, 0), axis=1)))


def deskrange_depths(binary, tmp, gray, cam, size_m, us, vs):
    img = tmp / "frame.png"
    cv2.imwrite(str(img), gray)
    prof = tmp / "cam.toml"
    prof.write_text(
        'schema = "deskrange/profile@1"\n[camera]\n'
        f"width_px = {cam['width_px']}\nheight_px = {cam['height_px']}\n"
        f"fx_px = {cam['fx_px']}\nfy_px = {cam['fy_px']}\ncx_px = {cam['cx_px']}\ncy_px = {cam['cy_px']}\n")
    out = tmp / "cell.toml"
    run = subprocess.run([binary, "calibrate", "tag", "--image", str(img), "--profile", str(prof),
                          "--family", "tag36h11", "--size", f"{size_m}m", "--id", str(TAG_ID),
                          "--output", str(out)], capture_output=True, text=True)
    if run.returncode != 0:
        return None, run.stderr.strip().splitlines()[-1]
    dets = [{"bbox_xyxy_px": [float(u) - 1, float(v) - 2, float(u) + 1, float(v)], "support": "desk"}
            for u, v in zip(us, vs)]
    (tmp / "d.jsonl").write_text(json.dumps({"frame": 0, "detections": dets}) + "\n")
    run = subprocess.run([binary, "solve", "--profile", str(out), "--detections", str(tmp / "d.jsonl"),
                          "--output", str(tmp / "r.jsonl")], capture_output=True, text=True)
    if run.returncode != 0:
        return None, run.stderr.strip().splitlines()[-1]
    rows = [json.loads(l) for l in (tmp / "r.jsonl").read_text().splitlines()]
    return np.array([r.get("depth_m") or np.nan for r in rows]), None


def stats(z, truth):
    e = np.abs(z - truth) / truth * 100
    e = e[np.isfinite(e)]
    return round(float(np.median(e)), 3), round(float(np.percentile(e, 95)), 3)


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    binary = args[0]
    root = pathlib.Path(args[1] if len(args) > 1 else "../shared/data/rgbd")
    sizes = [0.10, 0.05]
    if "--sizes" in sys.argv:
        sizes = [float(s) for s in sys.argv[sys.argv.index("--sizes") + 1].split(",")]
    rows = []
    for cam_file in sorted(root.glob("*/*/camera.json")):
        frame = cam_file.parent
        cam = json.loads(cam_file.read_text())
        k = np.array([[cam["fx_px"], 0, cam["cx_px"]], [0, cam["fy_px"], cam["cy_px"]], [0, 0, 1.0]])
        color = cv2.imread(str(frame / "color.png"))
        depth = cv2.imread(str(frame / "depth.png"), cv2.IMREAD_UNCHANGED).astype(np.float64)
        depth_m = depth * cam["depth_unit_m"]
        n, c, us, vs, z = fit_table(depth_m, k)
        sel = np.random.default_rng(1).choice(len(us), min(1500, len(us)), replace=False)
        su, sv, sz = us[sel], vs[sel], z[sel]
        for size_m in sizes:
            spot = place(n, c, us, vs, k, size_m, depth.shape)
            name = f"{frame.parent.name}/{frame.name}"
            if spot is None:
                rows.append({"frame": name, "size_m": size_m, "skipped": "no free table spot"})
                continue
            centre, ex, ey, _ = spot
            gray = cv2.cvtColor(render(color, k, centre, ex, ey, size_m), cv2.COLOR_BGR2GRAY)
            zc, width = opencv_depths(gray, k, size_m, su, sv)
            with tempfile.TemporaryDirectory() as t:
                zd, why = deskrange_depths(binary, pathlib.Path(t), gray, cam, size_m, su, sv)
            row = {"frame": name, "size_m": size_m, "tag_px": None if width is None else round(width, 1)}
            row["opencv"] = None if zc is None else dict(zip(("median_pct", "p95_pct"), stats(zc, sz)))
            row["deskrange"] = why if zd is None else dict(zip(("median_pct", "p95_pct"), stats(zd, sz)))
            rows.append(row)
            print(json.dumps(row), flush=True)
    both = [r for r in rows if isinstance(r.get("opencv"), dict) and isinstance(r.get("deskrange"), dict)]
    summary = {
        "frames": len(rows),
        "found_by_deskrange": sum(isinstance(r.get("deskrange"), dict) for r in rows),
        "found_by_opencv": sum(isinstance(r.get("opencv"), dict) for r in rows),
        "median_of_medians_pct": {
            "deskrange": round(float(np.median([r["deskrange"]["median_pct"] for r in both])), 3) if both else None,
            "opencv": round(float(np.median([r["opencv"]["median_pct"] for r in both])), 3) if both else None,
        },
        "worst_p95_pct": {
            "deskrange": max((r["deskrange"]["p95_pct"] for r in both), default=None),
            "opencv": max((r["opencv"]["p95_pct"] for r in both), default=None),
        },
    }
    print(json.dumps({"summary": summary}))


if __name__ == "__main__":
    main()

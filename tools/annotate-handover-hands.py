#!/usr/bin/env python3
"""Annotate the hands in the real handover recording (tests/data/handover) with MediaPipe Hands.

Semi-automatic: MediaPipe's hand landmarker (mediapipe 0.10.21, the `solutions.hands` graph in
video mode: palm detection, then landmark tracking, up to two hands, default thresholds) runs on
every frame of view1.mp4 and view2.mp4 (decoded with FFmpeg). Each hand found gives its 21
landmarks (pixels), its handedness and its box: the landmarks' extent grown by 10 % of its longer
side on every edge (MediaPipe's own box is the landmarks' extent). The boxes were checked by eye
on the overlays this script writes with --overlays DIR; frames where a hand is in view but
MediaPipe missed it are listed in MISSED below and written with "missed_by_mediapipe": true, so
that the hand-found rate counts them.

Usage (the mediapipe wheel in its own venv):
    python3 tools/annotate-handover-hands.py tests/data/handover [--overlays DIR]
writes hands1.jsonl and hands2.jsonl: one line per frame, {"frame", "hands": [{"handedness",
"bbox_xyxy_px", "landmarks_px", "grasp_point_px"}]} (grasp point: the centroid of the thumb,
index and middle fingertips, landmarks 4, 8 and 12, as deskrange defines it; the files were
written with the thumb–index midpoint first and their grasp points recomputed from their landmarks
when the definition changed).
"""
import argparse
import json
import os
import subprocess
import tempfile

import cv2
import mediapipe as mp
import numpy as np

MISSED = {1: [], 2: []}


def frames(video, tmp):
    out = os.path.join(tmp, os.path.basename(video))
    os.makedirs(out, exist_ok=True)
    subprocess.run(["ffmpeg", "-v", "error", "-i", video, os.path.join(out, "%03d.png")], check=True)
    return [cv2.imread(os.path.join(out, n)) for n in sorted(os.listdir(out))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--overlays")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for view in (1, 2):
            imgs = frames(os.path.join(args.dir, f"view{view}.mp4"), tmp)
            lines = []
            with mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=2,
                                          model_complexity=1) as hands:
                for k, img in enumerate(imgs):
                    h, w = img.shape[:2]
                    res = hands.process(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
                    found = []
                    for lm, hd in zip(res.multi_hand_landmarks or [], res.multi_handedness or []):
                        pts = np.array([[p.x * w, p.y * h] for p in lm.landmark])
                        x0, y0 = pts.min(axis=0)
                        x1, y1 = pts.max(axis=0)
                        g = 0.1 * max(x1 - x0, y1 - y0)
                        box = [max(0.0, x0 - g), max(0.0, y0 - g), min(w, x1 + g), min(h, y1 + g)]
                        found.append({
                            # MediaPipe labels the hand as seen in a mirrored (selfie) image.
                            "handedness": hd.classification[0].label.lower(),
                            "bbox_xyxy_px": [round(float(v), 2) for v in box],
                            "landmarks_px": [[round(float(a), 2), round(float(b), 2)] for a, b in pts],
                            "grasp_point_px": [round(float(v), 2) for v in (pts[4] + pts[8] + pts[12]) / 3],
                        })
                    line = {"frame": k, "hands": found}
                    if k in MISSED[view]:
                        line["missed_by_mediapipe"] = True
                    lines.append(json.dumps(line))
                    if args.overlays:
                        os.makedirs(args.overlays, exist_ok=True)
                        vis = img.copy()
                        for hnd in found:
                            x0, y0, x1, y1 = (int(v) for v in hnd["bbox_xyxy_px"])
                            cv2.rectangle(vis, (x0, y0), (x1, y1), (0, 255, 0), 2)
                            gx, gy = (int(v) for v in hnd["grasp_point_px"])
                            cv2.circle(vis, (gx, gy), 4, (255, 0, 255), -1)
                        cv2.imwrite(os.path.join(args.overlays, f"hands{view}-{k:03d}.jpg"),
                                    cv2.resize(vis, (640, 360)))
            with open(os.path.join(args.dir, f"hands{view}.jsonl"), "w") as f:
                f.write("\n".join(lines) + "\n")
            print(f"view {view}: {len(imgs)} frames,",
                  sum(1 for l in lines if json.loads(l)["hands"]), "with a hand")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""An independent subscriber of deskrange's ROS 2 topics over Zenoh, as a ROS 2 node on
rmw_zenoh_cpp would receive them. It shares no code with the Rust publisher: Zenoh through the
`eclipse-zenoh` package, CDR through `rosbags`' deserializer with vision_msgs 4.x given as
message text (the other types from rosbags' own ROS 2 Humble store), the attachment read as
rmw_zenoh lays it out (int64 sequence, int64 source timestamp ns, LEB128 length 16, 16-byte GID).

One JSON line per Detection3DArray on stdout:
  {"cell", "seq", "stamp_ns", "source_timestamp_ns", "receive_ns", "frame_id", "gid",
   "detections": [{"id", "class_id", "score", "position": [x, y, z], "cov_xyz_diag": [..]}]}
plus one line per latched message ({"camera_info": ..} / {"tf_static": ..}), a {"liveliness": [..]}
line with the rmw_zenoh tokens found, and, with --frames, a final {"summary": ..} line; the exit
status is 1 when --frames is given and a cell did not get frames 1..N in order (sequence numbers
consecutive from 1, stamps increasing), or a token is missing.

Usage:
  zenoh_sub.py [--connect tcp/127.0.0.1:7447] [--domain 0] [--cell NAME ...] [--frames N]
               [--timeout S] [--late]
  (no --connect: peer mode, multicast scouting)
"""

import argparse
import json
import struct
import sys
import threading
import time

import zenoh
import zenoh.ext
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

VISION_MSGS = {  # vision_msgs 4.x (Humble, Jazzy), without comments
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose":
        "ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n",
    "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size\n",
    "vision_msgs/msg/Detection3D":
        "std_msgs/Header header\nObjectHypothesisWithPose[] results\nBoundingBox3D bbox\nstring id\n",
    "vision_msgs/msg/Detection3DArray": "std_msgs/Header header\nDetection3D[] detections\n",
}
DETECTIONS = "vision_msgs/msg/Detection3DArray"


def typestore():
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for name, text in VISION_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def attachment(raw: bytes):
    """(sequence, source timestamp ns, gid hex) of an rmw_zenoh attachment."""
    if len(raw) != 33 or raw[16] != 16:
        raise ValueError(f"not an rmw_zenoh attachment: {raw.hex()}")
    seq, stamp = struct.unpack_from("<qq", raw, 0)
    return seq, stamp, raw[17:].hex()


def cell_of(key: str, domain: int) -> str:
    """`<domain>/<cell>/detections/<type>/<hash>` -> cell."""
    parts = key.split("/")
    return "/".join(parts[1:-3])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--cell", action="append", default=[])
    ap.add_argument("--frames", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--late", action="store_true",
                    help="also read the latched topics from the publishers' caches")
    args = ap.parse_args()

    conf = zenoh.Config()
    if args.connect:
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps(args.connect))
    else:
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "true")
    store = typestore()
    lock = threading.Lock()
    got = {}  # cell -> list of (seq, stamp_ns)
    latched = []
    out = sys.stdout

    def emit(obj):
        with lock:
            out.write(json.dumps(obj) + "\n")
            out.flush()

    def on_detections(sample):
        receive_ns = time.time_ns()
        key = str(sample.key_expr)
        seq, src_ns, gid = attachment(bytes(sample.attachment.to_bytes()))
        msg = store.deserialize_cdr(bytes(sample.payload.to_bytes()), DETECTIONS)
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        dets = []
        for d in msg.detections:
            r = d.results[0]
            p = r.pose.pose.position
            cov = r.pose.covariance
            dets.append({"id": d.id, "class_id": r.hypothesis.class_id, "score": r.hypothesis.score,
                         "position": [p.x, p.y, p.z],
                         "cov_xyz_diag": [float(cov[0]), float(cov[7]), float(cov[14])]})
        cell = cell_of(key, args.domain)
        with lock:
            got.setdefault(cell, []).append((seq, stamp_ns))
        emit({"cell": cell, "key": key, "seq": seq, "stamp_ns": stamp_ns,
              "source_timestamp_ns": src_ns, "receive_ns": receive_ns, "frame_id": msg.header.frame_id, "gid": gid,
              "detections": dets})

    def on_latched(sample):
        key = str(sample.key_expr)
        seq, src_ns, gid = attachment(bytes(sample.attachment.to_bytes()))
        data = bytes(sample.payload.to_bytes())
        if "CameraInfo_" in key:
            m = store.deserialize_cdr(data, "sensor_msgs/msg/CameraInfo")
            body = {"camera_info": {"key": key, "seq": seq, "gid": gid,
                                    "stamp_ns": m.header.stamp.sec * 1_000_000_000
                                    + m.header.stamp.nanosec,
                                    "frame_id": m.header.frame_id, "width": m.width, "height": m.height,
                                    "k": [float(v) for v in m.k], "d": [float(v) for v in m.d],
                                    "distortion_model": m.distortion_model}}
        else:
            m = store.deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
            body = {"tf_static": {"key": key, "seq": seq, "gid": gid, "transforms": [
                {"parent": t.header.frame_id,
                 "stamp_ns": t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec,
                 "child": t.child_frame_id,
                 "translation": [t.transform.translation.x, t.transform.translation.y,
                                 t.transform.translation.z],
                 "rotation": [t.transform.rotation.x, t.transform.rotation.y,
                              t.transform.rotation.z, t.transform.rotation.w]}
                for t in m.transforms]}}
        with lock:
            latched.append(body)
        emit(body)

    with zenoh.open(conf) as session:
        cells = args.cell or ["*"]
        subs = [session.declare_subscriber(f"{args.domain}/{c}/detections/**", on_detections)
                for c in cells]
        if args.late:
            hist = zenoh.ext.HistoryConfig(detect_late_publishers=True)
            for c in cells:
                subs.append(zenoh.ext.declare_advanced_subscriber(
                    session, f"{args.domain}/{c}/camera_info/**", on_latched, history=hist))
            subs.append(zenoh.ext.declare_advanced_subscriber(
                session, f"{args.domain}/tf_static/**", on_latched, history=hist))
        emit({"ready": True})

        def tokens():
            keys = []
            for reply in session.liveliness().get(f"@ros2_lv/{args.domain}/**", timeout=2.0):
                if reply.ok is not None:
                    keys.append(str(reply.ok.key_expr))
            return sorted(keys)

        deadline = time.monotonic() + args.timeout
        seen_tokens = []
        while time.monotonic() < deadline:
            time.sleep(0.2)
            if not seen_tokens and args.cell:
                found = tokens()
                if all(any(f"/MP/%/%/" in k and f"%{c}%detections/" in k for k in found)
                       for c in args.cell):
                    seen_tokens = found
                    emit({"liveliness": found})
            if args.frames and args.cell:
                with lock:
                    done = all(len(got.get(c, [])) >= args.frames for c in args.cell)
                if done and seen_tokens:
                    break
        if not seen_tokens:
            seen_tokens = tokens()
            emit({"liveliness": seen_tokens})

    if not args.frames:
        return 0
    ok = True
    summary = {}
    for c in args.cell:
        rows = got.get(c, [])
        seqs = [s for s, _ in rows]
        stamps = [t for _, t in rows]
        in_order = seqs == list(range(1, args.frames + 1)) and all(
            a < b for a, b in zip(stamps, stamps[1:]))
        node = any(f"/NN/%/%/" in k for k in seen_tokens)
        summary[c] = {"frames": len(rows), "in_order": in_order}
        ok &= in_order and node
    emit({"summary": summary, "latched": len(latched), "tokens": len(seen_tokens), "ok": ok})
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

"""An independent DDS subscriber for the zenoh-bridge-ros2dds check (tools/bridge_check.sh): Eclipse
Cyclone DDS's Python binding (`pip install cyclonedds==11.0.1`), no ROS, no Zenoh, no code of
deskrange's. It reads `rt/<cell>/detections` as a DDS-based ROS 2 node sees it, with
vision_msgs/msg/Detection3DArray declared here from its .msg definitions (vision_msgs 4.x), and
announces itself on `ros_discovery_info` as rclpy does for a node (the bridge routes a topic to
DDS only for a ROS node's reader). It prints one JSON line per message; with --compare RESULTS it
then checks every message against deskrange's results JSONL (same frame by capture time, same
track ids, positions) and prints a summary line.

Usage: dds_sub.py CELL COUNT TIMEOUT_S [--compare RESULTS.jsonl]"""
import json
import sys
import time
from dataclasses import dataclass

from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float64, int32, sequence, uint8, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.core import Qos, Policy
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64
    y: float64
    z: float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose
    covariance: array[float64, 36]


@dataclass
class ObjectHypothesis(IdlStruct, typename="vision_msgs::msg::dds_::ObjectHypothesis_"):
    class_id: str
    score: float64


@dataclass
class ObjectHypothesisWithPose(IdlStruct, typename="vision_msgs::msg::dds_::ObjectHypothesisWithPose_"):
    hypothesis: ObjectHypothesis
    pose: PoseWithCovariance


@dataclass
class BoundingBox3D(IdlStruct, typename="vision_msgs::msg::dds_::BoundingBox3D_"):
    center: Pose
    size: Vector3


@dataclass
class Detection3D(IdlStruct, typename="vision_msgs::msg::dds_::Detection3D_"):
    header: Header
    results: sequence[ObjectHypothesisWithPose]
    bbox: BoundingBox3D
    id: str


@dataclass
class Detection3DArray(IdlStruct, typename="vision_msgs::msg::dds_::Detection3DArray_"):
    header: Header
    detections: sequence[Detection3D]


@dataclass
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: array[uint8, 16]


@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: str
    node_name: str
    reader_gid_seq: sequence[Gid]
    writer_gid_seq: sequence[Gid]


@dataclass
class ParticipantEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
    gid: Gid
    node_entities_info_seq: sequence[NodeEntitiesInfo]


def announce_node(dp, reader):
    """What rclpy does for a node with one subscription: its entities on `ros_discovery_info`
    (rmw_dds_common, Iron and later: 16-byte GIDs), which is how a bridge tells a ROS 2 node's
    reader from a bare DDS one."""
    topic = Topic(dp, "ros_discovery_info", ParticipantEntitiesInfo)
    qos = Qos(Policy.Reliability.Reliable(0), Policy.Durability.TransientLocal,
              Policy.History.KeepLast(1))
    writer = DataWriter(dp, topic, qos=qos)
    gid = lambda e: Gid(list(e.guid.bytes))
    writer.write(ParticipantEntitiesInfo(gid(dp), [
        NodeEntitiesInfo("/", "dds_sub", [gid(reader)], [])]))
    return writer


def compare(results_path, msgs):
    """Every message against deskrange's results: the summary, or an AssertionError."""
    frames = {}
    with open(results_path) as f:
        for line in f:
            r = json.loads(line)
            frames.setdefault(round(r["capture_time_unix_s"], 6), []).append(r)
    matched, empty, worst = 0, 0, 0.0
    for m in msgs:
        rows = frames.get(round(m["stamp"], 6))
        if rows is None:
            # A frame without detections writes no result line: its array must be empty.
            assert m["detections"] == [], m
            empty += 1
            continue
        assert m["frame_id"] == "deskrange_world", m["frame_id"]
        assert len(m["detections"]) == len(rows), (m, rows)
        for d in m["detections"]:
            r = next(r for r in rows if str(r["track_id"]) == d["id"])
            worst = max(worst, *(abs(a - b) for a, b in zip(d["position"], r["point_in_world_m"])))
        matched += 1
    stamps = [m["stamp"] for m in msgs]
    assert stamps == sorted(stamps), "out of order"
    return {"dds_messages": len(msgs), "matched_frames": matched, "empty_arrays": empty,
            "frames_with_results": len(frames), "worst_position_difference_m": worst}


def main():
    cell, count, timeout = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    results = sys.argv[5] if len(sys.argv) > 5 and sys.argv[4] == "--compare" else None
    msgs = []
    dp = DomainParticipant(0)
    topic = Topic(dp, f"rt/{cell}/detections", Detection3DArray)
    qos = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1000))
    reader = DataReader(dp, topic, qos=qos)
    _announcer = announce_node(dp, reader)
    print(json.dumps({"ready": True}), flush=True)
    got, deadline = 0, time.time() + timeout
    while got < count and time.time() < deadline:
        for m in reader.take(N=100):
            got += 1
            msgs.append({
                "stamp": m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                "frame_id": m.header.frame_id,
                "detections": [{
                    "id": d.id,
                    "class_id": d.results[0].hypothesis.class_id if d.results else None,
                    "score": d.results[0].hypothesis.score if d.results else None,
                    "position": [d.results[0].pose.pose.position.x, d.results[0].pose.pose.position.y,
                                 d.results[0].pose.pose.position.z] if d.results else None,
                } for d in m.detections],
            })
            print(json.dumps(msgs[-1]), flush=True)
        time.sleep(0.01)
    print(json.dumps({"received": got}), flush=True)
    if results is not None:
        # Let the publisher finish writing its results first.
        time.sleep(2.0)
        print(json.dumps(compare(results, msgs)), flush=True)


main()

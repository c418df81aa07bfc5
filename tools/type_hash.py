#!/usr/bin/env python3
"""RIHS01 type hashes (REP 2011/2016) of the ROS 2 messages deskrange publishes, computed as
rosidl_generator_type_description.calculate_type_hash does: the full type description (the type,
then every type it refers to, sorted by name; field default values left out) dumped by Python's
json with separators (', ', ': ') and hashed with SHA-256.

The message definitions are written out below (ROS 2 Jazzy's .msg files, vision_msgs 4.1); the
script first checks its implementation against hashes that ROS 2 Jazzy publishes on the wire
(std_msgs/String in rmw_zenoh's design.md; the others as ROS 2 Jazzy's share/*/msg/*.json
carry them), then prints the hashes of deskrange's types.

Usage: python3 tools/type_hash.py            (exit status 1 when a known hash does not match)
"""

import hashlib
import json
import sys

PRIMITIVE = {"bool": 15, "byte": 16, "char": 3, "int8": 2, "uint8": 3, "int16": 4, "uint16": 5,
             "int32": 6, "uint32": 7, "int64": 8, "uint64": 9, "float32": 10, "float64": 11,
             "string": 17, "wstring": 18}
NESTED = 1
ARRAY, UNBOUNDED = 48, 144  # added to the element's id (rosidl FieldType.msg)

# pkg/msg/Name -> its fields ("type name" lines; constants and defaults left out).
MSGS = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "std_msgs/msg/String": "string data",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/msg/PointStamped": "std_msgs/Header header\nPoint point",
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/msg/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/msg/Pose": "Point position\nQuaternion orientation",
    "geometry_msgs/msg/PoseStamped": "std_msgs/Header header\nPose pose",
    "geometry_msgs/msg/PoseWithCovariance": "Pose pose\nfloat64[36] covariance",
    "geometry_msgs/msg/Twist": "Vector3 linear\nVector3 angular",
    "geometry_msgs/msg/TwistStamped": "std_msgs/Header header\nTwist twist",
    "geometry_msgs/msg/TwistWithCovariance": "Twist twist\nfloat64[36] covariance",
    "geometry_msgs/msg/Transform": "Vector3 translation\nQuaternion rotation",
    "geometry_msgs/msg/TransformStamped":
        "std_msgs/Header header\nstring child_frame_id\nTransform transform",
    "nav_msgs/msg/Odometry": "std_msgs/Header header\nstring child_frame_id\n"
                             "geometry_msgs/PoseWithCovariance pose\n"
                             "geometry_msgs/TwistWithCovariance twist",
    "sensor_msgs/msg/Imu": "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n"
                           "float64[9] orientation_covariance\n"
                           "geometry_msgs/Vector3 angular_velocity\n"
                           "float64[9] angular_velocity_covariance\n"
                           "geometry_msgs/Vector3 linear_acceleration\n"
                           "float64[9] linear_acceleration_covariance",
    "sensor_msgs/msg/RegionOfInterest":
        "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify",
    "sensor_msgs/msg/CameraInfo": "std_msgs/Header header\nuint32 height\nuint32 width\n"
                                  "string distortion_model\nfloat64[] d\nfloat64[9] k\n"
                                  "float64[9] r\nfloat64[12] p\nuint32 binning_x\n"
                                  "uint32 binning_y\nRegionOfInterest roi",
    "sensor_msgs/msg/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data",
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms",
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score",
    "vision_msgs/msg/ObjectHypothesisWithPose":
        "ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose",
    "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size",
    "vision_msgs/msg/Detection3D": "std_msgs/Header header\nObjectHypothesisWithPose[] results\n"
                                   "BoundingBox3D bbox\nstring id",
    "vision_msgs/msg/Detection3DArray": "std_msgs/Header header\nDetection3D[] detections",
}

# Hashes ROS 2 Jazzy itself uses. std_msgs/String: rmw_zenoh's docs/design.md key expression
# example. The others: the values of ROS 2 Jazzy's generated share/<pkg>/msg/<Name>.json as quoted
# by two independent projects (ZettaScaleLabs/ros-z's hash_regression.rs, "verified against
# rmw_zenoh_cpp interop"; and a captured static_transform_publisher token for TFMessage).
KNOWN = {
    "std_msgs/msg/String": "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "std_msgs/msg/Header": "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
    "builtin_interfaces/msg/Time":
        "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
    "geometry_msgs/msg/TwistStamped":
        "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
    "geometry_msgs/msg/PoseStamped":
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "sensor_msgs/msg/Imu": "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
    "nav_msgs/msg/Odometry":
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "sensor_msgs/msg/CameraInfo":
        "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275",
    "sensor_msgs/msg/CompressedImage":
        "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a",
    "tf2_msgs/msg/TFMessage":
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
}


def field_type(spec, package):
    base, _, rest = spec.partition("[")
    nested = ""
    if base in PRIMITIVE:
        type_id = PRIMITIVE[base]
    else:
        type_id = NESTED
        if "/" in base:
            pkg, name = base.split("/")
            nested = f"{pkg}/msg/{name}"
        else:
            nested = f"{package}/msg/{base}"
    capacity = 0
    if rest:
        size = rest.rstrip("]")
        if size == "":
            type_id += UNBOUNDED
        else:
            type_id, capacity = type_id + ARRAY, int(size)
    return {"type_id": type_id, "capacity": capacity, "string_capacity": 0,
            "nested_type_name": nested}


def individual(type_name):
    package = type_name.split("/")[0]
    fields = []
    for line in MSGS[type_name].splitlines():
        spec, name = line.split()
        fields.append({"name": name, "type": field_type(spec, package)})
    return {"type_name": type_name, "fields": fields}


def full(type_name):
    top = individual(type_name)
    refs, queue = {}, [f["type"]["nested_type_name"] for f in top["fields"]]
    while queue:
        name = queue.pop()
        if not name or name in refs:
            continue
        refs[name] = individual(name)
        queue.extend(f["type"]["nested_type_name"] for f in refs[name]["fields"])
    return {"type_description": top,
            "referenced_type_descriptions": [refs[n] for n in sorted(refs)]}


def rihs01(type_name):
    text = json.dumps(full(type_name), skipkeys=False, ensure_ascii=True, check_circular=True,
                      allow_nan=False, indent=None, separators=(", ", ": "), sort_keys=False)
    return "RIHS01_" + hashlib.sha256(text.encode("utf-8")).hexdigest()


def main():
    bad = 0
    for name, want in KNOWN.items():
        got = rihs01(name)
        print(f"{'ok ' if got == want else 'BAD'} {name} {got}")
        bad += got != want
    for name in ("vision_msgs/msg/Detection3DArray", "sensor_msgs/msg/CameraInfo",
                 "tf2_msgs/msg/TFMessage", "geometry_msgs/msg/PointStamped",
                 "sensor_msgs/msg/CompressedImage"):
        print(f"deskrange {name} {rihs01(name)}")
    if "--json" in sys.argv:
        print(json.dumps(full("vision_msgs/msg/Detection3DArray"), separators=(", ", ": ")))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

"""An MCAP reader that shares no code with deskrange's writer: the `mcap` Python package and
`mcap-ros2-support`, which decode every message from the schema text stored in the file.

Usage: read_mcap.py FILE [--no-summary]

Prints one JSON object per message (topic, log/publish time in ns, the decoded fields the tests
check) and, last, {"summary": ...} with the profile, the channels and whether the file had a
summary. With --no-summary the file is read front to back without its index (what a reader does
with a recording that was cut off), stopping quietly at the first incomplete record.
"""

import json
import sys

from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory


def jpeg_size(data):
    """(width, height) from a JPEG's start-of-frame marker; None when it is not a JPEG."""
    if data[:2] != b"\xff\xd8":
        return None
    i = 2
    while i + 9 < len(data):
        if data[i] != 0xFF:
            return None
        marker, length = data[i + 1], int.from_bytes(data[i + 2 : i + 4], "big")
        if marker in (0xC0, 0xC1, 0xC2):
            h = int.from_bytes(data[i + 5 : i + 7], "big")
            w = int.from_bytes(data[i + 7 : i + 9], "big")
            return [w, h]
        i += 2 + length
    return None


def message_fields(schema_name, m):
    if schema_name == "sensor_msgs/msg/CompressedImage":
        data = bytes(m.data)
        return {
            "stamp": [m.header.stamp.sec, m.header.stamp.nanosec],
            "frame_id": m.header.frame_id,
            "format": m.format,
            "bytes": len(data),
            "jpeg_size": jpeg_size(data),
        }
    if schema_name == "vision_msgs/msg/Detection3DArray":
        return {
            "stamp": [m.header.stamp.sec, m.header.stamp.nanosec],
            "frame_id": m.header.frame_id,
            "detections": [
                {
                    "id": d.id,
                    "class_id": d.results[0].hypothesis.class_id,
                    "score": d.results[0].hypothesis.score,
                    "position": [
                        d.results[0].pose.pose.position.x,
                        d.results[0].pose.pose.position.y,
                        d.results[0].pose.pose.position.z,
                    ],
                    "orientation_w": d.results[0].pose.pose.orientation.w,
                    "hypotheses": [
                        {
                            "class_id": r.hypothesis.class_id,
                            "score": r.hypothesis.score,
                            "position": [
                                r.pose.pose.position.x,
                                r.pose.pose.position.y,
                                r.pose.pose.position.z,
                            ],
                        }
                        for r in d.results
                    ],
                    "covariance": list(d.results[0].pose.covariance),
                    "bbox_center": [
                        d.bbox.center.position.x,
                        d.bbox.center.position.y,
                        d.bbox.center.position.z,
                    ],
                }
                for d in m.detections
            ],
        }
    if schema_name == "geometry_msgs/msg/PointStamped":
        return {
            "stamp": [m.header.stamp.sec, m.header.stamp.nanosec],
            "frame_id": m.header.frame_id,
            "point": [m.point.x, m.point.y, m.point.z],
        }
    if schema_name == "sensor_msgs/msg/CameraInfo":
        return {
            "frame_id": m.header.frame_id,
            "width": m.width,
            "height": m.height,
            "distortion_model": m.distortion_model,
            "d": list(m.d),
            "k": list(m.k),
            "p": list(m.p),
        }
    if schema_name == "tf2_msgs/msg/TFMessage":
        t = m.transforms[0]
        return {
            "parent": t.header.frame_id,
            "child": t.child_frame_id,
            "translation": [
                t.transform.translation.x,
                t.transform.translation.y,
                t.transform.translation.z,
            ],
            "rotation": [
                t.transform.rotation.x,
                t.transform.rotation.y,
                t.transform.rotation.z,
                t.transform.rotation.w,
            ],
        }
    return {}


def main():
    path = sys.argv[1]
    linear = "--no-summary" in sys.argv[2:]
    with open(path, "rb") as f:
        # The header from a reader of its own: a non-seeking reader's stream moves on.
        header = NonSeekingReader(f).get_header()
        f.seek(0)
        if linear:
            reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        else:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
        count = 0
        try:
            # In file order: a cut-off file is read up to where it ends (sorting by log time
            # would read it all first).
            for schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=not linear
            ):
                count += 1
                out = {
                    "topic": channel.topic,
                    "schema": schema.name,
                    "encoding": schema.encoding,
                    "message_encoding": channel.message_encoding,
                    "log_time": message.log_time,
                    "publish_time": message.publish_time,
                }
                out.update(message_fields(schema.name, decoded))
                print(json.dumps(out))
        except Exception as e:  # a recording cut off mid-record ends here
            if not linear:
                raise
            print(json.dumps({"stopped": type(e).__name__}))
        summary = None if linear else reader.get_summary()
        print(
            json.dumps(
                {
                    "summary": {
                        "profile": header.profile,
                        "library": header.library,
                        "messages": count,
                        "has_summary": summary is not None,
                        "channels": sorted(c.topic for c in summary.channels.values())
                        if summary
                        else [],
                    }
                }
            )
        )


if __name__ == "__main__":
    main()

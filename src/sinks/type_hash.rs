//! The ROS 2 type hashes (REP 2011 `RIHS01_`) of the messages deskrange publishes, as ROS 2 from
//! Iron on computes them (rosidl_generator_type_description): the SHA-256 of the JSON of the full
//! type description (the type's fields, then every type it uses sorted by name; field default
//! values left out) written as Python's `json.dumps(..., separators=(', ', ': '))` writes it.
//! rmw_zenoh puts them in key expressions and liveliness tokens; ROS 2 Humble has none and puts
//! `TypeHashNotSupported` there instead.
//!
//! The tests recompute every hash here from the message definitions, and check the
//! implementation against hashes ROS 2 Jazzy itself publishes.

/// A ROS 2 message type as rmw_zenoh names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RosType {
    /// `pkg/msg/Name`.
    pub type_name: &'static str,
    /// `pkg::msg::dds_::Name_` (keys and tokens).
    pub dds_type_name: &'static str,
    /// `RIHS01_<sha256 hex>` (Iron and later).
    pub type_hash: &'static str,
}

/// `vision_msgs/msg/Detection3DArray` (vision_msgs 4.x: Humble, Jazzy).
pub const DETECTION_3D_ARRAY: RosType = RosType {
    type_name: "vision_msgs/msg/Detection3DArray",
    dds_type_name: "vision_msgs::msg::dds_::Detection3DArray_",
    type_hash: "RIHS01_793f5eab9595ac1c0da07873cc859db42eae51f0ee76056db8562515d830e018",
};

/// `sensor_msgs/msg/CameraInfo`.
pub const CAMERA_INFO: RosType = RosType {
    type_name: "sensor_msgs/msg/CameraInfo",
    dds_type_name: "sensor_msgs::msg::dds_::CameraInfo_",
    type_hash: "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275",
};

/// `geometry_msgs/msg/PointStamped` (`/<cell>/motion_end`).
pub const POINT_STAMPED: RosType = RosType {
    type_name: "geometry_msgs/msg/PointStamped",
    dds_type_name: "geometry_msgs::msg::dds_::PointStamped_",
    type_hash: "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
};

/// `sensor_msgs/msg/CompressedImage` (`/<cell>/image_raw/compressed`, with `--zenoh-images`).
pub const COMPRESSED_IMAGE: RosType = RosType {
    type_name: "sensor_msgs/msg/CompressedImage",
    dds_type_name: "sensor_msgs::msg::dds_::CompressedImage_",
    type_hash: "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a",
};

/// `tf2_msgs/msg/TFMessage`.
pub const TF_MESSAGE: RosType = RosType {
    type_name: "tf2_msgs/msg/TFMessage",
    dds_type_name: "tf2_msgs::msg::dds_::TFMessage_",
    type_hash: "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
};

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]
    use super::*;
    use sha2::Digest as _;
    use std::collections::BTreeMap;

    /// `pkg/msg/Name` → its fields, one `type name` per line (ROS 2 Jazzy's .msg files and
    /// vision_msgs 4.1, constants and defaults left out — the hash does not see them).
    const MSGS: &[(&str, &str)] = &[
        ("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec"),
        (
            "std_msgs/msg/Header",
            "builtin_interfaces/Time stamp\nstring frame_id",
        ),
        ("std_msgs/msg/String", "string data"),
        ("geometry_msgs/msg/Point", "float64 x\nfloat64 y\nfloat64 z"),
        (
            "geometry_msgs/msg/PointStamped",
            "std_msgs/Header header\nPoint point",
        ),
        (
            "geometry_msgs/msg/Vector3",
            "float64 x\nfloat64 y\nfloat64 z",
        ),
        (
            "geometry_msgs/msg/Quaternion",
            "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
        ),
        (
            "geometry_msgs/msg/Pose",
            "Point position\nQuaternion orientation",
        ),
        (
            "geometry_msgs/msg/PoseStamped",
            "std_msgs/Header header\nPose pose",
        ),
        (
            "geometry_msgs/msg/PoseWithCovariance",
            "Pose pose\nfloat64[36] covariance",
        ),
        ("geometry_msgs/msg/Twist", "Vector3 linear\nVector3 angular"),
        (
            "geometry_msgs/msg/TwistStamped",
            "std_msgs/Header header\nTwist twist",
        ),
        (
            "geometry_msgs/msg/TwistWithCovariance",
            "Twist twist\nfloat64[36] covariance",
        ),
        (
            "geometry_msgs/msg/Transform",
            "Vector3 translation\nQuaternion rotation",
        ),
        (
            "geometry_msgs/msg/TransformStamped",
            "std_msgs/Header header\nstring child_frame_id\nTransform transform",
        ),
        (
            "nav_msgs/msg/Odometry",
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
             geometry_msgs/TwistWithCovariance twist",
        ),
        (
            "sensor_msgs/msg/Imu",
            "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n\
             float64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\n\
             float64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\n\
             float64[9] linear_acceleration_covariance",
        ),
        (
            "sensor_msgs/msg/RegionOfInterest",
            "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify",
        ),
        (
            "sensor_msgs/msg/CameraInfo",
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n\
             float64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\n\
             uint32 binning_y\nRegionOfInterest roi",
        ),
        (
            "sensor_msgs/msg/CompressedImage",
            "std_msgs/Header header\nstring format\nuint8[] data",
        ),
        (
            "tf2_msgs/msg/TFMessage",
            "geometry_msgs/TransformStamped[] transforms",
        ),
        (
            "vision_msgs/msg/ObjectHypothesis",
            "string class_id\nfloat64 score",
        ),
        (
            "vision_msgs/msg/ObjectHypothesisWithPose",
            "ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose",
        ),
        (
            "vision_msgs/msg/BoundingBox3D",
            "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size",
        ),
        (
            "vision_msgs/msg/Detection3D",
            "std_msgs/Header header\nObjectHypothesisWithPose[] results\nBoundingBox3D bbox\n\
             string id",
        ),
        (
            "vision_msgs/msg/Detection3DArray",
            "std_msgs/Header header\nDetection3D[] detections",
        ),
    ];

    /// (type_id, capacity, nested type name) of a field type (rosidl FieldType.msg ids: the
    /// element's, +48 for a fixed array, +144 for an unbounded sequence).
    fn field_type(spec: &str, package: &str) -> (u32, u32, String) {
        let (base, suffix) = spec.split_once('[').unwrap_or((spec, ""));
        let primitive = match base {
            "bool" => Some(15),
            "int8" => Some(2),
            "uint8" => Some(3),
            "int32" => Some(6),
            "uint32" => Some(7),
            "float32" => Some(10),
            "float64" => Some(11),
            "string" => Some(17),
            _ => None,
        };
        let (mut id, nested) = match primitive {
            Some(id) => (id, String::new()),
            None => match base.split_once('/') {
                Some((pkg, name)) => (1, format!("{pkg}/msg/{name}")),
                None => (1, format!("{package}/msg/{base}")),
            },
        };
        let mut capacity = 0;
        if let Some(size) = suffix.strip_suffix(']') {
            if size.is_empty() {
                id += 144;
            } else {
                id += 48;
                capacity = size.parse().unwrap();
            }
        }
        (id, capacity, nested)
    }

    /// One type's JSON (`{"type_name": .., "fields": [..]}`) and the types it names.
    fn individual(type_name: &str) -> (String, Vec<String>) {
        let text = MSGS
            .iter()
            .find(|(n, _)| *n == type_name)
            .unwrap_or_else(|| panic!("no definition of {type_name}"))
            .1;
        let package = type_name.split('/').next().unwrap();
        let mut fields = Vec::new();
        let mut nested_names = Vec::new();
        for line in text.lines() {
            let (spec, name) = line.trim().split_once(' ').unwrap();
            let (id, capacity, nested) = field_type(spec, package);
            fields.push(format!(
                "{{\"name\": \"{name}\", \"type\": {{\"type_id\": {id}, \"capacity\": {capacity}, \
                 \"string_capacity\": 0, \"nested_type_name\": \"{nested}\"}}}}"
            ));
            if !nested.is_empty() {
                nested_names.push(nested);
            }
        }
        (
            format!(
                "{{\"type_name\": \"{type_name}\", \"fields\": [{}]}}",
                fields.join(", ")
            ),
            nested_names,
        )
    }

    fn rihs01(type_name: &str) -> String {
        let (top, mut queue) = individual(type_name);
        let mut referenced = BTreeMap::new();
        while let Some(name) = queue.pop() {
            if referenced.contains_key(&name) {
                continue;
            }
            let (json, more) = individual(&name);
            referenced.insert(name, json);
            queue.extend(more);
        }
        let refs: Vec<&String> = referenced.values().collect();
        let refs: Vec<&str> = refs.iter().map(|s| s.as_str()).collect();
        let json = format!(
            "{{\"type_description\": {top}, \"referenced_type_descriptions\": [{}]}}",
            refs.join(", ")
        );
        let digest = sha2::Sha256::digest(json.as_bytes());
        let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        format!("RIHS01_{hex}")
    }

    /// Hashes ROS 2 Jazzy uses: std_msgs/String from rmw_zenoh's docs/design.md; the others the
    /// values of Jazzy's generated `share/<pkg>/msg/<Name>.json` as two independent projects
    /// quote them (ZettaScaleLabs/ros-z's hash regression tests, verified against rmw_zenoh_cpp;
    /// the TFMessage one in a token captured from tf2_ros's static_transform_publisher).
    #[test]
    fn the_implementation_gives_jazzys_own_hashes() {
        for (name, want) in [
            (
                "std_msgs/msg/String",
                "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
            ),
            (
                "std_msgs/msg/Header",
                "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
            ),
            (
                "geometry_msgs/msg/TwistStamped",
                "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
            ),
            (
                "geometry_msgs/msg/PoseStamped",
                "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
            ),
            (
                "sensor_msgs/msg/Imu",
                "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
            ),
            (
                "nav_msgs/msg/Odometry",
                "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
            ),
            // Jazzy's installed `CompressedImage.json`, as ROS client libraries in four
            // languages quote it.
            (
                "sensor_msgs/msg/CompressedImage",
                "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a",
            ),
        ] {
            assert_eq!(rihs01(name), want, "{name}");
        }
    }

    #[test]
    fn deskranges_types_have_these_hashes() {
        for t in [
            DETECTION_3D_ARRAY,
            CAMERA_INFO,
            TF_MESSAGE,
            POINT_STAMPED,
            COMPRESSED_IMAGE,
        ] {
            assert_eq!(rihs01(t.type_name), t.type_hash, "{}", t.type_name);
            let (pkg, name) = t.type_name.split_once("/msg/").unwrap();
            assert_eq!(t.dds_type_name, format!("{pkg}::msg::dds_::{name}_"));
        }
        // Any change to a field changes the hash (the test can fail).
        assert_ne!(
            rihs01("geometry_msgs/msg/Point"),
            rihs01("geometry_msgs/msg/Quaternion")
        );
    }
}

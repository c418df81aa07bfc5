#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

use super::*;
use crate::sinks::ros2::{self as msg, RosMessage as _};

fn pose(yaw_deg: f64, t: [f64; 3]) -> RigidTransform {
    let (s, c) = yaw_deg.to_radians().sin_cos();
    RigidTransform {
        rotation: [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
        translation_m: t,
    }
}

fn close(a: &RigidTransform, b: &RigidTransform) -> bool {
    let (m, deg) = difference(a, b);
    m < 1e-9 && deg < 1e-6
}

#[test]
fn a_lookup_composes_the_chain_and_interpolates_the_moving_edge() {
    let mut tree = TfTree::default();
    let fixed = pose(90.0, [0.0, 0.0, 0.3]);
    tree.insert("base_link", "link1", 0.0, fixed, true);
    tree.insert("link1", "tool0", 10.0, pose(0.0, [0.1, 0.0, 0.0]), false);
    tree.insert("link1", "tool0", 11.0, pose(40.0, [0.3, 0.2, 0.0]), false);
    tree.insert("world", "base_link", 0.0, pose(0.0, [1.0, 0.0, 0.0]), true);
    // Half way: 20°, (0.2, 0.1, 0), then the fixed edge above it.
    let want = fixed.compose(&pose(20.0, [0.2, 0.1, 0.0]));
    assert!(close(
        &tree.lookup("base_link", "tool0", 10.5).unwrap(),
        &want
    ));
    // Up one more edge and back: the same.
    let world = tree.lookup("world", "tool0", 10.5).unwrap();
    let base = tree.lookup("world", "base_link", 10.5).unwrap();
    assert!(close(&base.inverse().compose(&world), &want));
    // The other way round: the inverse.
    assert!(close(
        &tree.lookup("tool0", "base_link", 10.5).unwrap(),
        &want.inverse()
    ));
    // Outside the samples by more than the slack, an unknown frame, two trees.
    assert!(matches!(
        tree.lookup("base_link", "tool0", 12.0),
        Err(TfError::Extrapolation { .. })
    ));
    assert!(close(
        &tree.lookup("base_link", "tool0", 11.05).unwrap(),
        &fixed.compose(&pose(40.0, [0.3, 0.2, 0.0]))
    ));
    assert_eq!(
        tree.lookup("base_link", "camera", 10.5),
        Err(TfError::UnknownFrame("camera".to_owned()))
    );
    tree.insert("map", "odom", 0.0, RigidTransform::IDENTITY, true);
    assert!(matches!(
        tree.lookup("odom", "tool0", 10.5),
        Err(TfError::NotConnected(..))
    ));
    // Still only where the moving edge does not move.
    tree.insert("link1", "tool0", 12.0, pose(40.0, [0.3, 0.2, 0.0]), false);
    tree.insert("link1", "tool0", 13.0, pose(40.0, [0.3, 0.2, 0.0]), false);
    for edge in tree.edges.values_mut() {
        edge.samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    assert!(
        tree.still("base_link", "tool0", 12.0, 0.2, 1e-3, 0.1)
            .unwrap()
    );
    assert!(
        !tree
            .still("base_link", "tool0", 10.5, 0.2, 1e-3, 0.1)
            .unwrap()
    );
}

#[test]
fn raw_images_of_every_encoding_read_as_grey() {
    let image = |encoding: &str, step: u32, data: Vec<u8>| RawImage {
        header: Header {
            stamp: mcap_in::Time { sec: 1, nanosec: 0 },
            frame_id: String::new(),
        },
        height: 1,
        width: 2,
        encoding: encoding.to_owned(),
        is_bigendian: 0,
        step,
        data,
    };
    assert_eq!(raw_gray(&image("mono8", 2, vec![7, 9])).unwrap(), [7, 9]);
    // Red then blue, in RGB and in BGR order (a padded row for the latter).
    let rgb = raw_gray(&image("rgb8", 6, vec![255, 0, 0, 0, 0, 255])).unwrap();
    let bgr = raw_gray(&image("bgr8", 8, vec![0, 0, 255, 255, 0, 0, 0, 0])).unwrap();
    assert_eq!(rgb, [76, 29]);
    assert_eq!(bgr, rgb);
    assert_eq!(
        raw_gray(&image("rgba8", 8, vec![255, 0, 0, 9, 0, 0, 255, 9])).unwrap(),
        [76, 29]
    );
    let e = raw_gray(&image("16UC1", 4, vec![0; 4])).unwrap_err();
    assert!(e.contains("16UC1"), "{e}");
    let e = raw_gray(&image("rgb8", 6, vec![0; 5])).unwrap_err();
    assert!(e.contains("needs 6 bytes, the message has 5"), "{e}");
}

/// A recording as rosbag2 writes one: `/tf_static`, `/tf` at 10 Hz and PNG frames on
/// `/camera/image_raw/compressed`.
fn write_bag(path: &Path, second_parent: bool) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(file)
        .unwrap();
    let tf_schema = w
        .add_schema(
            msg::TfMessage::TYPE_NAME,
            "ros2msg",
            msg::TfMessage::schema().as_bytes(),
        )
        .unwrap();
    let image_schema = w
        .add_schema(
            msg::CompressedImage::TYPE_NAME,
            "ros2msg",
            msg::CompressedImage::schema().as_bytes(),
        )
        .unwrap();
    let channel = |w: &mut mcap::Writer<_>, schema, topic: &str| {
        w.add_channel(schema, topic, "cdr", &Default::default())
            .unwrap()
    };
    let tf_static = channel(&mut w, tf_schema, "/tf_static");
    let tf = channel(&mut w, tf_schema, "/tf");
    let images = channel(&mut w, image_schema, "/camera/image_raw/compressed");
    let stamped = |parent: &str, child: &str, t_s: f64, p: &RigidTransform| {
        let q = quaternion(p);
        msg::TransformStamped {
            header: msg::Header {
                stamp: msg::Time::from_unix_s(t_s),
                frame_id: parent.to_owned(),
            },
            child_frame_id: child.to_owned(),
            transform: msg::Transform {
                translation: msg::Xyz {
                    x: p.translation_m[0],
                    y: p.translation_m[1],
                    z: p.translation_m[2],
                },
                rotation: msg::Quaternion {
                    x: q.i,
                    y: q.j,
                    z: q.k,
                    w: q.w,
                },
            },
        }
    };
    let mut seq = 0;
    let mut write = |w: &mut mcap::Writer<_>, channel_id, t_s: f64, bytes: &[u8]| {
        seq += 1;
        let ns = (t_s * 1e9) as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: seq,
                log_time: ns,
                publish_time: ns,
            },
            bytes,
        )
        .unwrap();
    };
    let cdr = |m: &msg::TfMessage| cdr::serialize::<_, _, cdr::CdrLe>(m, cdr::Infinite).unwrap();
    let mut transforms = vec![stamped(
        "base_link",
        "link1",
        100.0,
        &pose(90.0, [0.0, 0.0, 0.3]),
    )];
    if second_parent {
        transforms.push(stamped("world", "link1", 100.0, &RigidTransform::IDENTITY));
    }
    write(
        &mut w,
        tf_static,
        100.0,
        &cdr(&msg::TfMessage { transforms }),
    );
    for k in 0..=20 {
        let t_s = 100.0 + 0.1 * f64::from(k);
        let p = pose(2.0 * f64::from(k), [0.01 * f64::from(k), 0.0, 0.0]);
        let m = msg::TfMessage {
            transforms: vec![stamped("link1", "tool0", t_s, &p)],
        };
        write(&mut w, tf, t_s, &cdr(&m));
    }
    let mut png = Vec::new();
    image::GrayImage::from_raw(3, 2, vec![0, 50, 100, 150, 200, 250])
        .unwrap()
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    for t_s in [100.5, 101.25] {
        let m = msg::CompressedImage {
            header: msg::Header {
                stamp: msg::Time::from_unix_s(t_s),
                frame_id: "camera".to_owned(),
            },
            format: "png".to_owned(),
            data: png.clone(),
        };
        let bytes = cdr::serialize::<_, _, cdr::CdrLe>(&m, cdr::Infinite).unwrap();
        write(&mut w, images, t_s, &bytes);
    }
    w.finish().unwrap();
}

#[test]
fn a_recording_gives_its_images_and_the_grippers_pose_at_each() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cell.mcap");
    write_bag(&path, false);
    let (topic, images, tree) = read_bag(&path, Some("/camera/image_raw/compressed")).unwrap();
    assert_eq!(topic, "/camera/image_raw/compressed");
    assert_eq!(images.len(), 2);
    assert_eq!((images[0].width_px, images[0].height_px), (3, 2));
    assert_eq!(images[0].gray, [0, 50, 100, 150, 200, 250]);
    assert!((images[1].stamp_s - 101.25).abs() < 1e-6 && images[1].index == 1);
    // Without a topic: the recording's one image topic.
    let (topic, found, _) = read_bag(&path, None).unwrap();
    assert_eq!(topic, "/camera/image_raw/compressed");
    assert_eq!(found, images);
    // At 100.5 s the moving edge is at its 5th sample: 10°, 5 cm.
    let got = tree
        .lookup("base_link", "tool0", images[0].stamp_s)
        .unwrap();
    let want = pose(90.0, [0.0, 0.0, 0.3]).compose(&pose(10.0, [0.05, 0.0, 0.0]));
    let (m, deg) = difference(&got, &want);
    assert!(m < 1e-6 && deg < 1e-4, "{m} {deg}");
    // Another topic: refused, naming the ones there are.
    let e = read_bag(&path, Some("/camera/image_raw"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("on /camera/image_raw (topics with images: /camera/image_raw/compressed)"),
        "{e}"
    );
    // A frame with two parents: refused, naming both.
    write_bag(&path, true);
    let e = read_bag(&path, Some("/camera/image_raw/compressed"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("frame \"link1\" has two parents in /tf, \"base_link\" and \"world\""),
        "{e}"
    );
    // Not an MCAP file.
    std::fs::write(&path, b"not a recording").unwrap();
    let e = read_bag(&path, None).unwrap_err().to_string();
    assert!(e.contains("cell.mcap") && e.contains("MCAP"), "{e}");
}

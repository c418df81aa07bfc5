//! The cells' frames from their recordings (`solve|detect|live --mcap FILE --cell NAME`), and the
//! CDR decoding of `vision_msgs/msg/Detection3DArray` the live input shares: every
//! `/<cell>/detections` channel of each file, its messages as [`CellFrame`]s stamped with the
//! message header's capture stamp.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{CellFrame, CellObservation, Gaussian};

/// Why a recording gives no frames.
#[derive(Debug, thiserror::Error)]
pub enum FuseInputError {
    /// The file cannot be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Not an MCAP file, or a damaged one.
    #[error("{}: not a readable MCAP file: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: mcap::McapError,
    },
    /// No `/<cell>/detections` channel of `vision_msgs/msg/Detection3DArray`.
    #[error(
        "{}: no /<cell>/detections channel (vision_msgs/msg/Detection3DArray, cdr); record one \
         with `deskrange live --mcap FILE --cell NAME`",
        path.display()
    )]
    NoDetections {
        /// The file.
        path: PathBuf,
    },
    /// A message that does not decode.
    #[error("{where_}: message {index} of {topic}: {message}")]
    Decode {
        /// The file or the key expression.
        where_: String,
        /// The topic.
        topic: String,
        /// Its number on the channel, from 0.
        index: usize,
        /// Why.
        message: String,
    },
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Deserialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

/// `std_msgs/msg/Header`.
/// A CDR string read as the `sequence<uint8>` it is on the wire (a u32 length, the bytes with
/// their NUL): the cdr crate's own string reader allocates whatever length the prefix claims
/// before it reads a byte (up to 4 GiB from one hostile payload, found by fuzzing); a sequence
/// grows only as its bytes come.
fn cdr_string<'de, D: serde::Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    let mut bytes = <Vec<u8> as Deserialize>::deserialize(d)?;
    if bytes.last() == Some(&0) {
        bytes.pop();
    }
    String::from_utf8(bytes).map_err(serde::de::Error::custom)
}

#[derive(Debug, Deserialize)]
struct Header {
    stamp: Time,
    #[allow(dead_code)]
    #[serde(deserialize_with = "cdr_string")]
    frame_id: String,
}

#[derive(Debug, Deserialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Debug, Deserialize)]
#[allow(dead_code)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Debug, Deserialize)]
struct Pose {
    position: Xyz,
    #[allow(dead_code)]
    orientation: Quaternion,
}

/// `float64[36]`, fixed size (serde's arrays stop at 32).
#[derive(Debug)]
struct Covariance36([f64; 36]);

impl<'de> Deserialize<'de> for Covariance36 {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Covariance36;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("36 float64")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut a: A,
            ) -> Result<Self::Value, A::Error> {
                let mut out = [0.0; 36];
                for (i, v) in out.iter_mut().enumerate() {
                    *v = a
                        .next_element()?
                        .ok_or_else(|| serde::de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance36(out))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

#[derive(Debug, Deserialize)]
struct PoseWithCovariance {
    pose: Pose,
    covariance: Covariance36,
}

#[derive(Debug, Deserialize)]
struct ObjectHypothesis {
    #[serde(deserialize_with = "cdr_string")]
    class_id: String,
    #[allow(dead_code)]
    score: f64,
}

#[derive(Debug, Deserialize)]
struct ObjectHypothesisWithPose {
    hypothesis: ObjectHypothesis,
    pose: PoseWithCovariance,
}

#[derive(Debug, Deserialize)]
#[allow(dead_code)]
struct BoundingBox3D {
    center: Pose,
    size: Xyz,
}

#[derive(Debug, Deserialize)]
struct Detection3D {
    #[allow(dead_code)]
    header: Header,
    results: Vec<ObjectHypothesisWithPose>,
    #[allow(dead_code)]
    bbox: BoundingBox3D,
    #[serde(deserialize_with = "cdr_string")]
    id: String,
}

#[derive(Debug, Deserialize)]
struct Detection3DArray {
    header: Header,
    detections: Vec<Detection3D>,
}

/// The cell of a `/<cell>/detections` topic.
pub fn cell_of_topic(topic: &str) -> Option<&str> {
    let cell = topic.strip_prefix('/')?.strip_suffix("/detections")?;
    (!cell.is_empty() && !cell.contains('/')).then_some(cell)
}

/// One Detection3DArray (CDR, with its encapsulation header) as cell `cell`'s frame: each
/// detection's first result's position and the top-left 3×3 of its covariance. Detections
/// whose covariance is unknown (not positive definite) are left out.
///
/// # Errors
/// The bytes are not a Detection3DArray.
pub fn decode_detections(cell: &str, cdr_bytes: &[u8]) -> Result<CellFrame, String> {
    let array: Detection3DArray = cdr::deserialize(cdr_bytes).map_err(|e| e.to_string())?;
    let stamp = &array.header.stamp;
    let stamp_s = f64::from(stamp.sec) + 1e-9 * f64::from(stamp.nanosec);
    let observations = array
        .detections
        .into_iter()
        .filter_map(|d| {
            let r = d.results.into_iter().next()?;
            let c = &r.pose.covariance.0;
            let p = &r.pose.pose.position;
            let position = Gaussian {
                mean_m: [p.x, p.y, p.z],
                covariance_m2: [
                    [c[0], c[1], c[2]],
                    [c[6], c[7], c[8]],
                    [c[12], c[13], c[14]],
                ],
            };
            position.is_valid().then_some(CellObservation {
                cell_track_id: d.id,
                label: r.hypothesis.class_id,
                position,
            })
        })
        .collect();
    Ok(CellFrame {
        cell: cell.to_owned(),
        stamp_s,
        observations,
    })
}

/// Every cell frame in `path`, in the file's order.
///
/// # Errors
/// [`FuseInputError`] naming the file.
pub fn read_recording(path: &Path) -> Result<Vec<CellFrame>, FuseInputError> {
    let bytes = std::fs::read(path).map_err(|source| FuseInputError::Read {
        path: path.to_owned(),
        source,
    })?;
    frames_of_recording(&bytes, path)
}

/// Every cell frame in the MCAP `bytes` (read from `path`, which the errors name), in order.
///
/// # Errors
/// [`FuseInputError`] naming the file.
pub fn frames_of_recording(bytes: &[u8], path: &Path) -> Result<Vec<CellFrame>, FuseInputError> {
    let mcap_error = |source| FuseInputError::Mcap {
        path: path.to_owned(),
        source,
    };
    // The sans-io reader with a bound on every record and chunk (mcap's `MessageStream` reserves
    // whatever size a chunk header claims: a corrupt one aborted the process, found by fuzzing).
    let mut reader = mcap::sans_io::LinearReader::new_with_options(
        mcap::sans_io::LinearReaderOptions::default()
            .with_record_length_limit(MAX_RECORD_BYTES)
            .with_validate_chunk_crcs(true),
    );
    let mut rest = bytes;
    let mut ended = false;
    let mut channels: std::collections::HashMap<u16, (String, bool)> = Default::default();
    let mut array_schemas = std::collections::HashSet::new();
    let mut frames = Vec::new();
    let mut counts: std::collections::BTreeMap<String, usize> = Default::default();
    while let Some(event) = reader.next_event() {
        match event.map_err(mcap_error)? {
            mcap::sans_io::LinearReadEvent::ReadRequest(want) => {
                // Asked for more after the end was given: the file ends inside a record (the
                // reader would ask forever: a hang found by fuzzing).
                if rest.is_empty() && ended {
                    return Err(mcap_error(mcap::McapError::UnexpectedEof));
                }
                ended |= rest.is_empty();
                let n = want.min(rest.len());
                let (now, later) = rest.split_at(n);
                reader.insert(n).copy_from_slice(now);
                reader.notify_read(n);
                rest = later;
            }
            mcap::sans_io::LinearReadEvent::Record { data, opcode } => {
                match mcap::parse_record(opcode, data).map_err(mcap_error)? {
                    mcap::records::Record::Schema { header, .. }
                        if header.name == "vision_msgs/msg/Detection3DArray" =>
                    {
                        array_schemas.insert(header.id);
                    }
                    mcap::records::Record::Channel(c) => {
                        let is_array =
                            array_schemas.contains(&c.schema_id) && c.message_encoding == "cdr";
                        channels.insert(c.id, (c.topic, is_array));
                    }
                    mcap::records::Record::Message { header, data } => {
                        let Some((topic, true)) = channels.get(&header.channel_id) else {
                            continue;
                        };
                        let Some(cell) = cell_of_topic(topic) else {
                            continue;
                        };
                        let index = counts.entry(topic.clone()).or_default();
                        let frame = decode_detections(cell, &data).map_err(|message| {
                            FuseInputError::Decode {
                                where_: path.display().to_string(),
                                topic: topic.clone(),
                                index: *index,
                                message,
                            }
                        })?;
                        *index += 1;
                        frames.push(frame);
                    }
                    _ => {}
                }
            }
        }
    }
    if counts.is_empty() {
        return Err(FuseInputError::NoDetections {
            path: path.to_owned(),
        });
    }
    Ok(frames)
}

/// The largest MCAP record or (decompressed) chunk `fuse` reads: a recording's chunks hold about
/// a second each.
pub const MAX_RECORD_BYTES: usize = 256 << 20;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_name_their_cell() {
        assert_eq!(cell_of_topic("/a/detections"), Some("a"));
        assert_eq!(cell_of_topic("/deskrange/detections"), Some("deskrange"));
        assert_eq!(cell_of_topic("/a/hands"), None);
        assert_eq!(cell_of_topic("//detections"), None);
        assert_eq!(cell_of_topic("/a/b/detections"), None);
    }

    #[test]
    fn garbage_is_refused_not_panicked_on() {
        assert!(decode_detections("a", &[0, 1, 0, 0, 1, 2]).is_err());
        assert!(decode_detections("a", &[]).is_err());
    }
}

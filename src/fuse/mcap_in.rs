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
pub(crate) struct Time {
    pub(crate) sec: i32,
    pub(crate) nanosec: u32,
}

impl Time {
    /// Seconds.
    pub(crate) fn seconds(&self) -> f64 {
        f64::from(self.sec) + 1e-9 * f64::from(self.nanosec)
    }
}

/// `std_msgs/msg/Header`.
/// A CDR string read as the `sequence<uint8>` it is on the wire (a u32 length, the bytes with
/// their NUL): the cdr crate's own string reader allocates whatever length the prefix claims
/// before it reads a byte (up to 4 GiB from one hostile payload, found by fuzzing); a sequence
/// grows only as its bytes come.
pub(crate) fn cdr_string<'de, D: serde::Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    let mut bytes = <Vec<u8> as Deserialize>::deserialize(d)?;
    if bytes.last() == Some(&0) {
        bytes.pop();
    }
    String::from_utf8(bytes).map_err(serde::de::Error::custom)
}

#[derive(Debug, Deserialize)]
pub(crate) struct Header {
    pub(crate) stamp: Time,
    #[allow(dead_code)]
    #[serde(deserialize_with = "cdr_string")]
    pub(crate) frame_id: String,
}

#[derive(Debug, Deserialize)]
pub(crate) struct Xyz {
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) z: f64,
}

#[derive(Debug, Deserialize)]
#[allow(dead_code)]
pub(crate) struct Quaternion {
    pub(crate) x: f64,
    pub(crate) y: f64,
    pub(crate) z: f64,
    pub(crate) w: f64,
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

/// The cell of a `/<cell>/hands` topic.
pub fn hands_cell_of_topic(topic: &str) -> Option<&str> {
    let cell = topic.strip_prefix('/')?.strip_suffix("/hands")?;
    (!cell.is_empty() && !cell.contains('/')).then_some(cell)
}

/// The position of a hypothesis with the top-left 3×3 of its covariance.
fn gaussian_of(r: &ObjectHypothesisWithPose) -> Gaussian {
    let c = &r.pose.covariance.0;
    let p = &r.pose.pose.position;
    Gaussian {
        mean_m: [p.x, p.y, p.z],
        covariance_m2: [
            [c[0], c[1], c[2]],
            [c[6], c[7], c[8]],
            [c[12], c[13], c[14]],
        ],
    }
}

/// A Detection3DArray from CDR (with its encapsulation header), and its header's stamp, seconds.
fn parse_array(cdr_bytes: &[u8]) -> Result<(Detection3DArray, f64), String> {
    let array: Detection3DArray = cdr::deserialize(cdr_bytes).map_err(|e| e.to_string())?;
    let stamp = &array.header.stamp;
    let stamp_s = f64::from(stamp.sec) + 1e-9 * f64::from(stamp.nanosec);
    Ok((array, stamp_s))
}

/// One `/<cell>/hands` Detection3DArray (CDR) as cell `cell`'s hands frame: each hand's grasp
/// point (its first result, whose class says what it does) and, while holding, the held object's
/// track (`track:<id>`, its second result). Hands of an unknown class or an unknown covariance
/// are left out.
///
/// # Errors
/// The bytes are not a Detection3DArray.
pub fn decode_hands(cell: &str, cdr_bytes: &[u8]) -> Result<super::hands::HandsFrame, String> {
    use super::hands::{Activity, HAND_LABEL, HandState, HandsFrame};
    let (array, stamp_s) = parse_array(cdr_bytes)?;
    let mut observations = Vec::new();
    let mut states = std::collections::BTreeMap::new();
    for (i, d) in array.detections.into_iter().enumerate() {
        let mut results = d.results.into_iter();
        let Some(first) = results.next() else {
            continue;
        };
        let Some(activity) = Activity::from_class_id(&first.hypothesis.class_id) else {
            continue;
        };
        let position = gaussian_of(&first);
        if !position.is_valid() {
            continue;
        }
        let holds = results.next().and_then(|r| {
            r.hypothesis
                .class_id
                .strip_prefix("track:")
                .map(str::to_owned)
        });
        // An untracked hand still needs a key for its state within the frame.
        let id = if d.id.is_empty() {
            format!("#{i}")
        } else {
            d.id
        };
        states.insert(id.clone(), HandState { activity, holds });
        observations.push(CellObservation {
            cell_track_id: id,
            label: HAND_LABEL.to_owned(),
            position,
        });
    }
    Ok(HandsFrame {
        frame: CellFrame {
            cell: cell.to_owned(),
            stamp_s,
            observations,
        },
        states,
    })
}

/// One Detection3DArray (CDR, with its encapsulation header) as cell `cell`'s frame: each
/// detection's first result's position and the top-left 3×3 of its covariance. Detections
/// whose covariance is unknown (not positive definite) are left out.
///
/// # Errors
/// The bytes are not a Detection3DArray.
pub fn decode_detections(cell: &str, cdr_bytes: &[u8]) -> Result<CellFrame, String> {
    let (array, stamp_s) = parse_array(cdr_bytes)?;
    let observations = array
        .detections
        .into_iter()
        .filter_map(|d| {
            let r = d.results.into_iter().next()?;
            let position = gaussian_of(&r);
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

/// One message of an MCAP file, with its channel's topic, schema name and encoding.
#[derive(Debug, Clone, Copy)]
pub struct McapMessage<'a> {
    /// The channel's topic.
    pub topic: &'a str,
    /// The channel's schema name (`""` without one).
    pub schema: &'a str,
    /// The channel's message encoding (`cdr` for ROS 2).
    pub encoding: &'a str,
    /// The message's log time, nanoseconds.
    pub log_time_ns: u64,
    /// Its bytes.
    pub data: &'a [u8],
}

/// The schemas and channels seen so far, and what to do with each message.
struct Channels<F> {
    schemas: std::collections::HashMap<u16, String>,
    /// Channel id → topic, schema name, encoding.
    channels: std::collections::HashMap<u16, (String, String, String)>,
    on_message: F,
}

impl<F: FnMut(McapMessage<'_>) -> Result<(), FuseInputError>> Channels<F> {
    fn take(&mut self, record: mcap::records::Record<'_>) -> Result<(), FuseInputError> {
        match record {
            mcap::records::Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            mcap::records::Record::Channel(c) => {
                let schema = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                self.channels
                    .insert(c.id, (c.topic, schema, c.message_encoding));
            }
            mcap::records::Record::Message { header, data } => {
                let Some((topic, schema, encoding)) = self.channels.get(&header.channel_id) else {
                    return Ok(());
                };
                (self.on_message)(McapMessage {
                    topic,
                    schema,
                    encoding,
                    log_time_ns: header.log_time,
                    data: &data,
                })?;
            }
            _ => {}
        }
        Ok(())
    }
}

/// What the cells' recordings say.
#[derive(Default)]
struct Records {
    frames: Vec<CellFrame>,
    hands: Vec<super::hands::HandsFrame>,
    counts: std::collections::BTreeMap<String, usize>,
}

impl Records {
    fn take(&mut self, m: McapMessage<'_>, path: &Path) -> Result<(), FuseInputError> {
        if m.schema != "vision_msgs/msg/Detection3DArray" || m.encoding != "cdr" {
            return Ok(());
        }
        let decode_error = |index: usize| {
            let topic = m.topic.to_owned();
            move |message| FuseInputError::Decode {
                where_: path.display().to_string(),
                topic,
                index,
                message,
            }
        };
        if let Some(cell) = hands_cell_of_topic(m.topic) {
            let index = self.hands.len();
            let hands = decode_hands(cell, m.data).map_err(decode_error(index))?;
            self.hands.push(hands);
            return Ok(());
        }
        let Some(cell) = cell_of_topic(m.topic) else {
            return Ok(());
        };
        let index = self.counts.entry(m.topic.to_owned()).or_default();
        let frame = decode_detections(cell, m.data).map_err(decode_error(*index))?;
        *index += 1;
        self.frames.push(frame);
        Ok(())
    }
}

/// A chunk's records, decompressed here with every size checked: mcap's own chunk reading
/// looped for ever (0.25) and overflowed a length (0.26) on corrupt chunks, both found by
/// fuzzing (tests/fuzz-crashes/fuse_mcap-*).
fn chunk_bytes(header: &mcap::records::ChunkHeader, data: &[u8]) -> mcap::McapResult<Vec<u8>> {
    let size = header.uncompressed_size;
    let Some(size_bytes) = usize::try_from(size)
        .ok()
        .filter(|n| *n <= MAX_RECORD_BYTES)
    else {
        return Err(mcap::McapError::ChunkTooLarge(size));
    };
    let bytes = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, size_bytes)
            .map_err(|e| mcap::McapError::DecompressionError(e.to_string()))?,
        "lz4" => {
            use std::io::Read as _;
            let mut out = Vec::new();
            lz4::Decoder::new(data)
                .and_then(|d| d.take(size + 1).read_to_end(&mut out))
                .map_err(|e| mcap::McapError::DecompressionError(e.to_string()))?;
            out
        }
        other => return Err(mcap::McapError::UnsupportedCompression(other.to_owned())),
    };
    if bytes.len() != size_bytes {
        return Err(mcap::McapError::DecompressionError(format!(
            "the chunk gives {} bytes, its header says {size}",
            bytes.len()
        )));
    }
    let calculated = crc32fast::hash(&bytes);
    if header.uncompressed_crc != 0 && header.uncompressed_crc != calculated {
        return Err(mcap::McapError::BadChunkCrc {
            saved: header.uncompressed_crc,
            calculated,
        });
    }
    Ok(bytes)
}

/// The records of a decompressed chunk: opcode (1 byte), length (8, little-endian), body.
fn each_record(
    mut bytes: &[u8],
    mut f: impl FnMut(u8, &[u8]) -> Result<(), FuseInputError>,
    mcap_error: impl Fn(mcap::McapError) -> FuseInputError,
) -> Result<(), FuseInputError> {
    while !bytes.is_empty() {
        let (Some(&opcode), Some(len)) = (bytes.first(), bytes.get(1..9)) else {
            return Err(mcap_error(mcap::McapError::UnexpectedEoc));
        };
        let len = u64::from_le_bytes(len.try_into().unwrap_or([0xff; 8]));
        let rest = bytes.get(9..).unwrap_or_default();
        let Some(body) = usize::try_from(len).ok().and_then(|n| rest.get(..n)) else {
            return Err(mcap_error(mcap::McapError::RecordTooLarge { opcode, len }));
        };
        f(opcode, body)?;
        bytes = rest.get(body.len()..).unwrap_or_default();
    }
    Ok(())
}

/// The records `fuse` reads, parsed; `None` for every other (never parsed: mcap 0.26's parser
/// panics on an attachment record too short for its fields, found by fuzzing,
/// tests/fuzz-crashes/fuse_mcap-short-attachment).
fn parse_wanted(opcode: u8, body: &[u8]) -> mcap::McapResult<Option<mcap::records::Record<'_>>> {
    use mcap::records::op;
    match opcode {
        op::SCHEMA | op::CHANNEL | op::MESSAGE | op::CHUNK => {
            mcap::parse_record(opcode, body).map(Some)
        }
        _ => Ok(None),
    }
}

/// Every cell frame in the MCAP `bytes` (read from `path`, which the errors name), in order.
///
/// # Errors
/// [`FuseInputError`] naming the file.
pub fn frames_of_recording(bytes: &[u8], path: &Path) -> Result<Vec<CellFrame>, FuseInputError> {
    recording(bytes, path).map(|(frames, _)| frames)
}

/// Every cell frame and every hands frame (`/<cell>/hands`) in the MCAP file at `path`, each in
/// the file's order.
///
/// # Errors
/// [`FuseInputError`] naming the file.
pub fn read_recording_with_hands(
    path: &Path,
) -> Result<(Vec<CellFrame>, Vec<super::hands::HandsFrame>), FuseInputError> {
    let bytes = std::fs::read(path).map_err(|source| FuseInputError::Read {
        path: path.to_owned(),
        source,
    })?;
    recording(&bytes, path)
}

fn recording(
    bytes: &[u8],
    path: &Path,
) -> Result<(Vec<CellFrame>, Vec<super::hands::HandsFrame>), FuseInputError> {
    let mut records = Records::default();
    each_message(bytes, path, |m| records.take(m, path))?;
    if records.counts.is_empty() {
        return Err(FuseInputError::NoDetections {
            path: path.to_owned(),
        });
    }
    Ok((records.frames, records.hands))
}

/// Every message of the MCAP `bytes` (read from `path`, which the errors name), in the file's
/// order, to `on_message`; every record length and chunk checked as `recording` needs (the
/// readers of `fuse --from-mcap` and `calibrate robot --bag`).
///
/// # Errors
/// A damaged file, or `on_message`'s error.
pub fn each_message(
    bytes: &[u8],
    path: &Path,
    on_message: impl FnMut(McapMessage<'_>) -> Result<(), FuseInputError>,
) -> Result<(), FuseInputError> {
    let mcap_error = |source| FuseInputError::Mcap {
        path: path.to_owned(),
        source,
    };
    // The sans-io reader with a bound on every record (mcap's `MessageStream` reserves whatever
    // size a chunk header claims: a corrupt one aborted the process, found by fuzzing); chunks
    // come whole and are read by `chunk_bytes`.
    let mut reader = mcap::sans_io::LinearReader::new_with_options(
        mcap::sans_io::LinearReaderOptions::default()
            .with_record_length_limit(MAX_RECORD_BYTES)
            .with_emit_chunks(true),
    );
    let mut rest = bytes;
    let mut records = Channels {
        schemas: std::collections::HashMap::new(),
        channels: std::collections::HashMap::new(),
        on_message,
    };
    while let Some(event) = reader.next_event() {
        match event.map_err(mcap_error)? {
            mcap::sans_io::LinearReadEvent::ReadRequest(want) => {
                // n = 0 tells the reader the file has ended (it refuses a record cut short).
                let n = want.min(rest.len());
                let (now, later) = rest.split_at(n);
                reader.insert(n).copy_from_slice(now);
                reader.notify_read(n);
                rest = later;
            }
            mcap::sans_io::LinearReadEvent::Record { data, opcode } => {
                match parse_wanted(opcode, data).map_err(mcap_error)? {
                    Some(mcap::records::Record::Chunk { header, data }) => {
                        let inner = chunk_bytes(&header, &data).map_err(mcap_error)?;
                        each_record(
                            &inner,
                            |opcode, body| match parse_wanted(opcode, body).map_err(mcap_error)? {
                                Some(record) => records.take(record),
                                None => Ok(()),
                            },
                            mcap_error,
                        )?;
                    }
                    Some(record) => records.take(record)?,
                    None => {}
                }
            }
        }
    }
    Ok(())
}

/// The largest MCAP record or (decompressed) chunk `fuse` reads: a recording's chunks hold about
/// a second each.
pub const MAX_RECORD_BYTES: usize = 256 << 20;

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::float_cmp)]
    use super::*;

    #[test]
    fn topics_name_their_cell() {
        assert_eq!(cell_of_topic("/a/detections"), Some("a"));
        assert_eq!(cell_of_topic("/deskrange/detections"), Some("deskrange"));
        assert_eq!(cell_of_topic("/a/hands"), None);
        assert_eq!(cell_of_topic("//detections"), None);
        assert_eq!(cell_of_topic("/a/b/detections"), None);
    }

    /// The demo cell's recording (zstd chunks) rewritten uncompressed, with zstd and with lz4
    /// by mcap's own writer: the chunks read here give the same frames.
    #[test]
    fn every_chunk_compression_reads_the_same() {
        let seed = include_bytes!("../../fuzz/seeds/fuse_mcap/demo-cell.mcap");
        let path = Path::new("demo-cell.mcap");
        let want = frames_of_recording(seed, path).unwrap();
        assert!(!want.is_empty());
        for compression in [
            None,
            Some(mcap::Compression::Zstd),
            Some(mcap::Compression::Lz4),
        ] {
            let mut out = std::io::Cursor::new(Vec::new());
            let mut writer = mcap::WriteOptions::new()
                .compression(compression)
                .chunk_size(Some(4096))
                .create(&mut out)
                .unwrap();
            for message in mcap::MessageStream::new(seed).unwrap() {
                writer.write(&message.unwrap()).unwrap();
            }
            writer.finish().unwrap();
            drop(writer);
            let got = frames_of_recording(out.get_ref(), path).unwrap();
            assert_eq!(got.len(), want.len(), "{compression:?}");
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(g.stamp_s, w.stamp_s, "{compression:?}");
                assert_eq!(g.observations.len(), w.observations.len());
            }
            // A flipped byte inside the first chunk is caught (its CRC, or the decompressor).
            let mut bad = out.into_inner();
            let mut at = 8; // after the magic: records of opcode, length, body
            while bad[at] != 0x06 {
                at += 9 + usize::try_from(u64::from_le_bytes(
                    bad[at + 1..at + 9].try_into().unwrap(),
                ))
                .unwrap();
            }
            let len = usize::try_from(u64::from_le_bytes(bad[at + 1..at + 9].try_into().unwrap()))
                .unwrap();
            bad[at + 9 + len - 20] ^= 0x55; // in the chunk's (compressed) records
            assert!(frames_of_recording(&bad, path).is_err(), "{compression:?}");
        }
    }

    #[test]
    fn garbage_is_refused_not_panicked_on() {
        assert!(decode_detections("a", &[0, 1, 0, 0, 1, 2]).is_err());
        assert!(decode_detections("a", &[]).is_err());
    }
}

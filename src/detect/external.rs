//! Boxes from another program: the project's detections JSONL, MOTChallenge `det.txt`, YOLO txt
//! label files, and a live feed of JSONL on stdin or a loopback TCP port.
//!
//! Pixel conventions: deskrange boxes have pixel centres at integers (edges at ±0.5). MOT uses
//! 1-based pixel corners, so `x0 = bb_left − 1.5`; YOLO txt uses centres and sizes normalised by
//! the image size with the image's corner at 0, so `x0 = (cx − w/2)·W − 0.5`.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use super::boxes::{BoxDetection, PixelsRef};
use super::{DetectError, Detector};
use crate::formats::{DetectionRecord, FrameRecord};

pub use super::external_error::{ExternalError, NamedFormatError};

/// The file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum ExternalFormat {
    /// deskrange detections JSONL (one frame per line).
    Jsonl,
    /// MOTChallenge `det.txt`: `frame,id,left,top,width,height,conf,x,y,z`, frames from 1.
    Mot,
    /// A folder of YOLO txt files, one per frame in name order: `class cx cy w h [conf]`.
    Yolo,
}

impl ExternalFormat {
    /// Guess from a path: a folder is YOLO, `.txt` is MOT, anything else JSONL.
    pub fn guess(path: &Path) -> Self {
        if path.is_dir() {
            Self::Yolo
        } else if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("txt"))
        {
            Self::Mot
        } else {
            Self::Jsonl
        }
    }
}

/// What the YOLO txt format needs besides the files.
#[derive(Debug, Clone, PartialEq)]
pub struct YoloTxtContext {
    /// Image width and height, pixels.
    pub image_wh: [u32; 2],
    /// Class names by index.
    pub names: Vec<String>,
}

fn record_of(b: &BoxDetection, track_id: Option<u64>) -> DetectionRecord {
    DetectionRecord {
        track_id,
        label: Some(b.label.clone()),
        score: Some(b.score),
        bbox_xyxy_px: b.bbox_xyxy_px,
        support: None,
        hand: None,
    }
}

/// A detection record as a box (label `object` and score 1 where absent).
pub fn box_of(r: &DetectionRecord) -> BoxDetection {
    BoxDetection {
        label: r.label.clone().unwrap_or_else(|| "object".to_owned()),
        score: r.score.unwrap_or(1.0),
        bbox_xyxy_px: r.bbox_xyxy_px,
    }
}

/// Frame records from boxes and track ids.
pub fn frame_record(
    frame: u64,
    time_s: Option<f64>,
    boxes: &[BoxDetection],
    ids: &[u64],
) -> FrameRecord {
    FrameRecord {
        frame,
        time_s,
        capture_time_unix_s: None,
        detections: boxes
            .iter()
            .enumerate()
            .map(|(i, b)| record_of(b, ids.get(i).copied()))
            .collect(),
    }
}

/// Read detections JSONL, naming the file and the line of any error
/// ([`crate::formats::read_frames`]).
///
/// # Errors
/// An unreadable file, a malformed line, or no frame lines at all.
pub fn read_jsonl(reader: impl BufRead, name: &str) -> Result<Vec<FrameRecord>, ExternalError> {
    crate::formats::read_frames(reader).map_err(|error| {
        ExternalError::Jsonl(NamedFormatError {
            name: name.to_owned(),
            error,
        })
    })
}

/// Read a MOTChallenge `det.txt`.
///
/// # Errors
/// A line with fewer than 7 fields or a field that is not a number, naming the line and column.
pub fn read_mot(reader: impl BufRead, name: &str) -> Result<Vec<FrameRecord>, ExternalError> {
    let mut frames: BTreeMap<u64, Vec<DetectionRecord>> = BTreeMap::new();
    for (n, line) in reader.lines().enumerate() {
        let line = line.map_err(|source| ExternalError::MotRead {
            name: name.to_owned(),
            line: n + 1,
            source,
        })?;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() < 7 {
            return Err(ExternalError::MotFields {
                name: name.to_owned(),
                line: n + 1,
                fields: fields.len(),
            });
        }
        let num = |k: usize, what: &'static str| -> Result<f64, ExternalError> {
            let text = fields.get(k).copied().unwrap_or("");
            let v: f64 = text.parse().map_err(|source| ExternalError::MotNumber {
                name: name.to_owned(),
                line: n + 1,
                what,
                field: k + 1,
                text: text.to_owned(),
                source,
            })?;
            if !v.is_finite() {
                return Err(ExternalError::MotNotFinite {
                    name: name.to_owned(),
                    line: n + 1,
                    what,
                    field: k + 1,
                });
            }
            Ok(v)
        };
        let frame = num(0, "frame")?;
        if frame < 1.0 || frame.fract() != 0.0 {
            return Err(ExternalError::MotFrame {
                name: name.to_owned(),
                line: n + 1,
            });
        }
        let id = num(1, "id")?;
        let (left, top, w, h) = (
            num(2, "bb_left")?,
            num(3, "bb_top")?,
            num(4, "bb_width")?,
            num(5, "bb_height")?,
        );
        if !(w > 0.0 && h > 0.0) {
            return Err(ExternalError::MotSize {
                name: name.to_owned(),
                line: n + 1,
            });
        }
        let conf = num(6, "conf")?;
        let x0 = left - 1.5;
        let y0 = top - 1.5;
        frames
            .entry(frame as u64 - 1)
            .or_default()
            .push(DetectionRecord {
                track_id: (id >= 0.0 && id.fract() == 0.0).then_some(id as u64),
                label: Some("object".to_owned()),
                score: Some(conf),
                bbox_xyxy_px: [x0, y0, x0 + w, y0 + h],
                support: None,
                hand: None,
            });
    }
    Ok(frames
        .into_iter()
        .map(|(frame, detections)| FrameRecord {
            frame,
            time_s: None,
            capture_time_unix_s: None,
            detections,
        })
        .collect())
}

/// Write MOTChallenge `det.txt` lines (id −1 where a box has no track).
pub fn write_mot(frames: &[FrameRecord]) -> String {
    let mut out = String::new();
    for f in frames {
        for d in &f.detections {
            let [x0, y0, x1, y1] = d.bbox_xyxy_px;
            let id = d.track_id.map_or(-1.0, |i| i as f64);
            out.push_str(&format!(
                "{},{},{},{},{},{},{},-1,-1,-1\n",
                f.frame + 1,
                id,
                x0 + 1.5,
                y0 + 1.5,
                x1 - x0,
                y1 - y0,
                d.score.unwrap_or(1.0)
            ));
        }
    }
    out
}

/// Read a folder of YOLO txt label files (`*.txt`, in name order: frame 0, 1, …).
///
/// # Errors
/// An unreadable folder, a class index with no name, or a malformed line (file and line named).
pub fn read_yolo_dir(dir: &Path, ctx: &YoloTxtContext) -> Result<Vec<FrameRecord>, ExternalError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|source| ExternalError::ReadDir {
            path: dir.to_path_buf(),
            source,
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "txt") && !p.ends_with("classes.txt"))
        .collect();
    files.sort();
    let mut out = Vec::new();
    for (frame, file) in files.iter().enumerate() {
        let text = std::fs::read_to_string(file).map_err(|source| ExternalError::ReadFile {
            path: file.clone(),
            source,
        })?;
        let detections = parse_yolo_txt(&text, &file.display().to_string(), ctx)?;
        out.push(FrameRecord {
            frame: frame as u64,
            time_s: None,
            capture_time_unix_s: None,
            detections,
        });
    }
    Ok(out)
}

/// Parse one YOLO txt label file (`class cx cy w h [conf]` per line, normalised to the image
/// size); `name` goes into the errors.
///
/// # Errors
/// A class index with no name, or a malformed line (named by `name` and its number).
pub fn parse_yolo_txt(
    text: &str,
    name: &str,
    ctx: &YoloTxtContext,
) -> Result<Vec<DetectionRecord>, ExternalError> {
    let [w, h] = ctx.image_wh.map(f64::from);
    let mut detections = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        let line = n + 1;
        if fields.len() != 5 && fields.len() != 6 {
            return Err(ExternalError::YoloFields {
                name: name.to_owned(),
                line,
                fields: fields.len(),
            });
        }
        let Some(class) = fields.first().and_then(|c| c.parse::<usize>().ok()) else {
            return Err(ExternalError::YoloClass {
                name: name.to_owned(),
                line,
            });
        };
        let Some(label) = ctx.names.get(class) else {
            return Err(ExternalError::YoloClassName {
                name: name.to_owned(),
                line,
                class,
                names: ctx.names.len(),
            });
        };
        let mut v = [0.0f64; 5];
        for (k, slot) in v.iter_mut().enumerate() {
            let text = fields.get(k + 1).copied().unwrap_or("1");
            let Some(value) = text.parse().ok().filter(|x: &f64| x.is_finite()) else {
                return Err(ExternalError::YoloNumber {
                    name: name.to_owned(),
                    line,
                    field: k + 2,
                    text: text.to_owned(),
                });
            };
            *slot = value;
        }
        let [cx, cy, bw, bh, conf] = v;
        let bbox_xyxy_px = [
            (cx - 0.5 * bw) * w - 0.5,
            (cy - 0.5 * bh) * h - 0.5,
            (cx + 0.5 * bw) * w - 0.5,
            (cy + 0.5 * bh) * h - 0.5,
        ];
        if !bbox_xyxy_px.iter().all(|x| x.is_finite()) {
            return Err(ExternalError::YoloBox {
                name: name.to_owned(),
                line,
            });
        }
        detections.push(DetectionRecord {
            track_id: None,
            label: Some(label.clone()),
            score: Some(conf),
            bbox_xyxy_px,
            support: None,
            hand: None,
        });
    }
    Ok(detections)
}

/// Write one YOLO txt file per frame (`{frame:06}.txt`) into `dir`; labels not in `names` are
/// refused.
///
/// # Errors
/// A label without a class index, or a write error.
pub fn write_yolo_dir(
    frames: &[FrameRecord],
    dir: &Path,
    ctx: &YoloTxtContext,
) -> Result<(), ExternalError> {
    std::fs::create_dir_all(dir).map_err(|source| ExternalError::CreateDir {
        path: dir.to_path_buf(),
        source,
    })?;
    let [w, h] = ctx.image_wh.map(f64::from);
    for f in frames {
        let mut text = String::new();
        for d in &f.detections {
            let label = d.label.as_deref().unwrap_or("object");
            let class = ctx.names.iter().position(|n| n == label).ok_or_else(|| {
                ExternalError::UnknownLabel {
                    frame: f.frame,
                    label: label.to_owned(),
                }
            })?;
            let [x0, y0, x1, y1] = d.bbox_xyxy_px;
            text.push_str(&format!(
                "{class} {} {} {} {} {}\n",
                (0.5 * (x0 + x1) + 0.5) / w,
                (0.5 * (y0 + y1) + 0.5) / h,
                (x1 - x0) / w,
                (y1 - y0) / h,
                d.score.unwrap_or(1.0)
            ));
        }
        crate::session::write_atomic(&dir.join(format!("{:06}.txt", f.frame)), text.as_bytes())
            .map_err(|e| ExternalError::Write(e.into()))?;
    }
    Ok(())
}

/// Read any of the formats from a path.
///
/// # Errors
/// As the format's reader.
pub fn read_path(
    path: &Path,
    format: ExternalFormat,
    yolo: Option<&YoloTxtContext>,
) -> Result<Vec<FrameRecord>, ExternalError> {
    let name = path.display().to_string();
    match format {
        ExternalFormat::Yolo => {
            let ctx = yolo.ok_or(ExternalError::NoYoloContext)?;
            read_yolo_dir(path, ctx)
        }
        ExternalFormat::Jsonl | ExternalFormat::Mot => {
            let file = match std::fs::File::open(path) {
                Ok(f) => f,
                Err(source) => return Err(ExternalError::Open { name, source }),
            };
            let reader = BufReader::new(file);
            if format == ExternalFormat::Mot {
                read_mot(reader, &name)
            } else {
                read_jsonl(reader, &name)
            }
        }
    }
}

/// Boxes known in advance, served by frame number.
#[derive(Debug, Clone)]
pub struct ExternalDetector {
    frames: BTreeMap<u64, Vec<BoxDetection>>,
    description: String,
}

impl ExternalDetector {
    /// From frame records.
    pub fn new(frames: &[FrameRecord], description: String) -> Self {
        Self {
            frames: frames
                .iter()
                .map(|f| (f.frame, f.detections.iter().map(box_of).collect()))
                .collect(),
            description,
        }
    }
}

impl Detector for ExternalDetector {
    fn describe(&self) -> String {
        self.description.clone()
    }

    fn detect(
        &mut self,
        frame: u64,
        _image: &PixelsRef<'_>,
    ) -> Result<Vec<BoxDetection>, DetectError> {
        Ok(self.frames.get(&frame).cloned().unwrap_or_default())
    }
}

/// Counters of a live feed.
#[derive(Debug, Default)]
pub struct FeedStats {
    /// Lines parsed.
    pub lines: AtomicU64,
    /// Lines refused (malformed JSON).
    pub bad_lines: AtomicU64,
    /// Connections accepted.
    pub connections: AtomicU64,
}

/// Boxes arriving while the app runs: JSONL frame records on a loopback TCP port (one client at a
/// time, reconnects accepted) or on stdin. The newest 512 frames are kept.
#[derive(Debug, Clone)]
pub struct ExternalFeed {
    frames: Arc<Mutex<BTreeMap<u64, Vec<BoxDetection>>>>,
    last_error: Arc<Mutex<Option<String>>>,
    /// Counters.
    pub stats: Arc<FeedStats>,
    /// Where it listens ("127.0.0.1:7878", "stdin").
    pub address: String,
}

const FEED_KEEP: usize = 512;

impl ExternalFeed {
    fn empty(address: String) -> Self {
        Self {
            frames: Arc::default(),
            last_error: Arc::default(),
            stats: Arc::default(),
            address,
        }
    }

    fn ingest(&self, reader: impl BufRead) {
        for (n, line) in reader.lines().enumerate() {
            let Ok(line) = line else { break };
            if line.trim().is_empty() {
                continue;
            }
            match serde_json::from_str::<FrameRecord>(&line) {
                Ok(rec) => {
                    self.stats.lines.fetch_add(1, Ordering::Relaxed);
                    let mut frames = self
                        .frames
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                    frames.insert(rec.frame, rec.detections.iter().map(box_of).collect());
                    while frames.len() > FEED_KEEP {
                        frames.pop_first();
                    }
                }
                Err(e) => {
                    self.stats.bad_lines.fetch_add(1, Ordering::Relaxed);
                    *self
                        .last_error
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner) =
                        Some(format!("{}: line {}: {e}", self.address, n + 1));
                }
            }
        }
    }

    /// Listen on `addr`, which must be a loopback address.
    ///
    /// # Errors
    /// A non-loopback address or a port that cannot be bound.
    pub fn listen(addr: SocketAddr) -> Result<Self, ExternalError> {
        if !addr.ip().is_loopback() {
            return Err(ExternalError::NotLoopback { addr });
        }
        let listener =
            TcpListener::bind(addr).map_err(|source| ExternalError::Listen { addr, source })?;
        let address = listener
            .local_addr()
            .map_or_else(|_| addr.to_string(), |a| a.to_string());
        let feed = Self::empty(address);
        let worker = feed.clone();
        std::thread::Builder::new()
            .name("deskrange-external-feed".to_owned())
            .spawn(move || {
                for stream in listener.incoming() {
                    let Ok(stream) = stream else { continue };
                    worker.stats.connections.fetch_add(1, Ordering::Relaxed);
                    worker.ingest(BufReader::new(stream));
                }
            })
            .map_err(ExternalError::Thread)?;
        Ok(feed)
    }

    /// Read stdin until it closes.
    ///
    /// # Errors
    /// The thread could not start.
    pub fn stdin() -> Result<Self, ExternalError> {
        let feed = Self::empty("stdin".to_owned());
        let worker = feed.clone();
        std::thread::Builder::new()
            .name("deskrange-external-stdin".to_owned())
            .spawn(move || worker.ingest(std::io::stdin().lock()))
            .map_err(ExternalError::Thread)?;
        Ok(feed)
    }

    /// The boxes received for `frame`, if any arrived.
    pub fn get(&self, frame: u64) -> Option<Vec<BoxDetection>> {
        self.frames
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .get(&frame)
            .cloned()
    }

    /// The latest parse error.
    pub fn last_error(&self) -> Option<String> {
        self.last_error
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone()
    }
}

impl Detector for ExternalFeed {
    fn describe(&self) -> String {
        format!("external boxes on {}", self.address)
    }

    fn detect(
        &mut self,
        frame: u64,
        _image: &PixelsRef<'_>,
    ) -> Result<Vec<BoxDetection>, DetectError> {
        Ok(self.get(frame).unwrap_or_default())
    }
}

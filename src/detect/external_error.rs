//! Why boxes from another program could not be read, written or received.

use std::net::SocketAddr;
use std::path::PathBuf;

use crate::formats::FormatError;

/// Why boxes from another program could not be read, written or received. `name` is the file
/// (or stream) and `line` its 1-based line.
#[derive(Debug, thiserror::Error)]
pub enum ExternalError {
    /// A detections JSONL file's error, the file named in front.
    #[error(transparent)]
    Jsonl(NamedFormatError),
    /// A MOT file that cannot be read.
    #[error("{name}: reading line {line}")]
    MotRead {
        /// The file.
        name: String,
        /// The line being read.
        line: usize,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A MOT line with fewer than 7 fields.
    #[error("{name}: line {line}: expected at least 7 comma-separated fields, got {fields}")]
    MotFields {
        /// The file.
        name: String,
        /// The line.
        line: usize,
        /// Its field count.
        fields: usize,
    },
    /// A MOT field that is not a number.
    #[error("{name}: line {line}: {what} (field {field}) is not a number: {text:?}")]
    MotNumber {
        /// The file.
        name: String,
        /// The line.
        line: usize,
        /// The field's name (`bb_left`).
        what: &'static str,
        /// The field's 1-based column.
        field: usize,
        /// The field as written.
        text: String,
        /// The parse error.
        #[source]
        source: std::num::ParseFloatError,
    },
    /// A MOT field that is NaN or infinite.
    #[error("{name}: line {line}: {what} (field {field}) is not finite")]
    MotNotFinite {
        /// The file.
        name: String,
        /// The line.
        line: usize,
        /// The field's name.
        what: &'static str,
        /// The field's 1-based column.
        field: usize,
    },
    /// A MOT frame number below 1 or with a fraction.
    #[error("{name}: line {line}: frame must be a whole number ≥ 1 (MOT counts from 1)")]
    MotFrame {
        /// The file.
        name: String,
        /// The line.
        line: usize,
    },
    /// A MOT box without a positive size.
    #[error("{name}: line {line}: bb_width and bb_height must be > 0")]
    MotSize {
        /// The file.
        name: String,
        /// The line.
        line: usize,
    },
    /// A folder of YOLO txt files that cannot be listed.
    #[error("reading the folder {}", path.display())]
    ReadDir {
        /// The folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A label file that cannot be read.
    #[error("reading {}", path.display())]
    ReadFile {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A YOLO txt line with other than 5 or 6 fields.
    #[error("{name}: line {line}: expected `class cx cy w h [conf]`, got {fields} fields")]
    YoloFields {
        /// The file.
        name: String,
        /// The line.
        line: usize,
        /// Its field count.
        fields: usize,
    },
    /// A YOLO txt class that is not a whole number.
    #[error("{name}: line {line}: the class must be a whole number")]
    YoloClass {
        /// The file.
        name: String,
        /// The line.
        line: usize,
    },
    /// A YOLO txt class index past the class names.
    #[error("{name}: line {line}: class {class} has no name ({names} names given)")]
    YoloClassName {
        /// The file.
        name: String,
        /// The line.
        line: usize,
        /// The class index.
        class: usize,
        /// How many names there are.
        names: usize,
    },
    /// A YOLO txt field that is not a finite number.
    #[error("{name}: line {line}: field {field} is not a finite number: {text:?}")]
    YoloNumber {
        /// The file.
        name: String,
        /// The line.
        line: usize,
        /// The field's 1-based column.
        field: usize,
        /// The field as written.
        text: String,
    },
    /// A YOLO txt box that overflows once scaled to pixels.
    #[error("{name}: line {line}: the box is out of range once scaled to the image")]
    YoloBox {
        /// The file.
        name: String,
        /// The line.
        line: usize,
    },
    /// An output folder that cannot be created.
    #[error("creating {}", path.display())]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A label that is not among the class names, writing YOLO txt.
    #[error("frame {frame}: label {label:?} is not among the class names")]
    UnknownLabel {
        /// The frame.
        frame: u64,
        /// The label.
        label: String,
    },
    /// A file that cannot be written (the error of [`crate::session`], naming the file).
    #[error(transparent)]
    Write(Box<dyn std::error::Error + Send + Sync>),
    /// YOLO txt labels without the image size and class names.
    #[error("YOLO txt labels need the image size and the class names")]
    NoYoloContext,
    /// A detections file that cannot be opened.
    #[error("opening {name}")]
    Open {
        /// The file.
        name: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A feed address that is not loopback.
    #[error("the external feed only listens on loopback addresses, not {addr}")]
    NotLoopback {
        /// The address asked for.
        addr: SocketAddr,
    },
    /// A feed port that cannot be bound.
    #[error("listening on {addr}")]
    Listen {
        /// The address asked for.
        addr: SocketAddr,
        /// The bind error.
        #[source]
        source: std::io::Error,
    },
    /// The feed's thread did not start.
    #[error("starting the feed thread")]
    Thread(#[source] std::io::Error),
}

/// A [`FormatError`] of a named detections file: `d.jsonl: detections line 2 is malformed …`,
/// with the format error's own cause (an I/O error) as its source.
#[derive(Debug)]
pub struct NamedFormatError {
    /// The file.
    pub name: String,
    /// What is wrong in it.
    pub error: FormatError,
}

impl std::fmt::Display for NamedFormatError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.name, self.error)
    }
}

impl std::error::Error for NamedFormatError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        std::error::Error::source(&self.error)
    }
}

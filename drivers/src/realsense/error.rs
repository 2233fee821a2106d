//! Errors of the RealSense recording readers. Every error names the file and what is wrong.

use std::path::{Path, PathBuf};

use super::convert::ConvertError;
use super::topic::StreamId;

/// What went wrong while reading a recording (the file is in [`RecordingError`]).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordingErrorKind {
    /// The file could not be opened or read.
    #[error("cannot read the file: {0}")]
    Io(#[from] std::io::Error),
    /// Neither a ROS1 bag nor a ROS2 SQLite bag.
    #[error("not a RealSense recording: {0}")]
    UnknownFormat(String),
    /// The ROS1 bag container is malformed (bad header, bad record, bad index).
    #[error("malformed ROS1 bag: {0}")]
    Bag(String),
    /// The file ends before the data it announces (a chunk, a record, an index).
    #[error("truncated: {0}")]
    Truncated(String),
    /// A chunk could not be decompressed.
    #[error("corrupt chunk: {0}")]
    Chunk(String),
    /// The SQLite database could not be queried (not a database, corrupt page, missing table).
    #[error("ROS2 bag database: {0}")]
    Sqlite(String),
    /// A topic the reader needs is not in the file.
    #[error("topic missing: {0}")]
    TopicMissing(String),
    /// The file has no depth stream at all; lists the topics it does have.
    #[error("no depth stream (no topic /device_<d>/sensor_<s>/Depth_<i>/image/data...); topics: {0}")]
    NoDepthStream(String),
    /// The requested stream is not in the file.
    #[error("no depth stream {wanted}; the file has {available}")]
    StreamNotFound {
        /// The stream asked for.
        wanted: StreamId,
        /// The depth streams present, for the message.
        available: String,
    },
    /// A message is malformed (cut short, wrong field values, wrong message type).
    #[error("message on {topic}: {detail}")]
    Message {
        /// Topic of the message.
        topic: String,
        /// What is wrong.
        detail: String,
    },
    /// A depth image could not be turned into a frame (encoding, size mismatch, bad values).
    #[error("frame {frame}: {source}")]
    Frame {
        /// Frame position in the recording (0-based).
        frame: usize,
        /// What is wrong.
        #[source]
        source: ConvertError,
    },
    /// A frame position past the end.
    #[error("frame {index} asked for, the recording has {count}")]
    FrameOutOfRange {
        /// The position asked for.
        index: usize,
        /// Frames in the recording.
        count: usize,
    },
}

/// An error reading a RealSense recording: the file and what is wrong with it.
#[derive(Debug)]
pub struct RecordingError {
    path: PathBuf,
    kind: RecordingErrorKind,
}

impl RecordingError {
    /// An error about `path`.
    pub fn new(path: &Path, kind: RecordingErrorKind) -> Self {
        Self { path: path.to_path_buf(), kind }
    }

    /// The file the error is about.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What is wrong.
    pub fn kind(&self) -> &RecordingErrorKind {
        &self.kind
    }
}

impl std::fmt::Display for RecordingError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.kind)
    }
}

impl std::error::Error for RecordingError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.kind)
    }
}

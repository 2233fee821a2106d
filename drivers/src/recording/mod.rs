//! Session recording in MCAP (<https://mcap.dev>): every message Dorsal's loops produce,
//! timestamped with its own [`Timestamp`] (MCAP `log_time` = that time in ns), written by a
//! dedicated thread behind a bounded queue so that logging never blocks a loop.
//!
//! - [`writer`]: [`SessionWriter::create`] starts the writer thread and returns a
//!   [`SessionWriterHandle`]; [`SessionLogger::try_log`] and the typed `log_*` helpers queue a
//!   message or count it as dropped ([`WriterStats::dropped_full`]). Chunks are zstd-compressed
//!   and closed at least every half second of log time or wall time, so a killed process loses at
//!   most the last half second; the summary and index are written at the end.
//! - [`ring`]: [`RingRecorder`] keeps the last seconds in memory and saves them on request.
//! - [`reader`]: [`SessionReader::open`] reads an intact file through its summary and index, or
//!   a cut-off one by a linear scan of its complete chunks, reporting what was lost.
//! - [`channels`]: the channel list (topics, encodings, schemas) and Dorsal's record types.
//! - [`foxglove`]: Foxglove well-known schemas, so a session opens in Foxglove / Lichtblick.
//!
//! The format is documented channel by channel in `docs/recording-format.md`.

pub mod channels;
pub mod foxglove;
pub mod reader;
pub mod ring;
pub mod writer;

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use dorsal_core::depth::DepthFrame;
use dorsal_core::time::Timestamp;

pub use channels::{
    Bookmark, CameraInfoRecord, Channel, ChannelSpec, DecisionRecord, DepthFilter, EmgRecord, ParamChange,
    PerceptionRecord, TrialEvent, TrialEventKind,
};
pub use foxglove::{CropBoxMarker, Frame, SceneMarkers, SegmentedCloud, TransformRecord};
pub use reader::{ChunkInfo, MessageIter, RecordedMessage, RecoveryReport, SessionReader};
pub use ring::{
    RingBuffer, RingOccupancy, RingParams, RingRecorder, RingRecorderHandle, RingSaveJob, RingSaveReport,
    save_records,
};
pub use writer::{LogOutcome, SessionLogger, SessionWriter, SessionWriterHandle, WriterParams, WriterStats};

/// What went wrong reading or writing a recording. Each variant names the file or the field.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be created, read or written.
    #[error("recording {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The MCAP library refused a record.
    #[error("recording {path}: MCAP: {message}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the library said.
        message: String,
    },
    /// The file does not start with the MCAP magic.
    #[error("recording {path}: not an MCAP file ({problem})")]
    NotMcap {
        /// The file.
        path: PathBuf,
        /// What was found instead.
        problem: String,
    },
    /// A message could not be decoded.
    #[error("recording message on {topic}: {problem}")]
    Decode {
        /// The topic.
        topic: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A parameter is unusable.
    #[error("recording parameter {field}: {problem}")]
    Params {
        /// The field.
        field: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// The writer thread is gone or failed.
    #[error("recording writer: {0}")]
    Writer(String),
}

impl RecordingError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io { path: path.to_path_buf(), source }
    }

    pub(crate) fn mcap(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        Self::Mcap { path: path.to_path_buf(), message: e.to_string() }
    }
}

/// About the session, written as the MCAP metadata record [`SESSION_METADATA_NAME`] at the
/// start of the file (so a cut-off file keeps it).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SessionInfo {
    /// Session name or id, e.g. `"S03-phase1-block2"`.
    pub session: String,
    /// Subject code, if any.
    pub subject: String,
    /// What the session is (free text).
    pub description: String,
    /// Wall-clock start as the caller formats it (e.g. RFC 3339); Dorsal never reads the clock
    /// itself here, so recordings of the same messages stay identical.
    pub started_at: String,
    /// Anything else (seed, scene, git revision, ...).
    pub extra: BTreeMap<String, String>,
}

/// Name of the MCAP metadata record holding the [`SessionInfo`].
pub const SESSION_METADATA_NAME: &str = "dorsal.session";

impl SessionInfo {
    /// As MCAP metadata (string map): `session`, `subject`, `description`, `started_at`, and
    /// `extra.<key>` for each extra entry.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("session".into(), self.session.clone());
        m.insert("subject".into(), self.subject.clone());
        m.insert("description".into(), self.description.clone());
        m.insert("started_at".into(), self.started_at.clone());
        for (k, v) in &self.extra {
            m.insert(format!("extra.{k}"), v.clone());
        }
        m
    }

    /// Back from MCAP metadata (missing keys are empty).
    pub fn from_metadata(m: &BTreeMap<String, String>) -> Self {
        let get = |k: &str| m.get(k).cloned().unwrap_or_default();
        Self {
            session: get("session"),
            subject: get("subject"),
            description: get("description"),
            started_at: get("started_at"),
            extra: m
                .iter()
                .filter_map(|(k, v)| k.strip_prefix("extra.").map(|k| (k.to_string(), v.clone())))
                .collect(),
        }
    }
}

/// Bytes a [`Record`] costs besides its payload (enum, vectors' headers, the ring's pointer),
/// rounded up.
pub const RECORD_OVERHEAD_BYTES: usize = 64;
/// Bytes counted for a scene or a transform (a few shapes; the size of the struct, rounded up).
pub const SMALL_RECORD_BYTES: usize = 256;

/// One message for the recorder. Everything is owned so the caller hands it over without a
/// copy; encoding happens on the writer thread, except JSON, which the `log_*` helpers
/// serialise on the caller's thread (a few microseconds for Dorsal's records) because they
/// borrow the caller's value.
#[derive(Clone, Debug, PartialEq)]
pub enum Record {
    /// A depth frame: written to `/dorsal/depth/z16`; `/dorsal/camera/info` when the intrinsics
    /// or depth unit change; `/camera/depth/image` and `/camera/depth/calibration` at the
    /// Foxglove image rate.
    Depth(DepthFrame),
    /// An already serialised JSON message on a JSON channel.
    Json {
        /// The channel (must be a JSON channel).
        channel: Channel,
        /// The message's own time.
        timestamp: Timestamp,
        /// UTF-8 JSON.
        json: Vec<u8>,
    },
    /// A segmented cloud for `/perception/cloud`.
    Cloud(SegmentedCloud),
    /// Scene shapes for `/perception/scene`.
    Scene(SceneMarkers),
    /// A transform for `/tf`.
    Transform(TransformRecord),
    /// An already encoded message, written as it is on its channel (copying a recording, e.g.
    /// to append bookmarks); nothing else is derived from it.
    Raw {
        /// The channel.
        channel: Channel,
        /// The message's log time.
        timestamp: Timestamp,
        /// The message bytes in the channel's encoding.
        data: Vec<u8>,
    },
}

impl Record {
    /// The message's own time (MCAP log time).
    pub fn timestamp(&self) -> Timestamp {
        match self {
            Self::Depth(f) => f.timestamp,
            Self::Json { timestamp, .. } => *timestamp,
            Self::Cloud(c) => c.timestamp,
            Self::Scene(s) => s.timestamp,
            Self::Transform(t) => t.timestamp,
            Self::Raw { timestamp, .. } => *timestamp,
        }
    }

    /// Approximate bytes held in memory (for the ring buffer's byte bound): the payload plus
    /// [`RECORD_OVERHEAD_BYTES`]; scenes and transforms count [`SMALL_RECORD_BYTES`].
    pub fn approx_bytes(&self) -> usize {
        RECORD_OVERHEAD_BYTES
            + match self {
                Self::Depth(f) => f.z16.len() * size_of::<u16>(),
                Self::Json { json, .. } => json.len(),
                Self::Raw { data, .. } => data.len(),
                Self::Cloud(c) => {
                    c.points_m.len() * size_of::<glam::Vec3>() + c.labels.len() * size_of::<u32>()
                }
                Self::Scene(_) | Self::Transform(_) => SMALL_RECORD_BYTES,
            }
    }
}

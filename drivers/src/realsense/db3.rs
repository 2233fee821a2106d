//! RealSense ROS2 recordings (`.db3`, rosbag2 SQLite storage), as librealsense 2.57 and later
//! write them.
//!
//! Storage (rosbag2 `sqlite3` plugin): table `topics(id, name, type, serialization_format, ...)`
//! and table `messages(id, topic_id, timestamp, data)`, `timestamp` in ns since the recording
//! started, `data` one CDR-serialised message (CDR, decoded by this module's private `wire` reader).
//!
//! Topics, as found in files written by pyrealsense2 2.59.1 (`tools/realsense_fixtures.py`):
//! * `/device_<d>/sensor_<s>/Depth_<i>/image/data/compressedDepth`:
//!   `sensor_msgs/msg/CompressedImage`, format `16UC1; compressedDepth png` (payload layout in
//!   [`super::compressed_depth`]); written when the recorder compresses (the default).
//! * `/device_<d>/sensor_<s>/Depth_<i>/image/data`: `sensor_msgs/msg/Image`, `mono16`; written
//!   when compression is off. Read in preference when both are present.
//! * `/device_<d>/sensor_<s>/Depth_<i>/image/metadata`: `std_msgs/msg/String`,
//!   `Frame number=..;timestamp_domain=..;timestamp=<ms>;depth_units=..;...`, one per frame with
//!   the frame's `timestamp` column. The frame's device timestamp and number come from here (the
//!   image header stamp is only the recording time); without it the recording time is used.
//! * `/device_<d>/sensor_<s>/Depth_<i>/image/camera_info`: `sensor_msgs/msg/CameraInfo` per
//!   frame (`K`); the first one gives the intrinsics. Fallback: `.../Depth_<i>/camera_info`,
//!   `std_msgs/msg/String` `width=..;height=..;fx=..;ppx=..;fy=..;ppy=..;...`.
//! * `/device_<d>/sensor_<s>/option/Depth_Units/value`: `std_msgs/msg/String`, e.g.
//!   `0.001000` (metres per count); fallback: `depth_units` of the first frame's metadata.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use dorsal_core::depth::DepthFrame;
use dorsal_core::time::Timestamp;
use rusqlite::{Connection, OpenFlags, OptionalExtension};

use super::compressed_depth;
use super::convert::{self, ConvertError};
use super::error::{RecordingError, RecordingErrorKind as Kind};
use super::topic::{self, StreamId};
use super::wire::{self, Dialect};
use super::{DepthUnitSource, FrameInfo, StreamSummary};

/// The SQLite file magic.
pub const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";
/// librealsense's option name for metres per depth count.
const DEPTH_UNITS_OPTION: &str = "Depth Units";
/// rosbag2's serialisation name for CDR.
const CDR: &str = "cdr";
/// Message type of raw images.
const IMAGE_TYPE: &str = "sensor_msgs/msg/Image";
/// Message type of compressed images.
const COMPRESSED_TYPE: &str = "sensor_msgs/msg/CompressedImage";
/// Message type of camera calibration.
const CAMERA_INFO_TYPE: &str = "sensor_msgs/msg/CameraInfo";
/// Message type librealsense uses for text (metadata, options, stream info).
const STRING_TYPE: &str = "std_msgs/msg/String";

/// How a stream's depth images are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageStorage {
    /// `.../image/data`, `sensor_msgs/msg/Image`.
    Raw,
    /// `.../image/data/compressedDepth`, `sensor_msgs/msg/CompressedImage`.
    CompressedDepth,
}

/// The topics of one depth stream (topic ids in the `topics` table).
#[derive(Debug, Default)]
struct StreamTopics {
    raw: Option<i64>,
    compressed: Option<i64>,
    metadata: Option<i64>,
    camera_info: Option<i64>,
    camera_info_text: Option<i64>,
}

/// A row of the `topics` table.
struct TopicRow {
    id: i64,
    name: String,
    tp: String,
    format: String,
}

/// Per-frame values from the metadata topic.
#[derive(Clone, Copy, Debug, Default)]
struct Metadata {
    frame_number: Option<u64>,
    timestamp: Option<Timestamp>,
    depth_unit_m: Option<f32>,
}

/// An open ROS2 RealSense recording, indexed on one depth stream.
pub struct Db3Recording {
    path: PathBuf,
    db: Connection,
    summary: StreamSummary,
    storage: ImageStorage,
    topic_name: String,
    message_ids: Vec<i64>,
}

impl std::fmt::Debug for Db3Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Db3Recording")
            .field("path", &self.path)
            .field("storage", &self.storage)
            .field("summary", &self.summary)
            .finish()
    }
}

fn sql(path: &Path, what: &str) -> impl Fn(rusqlite::Error) -> RecordingError {
    let path = path.to_path_buf();
    let what = what.to_string();
    move |e| RecordingError::new(&path, Kind::Sqlite(format!("{what}: {e}")))
}

fn message_err(path: &Path, topic: &str, detail: impl Into<String>) -> RecordingError {
    RecordingError::new(path, Kind::Message { topic: topic.to_string(), detail: detail.into() })
}

/// Column `i` as bytes; rosbag2 stores `BLOB`s, but a `TEXT` value is read as its bytes.
fn blob(row: &rusqlite::Row<'_>, i: usize) -> rusqlite::Result<Vec<u8>> {
    Ok(row.get_ref(i)?.as_bytes()?.to_vec())
}

/// The blob of the first message of `topic_id`, if any.
fn first_message(db: &Connection, path: &Path, topic_id: i64) -> Result<Option<Vec<u8>>, RecordingError> {
    db.query_row(
        "SELECT data FROM messages WHERE topic_id = ?1 ORDER BY timestamp, id LIMIT 1",
        [topic_id],
        |r| blob(r, 0),
    )
    .optional()
    .map_err(sql(path, "reading a message"))
}

impl Db3Recording {
    /// Opens `path` and indexes the depth stream `wanted`, or the first depth stream (lowest
    /// device, sensor, stream index) when `None`.
    pub fn open(path: &Path, wanted: Option<StreamId>) -> Result<Self, RecordingError> {
        let db = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX)
            .map_err(sql(path, "opening"))?;
        let rows: Vec<TopicRow> = {
            let mut stmt = db
                .prepare("SELECT id, name, type, serialization_format FROM topics")
                .map_err(sql(path, "reading table 'topics' (is this a rosbag2 file?)"))?;
            let mapped = stmt
                .query_map([], |r| Ok(TopicRow { id: r.get(0)?, name: r.get(1)?, tp: r.get(2)?, format: r.get(3)? }))
                .map_err(sql(path, "reading table 'topics'"))?;
            mapped.collect::<Result<_, _>>().map_err(sql(path, "reading table 'topics'"))?
        };

        let mut streams: BTreeMap<StreamId, StreamTopics> = BTreeMap::new();
        let mut units_topics: HashMap<(u32, u32), i64> = HashMap::new();
        let mut names: HashMap<i64, String> = HashMap::new();
        for row in &rows {
            names.insert(row.id, row.name.clone());
            let expect = |tp: &str| -> Result<i64, RecordingError> {
                if row.tp != tp {
                    return Err(message_err(path, &row.name, format!("type {} where {tp} was expected", row.tp)));
                }
                if row.format != CDR {
                    return Err(message_err(path, &row.name, format!("serialisation {:?}, only cdr is read", row.format)));
                }
                Ok(row.id)
            };
            if let Some((stream, suffix)) = topic::depth_topic(&row.name) {
                let slot = streams.entry(stream).or_default();
                match suffix {
                    "image/data" => slot.raw = Some(expect(IMAGE_TYPE)?),
                    "image/data/compressedDepth" => slot.compressed = Some(expect(COMPRESSED_TYPE)?),
                    "image/metadata" => slot.metadata = Some(expect(STRING_TYPE)?),
                    "image/camera_info" => slot.camera_info = Some(expect(CAMERA_INFO_TYPE)?),
                    "camera_info" => slot.camera_info_text = Some(expect(STRING_TYPE)?),
                    _ => {}
                }
            } else if let Some((device, sensor, name)) = topic::option_topic(&row.name)
                && name == DEPTH_UNITS_OPTION
            {
                units_topics.insert((device, sensor), expect(STRING_TYPE)?);
            }
        }
        streams.retain(|_, t| t.raw.is_some() || t.compressed.is_some());
        let available: Vec<StreamId> = streams.keys().copied().collect();
        let stream = match wanted {
            Some(w) if streams.contains_key(&w) => w,
            Some(w) => {
                return Err(RecordingError::new(
                    path,
                    Kind::StreamNotFound { wanted: w, available: super::list_streams(&available) },
                ));
            }
            None => match available.first() {
                Some(&s) => s,
                None => {
                    let mut all: Vec<&str> = rows.iter().map(|r| r.name.as_str()).collect();
                    all.sort_unstable();
                    return Err(RecordingError::new(path, Kind::NoDepthStream(all.join(", "))));
                }
            },
        };
        let Some(topics) = streams.remove(&stream) else {
            return Err(RecordingError::new(path, Kind::NoDepthStream(String::new())));
        };
        let (storage, image_topic) = match (topics.raw, topics.compressed) {
            (Some(id), _) => (ImageStorage::Raw, id),
            (None, Some(id)) => (ImageStorage::CompressedDepth, id),
            (None, None) => return Err(RecordingError::new(path, Kind::NoDepthStream(String::new()))),
        };
        let topic_name = names.get(&image_topic).cloned().unwrap_or_default();

        let metadata = match topics.metadata {
            Some(id) => read_metadata(&db, path, id, names.get(&id).map_or("", String::as_str))?,
            None => HashMap::new(),
        };
        let mut message_ids = Vec::new();
        let mut frames = Vec::new();
        let mut first_recorded_ns = None;
        {
            let mut stmt = db
                .prepare("SELECT id, timestamp FROM messages WHERE topic_id = ?1 ORDER BY timestamp, id")
                .map_err(sql(path, "listing depth messages"))?;
            let rows = stmt
                .query_map([image_topic], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?)))
                .map_err(sql(path, "listing depth messages"))?;
            for (n, row) in rows.enumerate() {
                let (id, recorded_ns) = row.map_err(sql(path, "listing depth messages"))?;
                first_recorded_ns.get_or_insert(recorded_ns);
                let meta = metadata.get(&recorded_ns).copied().unwrap_or_default();
                let recorded = u64::try_from(recorded_ns)
                    .map_err(|_| message_err(path, &topic_name, format!("message timestamp {recorded_ns} ns is negative")))?;
                frames.push(FrameInfo {
                    timestamp: meta.timestamp.unwrap_or(Timestamp::from_ns(recorded)),
                    frame_number: meta.frame_number.unwrap_or(n as u64),
                });
                message_ids.push(id);
            }
        }

        let intrinsics = read_intrinsics(&db, path, stream, &topics)?;
        let recorded_unit = match units_topics.get(&(stream.device, stream.sensor)) {
            Some(&id) => match first_message(&db, path, id)? {
                Some(blob) => {
                    let topic = stream.option_topic(DEPTH_UNITS_OPTION);
                    let text = wire::string(&blob, Dialect::Cdr).map_err(|d| message_err(path, &topic, d))?;
                    let v: f32 = text
                        .trim()
                        .parse()
                        .map_err(|_| message_err(path, &topic, format!("depth units {text:?} is not a number")))?;
                    Some(v)
                }
                None => None,
            },
            None => None,
        };
        let first_meta_unit = first_recorded_ns.and_then(|t| metadata.get(&t)).and_then(|m| m.depth_unit_m);
        let (depth_unit_m, depth_unit_source) = match recorded_unit.or(first_meta_unit) {
            Some(u) => (u, DepthUnitSource::Recorded),
            None => (DepthFrame::D435_DEPTH_UNIT_M, DepthUnitSource::Default),
        };
        let summary = StreamSummary { stream, depth_streams: available, intrinsics, depth_unit_m, depth_unit_source, frames };
        Ok(Self { path: path.to_path_buf(), db, summary, storage, topic_name, message_ids })
    }

    /// The stream, its intrinsics, depth unit and frame list.
    pub fn summary(&self) -> &StreamSummary {
        &self.summary
    }

    /// How the depth images of the stream are stored.
    pub fn storage(&self) -> ImageStorage {
        self.storage
    }

    /// Decodes frame `n` (0-based, recording order).
    pub fn frame(&self, n: usize) -> Result<DepthFrame, RecordingError> {
        let path = self.path.as_path();
        let count = self.message_ids.len();
        let (Some(&id), Some(info)) = (self.message_ids.get(n), self.summary.frames.get(n)) else {
            return Err(RecordingError::new(path, Kind::FrameOutOfRange { index: n, count }));
        };
        let blob: Vec<u8> = self
            .db
            .query_row("SELECT data FROM messages WHERE id = ?1", [id], |r| blob(r, 0))
            .map_err(sql(path, "reading a depth message"))?;
        let bad = |detail: String| message_err(path, &self.topic_name, detail);
        let frame_err = |source: ConvertError| RecordingError::new(path, Kind::Frame { frame: n, source });
        let image = match self.storage {
            ImageStorage::Raw => {
                let img = wire::image(&blob, Dialect::Cdr).map_err(bad)?;
                if !convert::is_z16_encoding(&img.encoding) {
                    return Err(frame_err(ConvertError::Encoding(img.encoding)));
                }
                convert::z16_from_bytes(img.width_px, img.height_px, img.step_bytes as usize, img.big_endian, img.data)
                    .map_err(frame_err)?
            }
            ImageStorage::CompressedDepth => {
                let msg = wire::compressed_image(&blob, Dialect::Cdr).map_err(bad)?;
                compressed_depth::decode(&msg.format, msg.data).map_err(frame_err)?
            }
        };
        convert::depth_frame(self.summary.intrinsics, image, self.summary.depth_unit_m, info.timestamp, info.frame_number)
            .map_err(frame_err)
    }
}

/// Frame number, device timestamp and depth unit per message timestamp, from the metadata topic.
fn read_metadata(
    db: &Connection,
    path: &Path,
    topic_id: i64,
    topic_name: &str,
) -> Result<HashMap<i64, Metadata>, RecordingError> {
    let mut out = HashMap::new();
    let mut stmt = db
        .prepare("SELECT timestamp, data FROM messages WHERE topic_id = ?1 ORDER BY timestamp, id")
        .map_err(sql(path, "reading frame metadata"))?;
    let rows = stmt
        .query_map([topic_id], |r| Ok((r.get::<_, i64>(0)?, blob(r, 1)?)))
        .map_err(sql(path, "reading frame metadata"))?;
    for row in rows {
        let (t, blob) = row.map_err(sql(path, "reading frame metadata"))?;
        let text = wire::string(&blob, Dialect::Cdr).map_err(|d| message_err(path, topic_name, d))?;
        let mut m = Metadata::default();
        for (key, value) in wire::key_values(&text) {
            let bad = || message_err(path, topic_name, format!("{key}={value:?} is not a valid value"));
            match key {
                "Frame number" => m.frame_number = Some(value.parse().map_err(|_| bad())?),
                "timestamp" => {
                    let ms: f64 = value.parse().map_err(|_| bad())?;
                    m.timestamp = Some(convert::timestamp_from_ms(ms).map_err(|_| bad())?);
                }
                "depth_units" => m.depth_unit_m = Some(value.parse().map_err(|_| bad())?),
                _ => {}
            }
        }
        out.entry(t).or_insert(m);
    }
    Ok(out)
}

/// The stream's intrinsics: `K` of the first `image/camera_info`, else the text `camera_info`.
fn read_intrinsics(
    db: &Connection,
    path: &Path,
    stream: StreamId,
    topics: &StreamTopics,
) -> Result<dorsal_core::camera::Intrinsics, RecordingError> {
    if let Some(id) = topics.camera_info
        && let Some(blob) = first_message(db, path, id)?
    {
        let topic = format!("{stream}/image/camera_info");
        let info = wire::camera_info(&blob, Dialect::Cdr).map_err(|d| message_err(path, &topic, d))?;
        return convert::intrinsics_from_k(info.width_px, info.height_px, &info.k)
            .map_err(|e| message_err(path, &topic, e.to_string()));
    }
    if let Some(id) = topics.camera_info_text
        && let Some(blob) = first_message(db, path, id)?
    {
        let topic = format!("{stream}/camera_info");
        let text = wire::string(&blob, Dialect::Cdr).map_err(|d| message_err(path, &topic, d))?;
        let mut values: HashMap<&str, &str> = wire::key_values(&text).collect();
        let mut num = |key: &str| -> Result<f64, RecordingError> {
            let v = values.remove(key).ok_or_else(|| message_err(path, &topic, format!("no {key}= in {text:?}")))?;
            v.parse().map_err(|_| message_err(path, &topic, format!("{key}={v:?} is not a number")))
        };
        let (w, h) = (num("width")?, num("height")?);
        let (fx, fy, ppx, ppy) = (num("fx")?, num("fy")?, num("ppx")?, num("ppy")?);
        let size = |v: f64, key: &str| -> Result<u32, RecordingError> {
            if v.fract() == 0.0 && v > 0.0 && v <= f64::from(u32::MAX) {
                Ok(v as u32)
            } else {
                Err(message_err(path, &topic, format!("{key} = {v} is not an image size")))
            }
        };
        return convert::intrinsics(size(w, "width")?, size(h, "height")?, fx, fy, ppx, ppy)
            .map_err(|e| message_err(path, &topic, e.to_string()));
    }
    Err(RecordingError::new(path, Kind::TopicMissing(format!("{stream}/image/camera_info (or {stream}/camera_info)"))))
}

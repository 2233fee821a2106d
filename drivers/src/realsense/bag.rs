//! RealSense ROS1 recordings (`.bag`, ROS bag format 2.0), as librealsense 2.56 and earlier
//! and the RealSense Viewer write them.
//!
//! Container (ROS bag v2.0, wiki.ros.org/Bags/Format/2.0): the magic `#ROSBAG V2.0\n`, a bag
//! header record (`index_pos`, `conn_count`, `chunk_count`), chunk records (uncompressed, bz2 or
//! LZ4) holding connection and message records, then the index section (connections and one
//! chunk-info record per chunk, with the chunk's file offset). The records are read with the
//! `rosbag` crate; this module checks the header first so that an interrupted recording (no
//! index) or a cut file gives an error instead of a crash.
//!
//! Topics (librealsense `ros_topic`, file version 4; facts.md "Recordings"):
//! * `/device_<d>/sensor_<s>/Depth_<i>/image/data`: `sensor_msgs/Image`, encoding `mono16`,
//!   `header.seq` = frame number, `header.stamp` = the frame's device timestamp (ms -> s, ns);
//!   newer SDKs append 4 bytes after the pixels, so pixels are read as `height x step` bytes.
//! * `/device_<d>/sensor_<s>/Depth_<i>/info/camera_info`: `sensor_msgs/CameraInfo`,
//!   `K[0] = fx`, `K[2] = ppx`, `K[4] = fy`, `K[5] = ppy`.
//! * `/device_<d>/sensor_<s>/option/Depth_Units/value` (older files: `Depth Units`):
//!   `std_msgs/Float32`, metres per count.
//!
//! Opening reads every chunk once to index the depth frames and check their headers
//! (size, encoding, step); [`BagRecording::frame`] decompresses the one chunk holding the frame.

use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::{Path, PathBuf};

use dorsal_core::camera::Intrinsics;
use dorsal_core::depth::DepthFrame;
use rosbag::{ChunkRecord, IndexRecord, MessageRecord, RosBag};

use super::convert::{self, ConvertError};
use super::error::{RecordingError, RecordingErrorKind as Kind};
use super::topic::{self, StreamId};
use super::wire::{self, Dialect};
use super::{DepthUnitSource, FrameInfo, StreamSummary};

/// The ROS bag v2.0 magic line.
pub const BAG_MAGIC: &[u8] = b"#ROSBAG V2.0\n";
/// Record op code of the bag header.
const OP_BAG_HEADER: u8 = 0x03;
/// librealsense's option name for metres per depth count.
const DEPTH_UNITS_OPTION: &str = "Depth Units";
/// Bytes read to parse the bag header record (librealsense pads it to 4096 bytes).
const HEADER_READ_BYTES: u64 = 64 * 1024;

/// Where a depth frame lies in the file: chunk (by file offset) and record ordinal in it.
#[derive(Clone, Copy, Debug)]
struct Locator {
    chunk_pos: u64,
    record: usize,
}

/// A depth stream found while indexing: its frames and where they are.
#[derive(Debug, Default)]
struct StreamFrames {
    frames: Vec<FrameInfo>,
    locators: Vec<Locator>,
    /// (width, height, encoding) of each frame header, checked once the intrinsics are known.
    shapes: Vec<(u32, u32, String)>,
}

/// An open ROS1 RealSense recording, indexed on one depth stream.
pub struct BagRecording {
    path: PathBuf,
    bag: RosBag,
    summary: StreamSummary,
    locators: Vec<Locator>,
}

impl std::fmt::Debug for BagRecording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagRecording").field("path", &self.path).field("summary", &self.summary).finish()
    }
}

fn bag_err(path: &Path, detail: impl Into<String>) -> RecordingError {
    RecordingError::new(path, Kind::Bag(detail.into()))
}

/// Maps a `rosbag` error met while reading the chunk at `chunk_pos`.
fn chunk_err(path: &Path, chunk_pos: u64, e: &rosbag::Error) -> RecordingError {
    let kind = match e {
        rosbag::Error::OutOfBounds => Kind::Truncated(format!("chunk at byte {chunk_pos} runs past the chunk section")),
        rosbag::Error::Lz4DecompressionError(_) | rosbag::Error::Bzip2DecompressionError(_) => {
            Kind::Chunk(format!("chunk at byte {chunk_pos}: {e}"))
        }
        rosbag::Error::InvalidRecord => {
            Kind::Chunk(format!("chunk at byte {chunk_pos}: bad record (decompressed size differs from its header?)"))
        }
        other => Kind::Bag(format!("chunk at byte {chunk_pos}: {other}")),
    };
    RecordingError::new(path, kind)
}

/// Checks the bag header record before `rosbag` trusts it: the magic, and an index position
/// inside the file (an interrupted recording leaves `index_pos = 0`; a cut file points past
/// its end).
fn check_header(path: &Path) -> Result<(), RecordingError> {
    let io = |e| RecordingError::new(path, Kind::Io(e));
    let file = std::fs::File::open(path).map_err(io)?;
    let file_len = file.metadata().map_err(io)?.len();
    let mut head = Vec::new();
    file.take(HEADER_READ_BYTES).read_to_end(&mut head).map_err(io)?;
    if !head.starts_with(BAG_MAGIC) {
        return Err(RecordingError::new(path, Kind::UnknownFormat("no '#ROSBAG V2.0' magic line".into())));
    }
    let rest = &head[BAG_MAGIC.len()..];
    let truncated = || RecordingError::new(path, Kind::Truncated("the bag header record is cut short".into()));
    let u32_at = |b: &[u8], at: usize| -> Option<usize> {
        let s = b.get(at..at + 4)?;
        Some(u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as usize)
    };
    let header_len = u32_at(rest, 0).ok_or_else(truncated)?;
    let header = rest.get(4..4 + header_len).ok_or_else(truncated)?;
    let data_len = u32_at(rest, 4 + header_len).ok_or_else(truncated)?;
    let header_end = (BAG_MAGIC.len() + 8 + header_len + data_len) as u64;
    let mut fields = HashMap::new();
    let mut h = header;
    while !h.is_empty() {
        let n = u32_at(h, 0).ok_or_else(|| bag_err(path, "bag header: field length cut short"))?;
        let field = h.get(4..4 + n).ok_or_else(|| bag_err(path, "bag header: field runs past the header"))?;
        let eq = field.iter().position(|&b| b == b'=').ok_or_else(|| bag_err(path, "bag header: field without '='"))?;
        fields.insert(&field[..eq], &field[eq + 1..]);
        h = &h[4 + n..];
    }
    if fields.get(&b"op"[..]) != Some(&&[OP_BAG_HEADER][..]) {
        return Err(bag_err(path, "the first record is not a bag header (op 0x03)"));
    }
    let index_pos = match fields.get(&b"index_pos"[..]) {
        Some(v) if v.len() == 8 => u64::from_le_bytes([v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7]]),
        _ => return Err(bag_err(path, "bag header: index_pos missing or not 8 bytes")),
    };
    if index_pos == 0 {
        return Err(RecordingError::new(
            path,
            Kind::Truncated("the bag has no index (index_pos = 0): the recording was not closed".into()),
        ));
    }
    if index_pos < header_end || index_pos > file_len {
        return Err(RecordingError::new(
            path,
            Kind::Truncated(format!(
                "the bag header puts the index at byte {index_pos}, the file has {file_len} bytes \
                 (chunk section from byte {header_end}): the file is cut short or corrupt"
            )),
        ));
    }
    Ok(())
}

impl BagRecording {
    /// Opens `path` and indexes the depth stream `wanted`, or the first depth stream (lowest
    /// device, sensor, stream index) when `None`.
    pub fn open(path: &Path, wanted: Option<StreamId>) -> Result<Self, RecordingError> {
        check_header(path)?;
        let bag = RosBag::new(path).map_err(|e| bag_err(path, e.to_string()))?;

        // Index section: connections and chunk positions.
        let mut topics: HashMap<u32, String> = HashMap::new();
        let mut chunk_positions = Vec::new();
        for record in bag.index_records() {
            let record = record.map_err(|e| match e {
                rosbag::Error::OutOfBounds => {
                    RecordingError::new(path, Kind::Truncated("the index section is cut short".into()))
                }
                other => bag_err(path, format!("index section: {other}")),
            })?;
            match record {
                IndexRecord::Connection(c) => {
                    topics.insert(c.id, c.topic.to_string());
                }
                IndexRecord::ChunkInfo(ci) => chunk_positions.push(ci.chunk_pos),
                IndexRecord::IndexData(_) => {}
            }
        }
        chunk_positions.sort_unstable();
        chunk_positions.dedup();
        if chunk_positions.is_empty() {
            return Err(bag_err(path, "the index lists no chunks"));
        }

        // Chunks: index depth frames, read intrinsics and depth units.
        let mut streams: BTreeMap<StreamId, StreamFrames> = BTreeMap::new();
        let mut camera_infos: HashMap<StreamId, wire::CameraInfoMsg> = HashMap::new();
        let mut depth_units: HashMap<(u32, u32), f32> = HashMap::new();
        for &chunk_pos in &chunk_positions {
            let mut records = bag.chunk_records();
            records.seek(chunk_pos).map_err(|e| chunk_err(path, chunk_pos, &e))?;
            let chunk = match records.next() {
                Some(Ok(ChunkRecord::Chunk(c))) => c,
                Some(Ok(ChunkRecord::IndexData(_))) => {
                    return Err(bag_err(path, format!("the index points at byte {chunk_pos}, which is not a chunk")));
                }
                Some(Err(e)) => return Err(chunk_err(path, chunk_pos, &e)),
                None => return Err(chunk_err(path, chunk_pos, &rosbag::Error::OutOfBounds)),
            };
            for (record, msg) in chunk.messages().enumerate() {
                let msg = match msg.map_err(|e| chunk_err(path, chunk_pos, &e))? {
                    MessageRecord::Connection(c) => {
                        topics.insert(c.id, c.topic.to_string());
                        continue;
                    }
                    MessageRecord::MessageData(m) => m,
                };
                let Some(topic_name) = topics.get(&msg.conn_id) else {
                    return Err(bag_err(path, format!("message of unknown connection {}", msg.conn_id)));
                };
                let bad = |detail: String| {
                    RecordingError::new(path, Kind::Message { topic: topic_name.clone(), detail })
                };
                if let Some((stream, suffix)) = topic::depth_topic(topic_name) {
                    match suffix {
                        "image/data" => {
                            let img = wire::image(msg.data, Dialect::Ros1).map_err(bad)?;
                            let entry = streams.entry(stream).or_default();
                            entry.frames.push(FrameInfo {
                                timestamp: img.header.stamp,
                                frame_number: u64::from(img.header.seq.unwrap_or(0)),
                            });
                            entry.locators.push(Locator { chunk_pos, record });
                            entry.shapes.push((img.width_px, img.height_px, img.encoding));
                        }
                        "info/camera_info" => {
                            let info = wire::camera_info(msg.data, Dialect::Ros1).map_err(bad)?;
                            camera_infos.entry(stream).or_insert(info);
                        }
                        _ => {}
                    }
                } else if let Some((device, sensor, name)) = topic::option_topic(topic_name)
                    && name == DEPTH_UNITS_OPTION
                {
                    let v = wire::float32(msg.data, Dialect::Ros1).map_err(bad)?;
                    depth_units.entry((device, sensor)).or_insert(v);
                }
            }
        }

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
                    let mut names: Vec<&str> = topics.values().map(String::as_str).collect();
                    names.sort_unstable();
                    return Err(RecordingError::new(path, Kind::NoDepthStream(names.join(", "))));
                }
            },
        };
        let info = camera_infos
            .get(&stream)
            .ok_or_else(|| RecordingError::new(path, Kind::TopicMissing(format!("{stream}/info/camera_info"))))?;
        let intrinsics = convert::intrinsics_from_k(info.width_px, info.height_px, &info.k).map_err(|e| {
            RecordingError::new(
                path,
                Kind::Message { topic: format!("{stream}/info/camera_info"), detail: e.to_string() },
            )
        })?;
        let (depth_unit_m, depth_unit_source) = match depth_units.get(&(stream.device, stream.sensor)) {
            Some(&u) => (u, DepthUnitSource::Recorded),
            None => (DepthFrame::D435_DEPTH_UNIT_M, DepthUnitSource::Default),
        };
        let Some(found) = streams.remove(&stream) else {
            return Err(RecordingError::new(path, Kind::NoDepthStream(String::new())));
        };
        check_shapes(path, &intrinsics, &found.shapes)?;
        let summary = StreamSummary {
            stream,
            depth_streams: available,
            intrinsics,
            depth_unit_m,
            depth_unit_source,
            frames: found.frames,
        };
        Ok(Self { path: path.to_path_buf(), bag, summary, locators: found.locators })
    }

    /// The stream, its intrinsics, depth unit and frame list.
    pub fn summary(&self) -> &StreamSummary {
        &self.summary
    }

    /// Decodes frame `n` (0-based, file order).
    pub fn frame(&self, n: usize) -> Result<DepthFrame, RecordingError> {
        let path = self.path.as_path();
        let count = self.locators.len();
        let (Some(loc), Some(info)) = (self.locators.get(n), self.summary.frames.get(n)) else {
            return Err(RecordingError::new(path, Kind::FrameOutOfRange { index: n, count }));
        };
        let mut records = self.bag.chunk_records();
        records.seek(loc.chunk_pos).map_err(|e| chunk_err(path, loc.chunk_pos, &e))?;
        let chunk = match records.next() {
            Some(Ok(ChunkRecord::Chunk(c))) => c,
            Some(Err(e)) => return Err(chunk_err(path, loc.chunk_pos, &e)),
            _ => return Err(bag_err(path, format!("no chunk at byte {} any more", loc.chunk_pos))),
        };
        let topic = format!("{}/image/data", self.summary.stream);
        let msg = match chunk.messages().nth(loc.record) {
            Some(Ok(MessageRecord::MessageData(m))) => m,
            Some(Err(e)) => return Err(chunk_err(path, loc.chunk_pos, &e)),
            _ => return Err(bag_err(path, format!("frame {n} is no longer in the chunk at byte {}", loc.chunk_pos))),
        };
        let img = wire::image(msg.data, Dialect::Ros1)
            .map_err(|detail| RecordingError::new(path, Kind::Message { topic: topic.clone(), detail }))?;
        let frame_err = |source: ConvertError| RecordingError::new(path, Kind::Frame { frame: n, source });
        if !convert::is_z16_encoding(&img.encoding) {
            return Err(frame_err(ConvertError::Encoding(img.encoding)));
        }
        let image = convert::z16_from_bytes(img.width_px, img.height_px, img.step_bytes as usize, img.big_endian, img.data)
            .map_err(frame_err)?;
        convert::depth_frame(self.summary.intrinsics, image, self.summary.depth_unit_m, info.timestamp, info.frame_number)
            .map_err(frame_err)
    }
}

/// Checks every frame header against the stream's intrinsics and the Z16 encodings, so that a
/// wrong file fails at open rather than at some frame.
fn check_shapes(path: &Path, k: &Intrinsics, shapes: &[(u32, u32, String)]) -> Result<(), RecordingError> {
    for (frame, (w, h, encoding)) in shapes.iter().enumerate() {
        let source = if !convert::is_z16_encoding(encoding) {
            ConvertError::Encoding(encoding.clone())
        } else if (*w, *h) != (k.width_px, k.height_px) {
            ConvertError::ImageSize {
                width_px: *w,
                height_px: *h,
                expected_width_px: k.width_px,
                expected_height_px: k.height_px,
            }
        } else {
            continue;
        };
        return Err(RecordingError::new(path, Kind::Frame { frame, source }));
    }
    Ok(())
}

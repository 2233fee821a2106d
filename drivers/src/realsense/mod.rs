//! Intel RealSense depth sources: recordings made by librealsense (the RealSense Viewer,
//! `rs2::recorder`, `rs-record`) and, behind the cargo feature `realsense`, the live camera.
//!
//! * [`DepthRecording`] opens either recording format, detected from the file's magic bytes:
//!   ROS1 bag v2.0 (`.bag`, librealsense 2.56 and earlier, [`bag`]) or ROS2 rosbag2 SQLite
//!   (`.db3`, librealsense 2.57 and later, [`db3`]). It finds the depth streams from the topic
//!   names (`/device_<d>/sensor_<s>/Depth_<i>/...`, never assumed), reads the stream's intrinsics
//!   and depth unit as recorded, and delivers [`DepthFrame`]s by position or in order.
//! * [`convert`] turns what the SDK delivers into a [`DepthFrame`]; the file readers and the
//!   live camera share it.
//! * `live` (feature `realsense`): a D435 through `realsense-rust`, depth 424 x 240 Z16 at 90 fps
//!   as in the paper (Castro & Dosen 2022, section 2.1), with the device's own intrinsics and
//!   depth unit.
//!
//! The paper's system read its camera through librealsense; the file formats are librealsense's
//! (`src/media/ros` of librealsense: topic names, `file_version` 4) and ROS's (`sensor_msgs`,
//! bag format 2.0, rosbag2 SQLite, `compressed_depth_image_transport`). The fixtures in
//! `drivers/tests/fixtures/realsense/` were written by pyrealsense2 2.55.1 and 2.59.1
//! (`tools/realsense_fixtures.py`).

pub mod bag;
pub mod compressed_depth;
pub mod convert;
pub mod db3;
mod error;
#[cfg(feature = "realsense")]
pub mod live;
mod topic;
mod wire;

use std::io::Read;
use std::path::{Path, PathBuf};

use dorsal_core::camera::Intrinsics;
use dorsal_core::depth::DepthFrame;
use dorsal_core::time::Timestamp;

pub use error::{RecordingError, RecordingErrorKind};
pub use topic::{StreamId, depth_topic, option_topic};

/// Which container a recording uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordingFormat {
    /// ROS1 bag v2.0 (librealsense 2.56 and earlier).
    Ros1Bag,
    /// ROS2 rosbag2 SQLite database (librealsense 2.57 and later).
    Ros2Db3,
}

/// Where the depth unit of a recording comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DepthUnitSource {
    /// Recorded in the file (the sensor's `Depth Units` option or the frame metadata).
    Recorded,
    /// Not in the file: the D435 default, [`DepthFrame::D435_DEPTH_UNIT_M`] (1 mm, facts.md).
    Default,
}

/// One frame of a recording, known without decoding its pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameInfo {
    /// The frame's device timestamp (librealsense `rs2_get_frame_timestamp`, ms -> ns).
    pub timestamp: Timestamp,
    /// The SDK's frame counter.
    pub frame_number: u64,
}

/// What a reader learns about a stream when it opens a file.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamSummary {
    /// The depth stream read.
    pub stream: StreamId,
    /// Every depth stream in the file, in (device, sensor, stream) order.
    pub depth_streams: Vec<StreamId>,
    /// The stream's intrinsics as recorded.
    pub intrinsics: Intrinsics,
    /// Metres per Z16 count.
    pub depth_unit_m: f32,
    /// Whether the depth unit was in the file.
    pub depth_unit_source: DepthUnitSource,
    /// The frames in file order.
    pub frames: Vec<FrameInfo>,
}

/// Formats stream ids for error messages.
fn list_streams(streams: &[StreamId]) -> String {
    if streams.is_empty() {
        return "no depth stream".to_string();
    }
    streams.iter().map(StreamId::to_string).collect::<Vec<_>>().join(", ")
}

/// The reader behind a [`DepthRecording`].
#[derive(Debug)]
enum Reader {
    Bag(bag::BagRecording),
    Db3(db3::Db3Recording),
}

/// A RealSense depth recording, either format, indexed on one depth stream.
///
/// ```no_run
/// use dorsal_drivers::realsense::DepthRecording;
/// let rec = DepthRecording::open("session.bag")?;
/// println!("{} frames, fx = {} px", rec.frame_count(), rec.intrinsics().fx_px);
/// for frame in rec.iter() {
///     let frame = frame?;
///     println!("{} ns: {:.0} % valid", frame.timestamp.as_ns(), 100.0 * frame.valid_fraction());
/// }
/// # Ok::<(), dorsal_drivers::realsense::RecordingError>(())
/// ```
#[derive(Debug)]
pub struct DepthRecording {
    path: PathBuf,
    reader: Reader,
}

/// Bytes read to tell the formats apart.
const MAGIC_BYTES: u64 = 16;

impl DepthRecording {
    /// Opens a recording and its first depth stream (lowest device, sensor, stream index).
    /// The format is detected from the magic bytes; a directory (a rosbag2 folder) is opened
    /// through the one `.db3` file in it.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, RecordingError> {
        Self::open_with(path.as_ref(), None)
    }

    /// Opens a recording on a given depth stream.
    pub fn open_stream(path: impl AsRef<Path>, stream: StreamId) -> Result<Self, RecordingError> {
        Self::open_with(path.as_ref(), Some(stream))
    }

    fn open_with(path: &Path, stream: Option<StreamId>) -> Result<Self, RecordingError> {
        let path = resolve_path(path)?;
        let reader = match detect_format(&path)? {
            RecordingFormat::Ros1Bag => Reader::Bag(bag::BagRecording::open(&path, stream)?),
            RecordingFormat::Ros2Db3 => Reader::Db3(db3::Db3Recording::open(&path, stream)?),
        };
        Ok(Self { path, reader })
    }

    /// The file read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The container format.
    pub fn format(&self) -> RecordingFormat {
        match self.reader {
            Reader::Bag(_) => RecordingFormat::Ros1Bag,
            Reader::Db3(_) => RecordingFormat::Ros2Db3,
        }
    }

    /// Stream, intrinsics, depth unit and frame list.
    pub fn summary(&self) -> &StreamSummary {
        match &self.reader {
            Reader::Bag(r) => r.summary(),
            Reader::Db3(r) => r.summary(),
        }
    }

    /// The depth stream read.
    pub fn stream(&self) -> StreamId {
        self.summary().stream
    }

    /// The stream's intrinsics as recorded.
    pub fn intrinsics(&self) -> Intrinsics {
        self.summary().intrinsics
    }

    /// Metres per Z16 count.
    pub fn depth_unit_m(&self) -> f32 {
        self.summary().depth_unit_m
    }

    /// Number of depth frames.
    pub fn frame_count(&self) -> usize {
        self.summary().frames.len()
    }

    /// Timestamp and frame number of every frame, in file order.
    pub fn frame_infos(&self) -> &[FrameInfo] {
        &self.summary().frames
    }

    /// The frames' device timestamps, in file order.
    pub fn timestamps(&self) -> impl Iterator<Item = Timestamp> + '_ {
        self.summary().frames.iter().map(|f| f.timestamp)
    }

    /// Decodes frame `n` (0-based).
    pub fn frame(&self, n: usize) -> Result<DepthFrame, RecordingError> {
        match &self.reader {
            Reader::Bag(r) => r.frame(n),
            Reader::Db3(r) => r.frame(n),
        }
    }

    /// The frames in file order.
    pub fn iter(&self) -> Frames<'_> {
        Frames { recording: self, next: 0 }
    }
}

impl<'a> IntoIterator for &'a DepthRecording {
    type Item = Result<DepthFrame, RecordingError>;
    type IntoIter = Frames<'a>;

    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

/// Iterator over the frames of a [`DepthRecording`], decoding one at a time.
#[derive(Debug)]
pub struct Frames<'a> {
    recording: &'a DepthRecording,
    next: usize,
}

impl Iterator for Frames<'_> {
    type Item = Result<DepthFrame, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.recording.frame_count() {
            return None;
        }
        let n = self.next;
        self.next += 1;
        Some(self.recording.frame(n))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.recording.frame_count().saturating_sub(self.next);
        (left, Some(left))
    }
}

impl ExactSizeIterator for Frames<'_> {}

/// A rosbag2 folder is opened through its single `.db3` file; other paths are kept.
fn resolve_path(path: &Path) -> Result<PathBuf, RecordingError> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    let entries = std::fs::read_dir(path).map_err(|e| RecordingError::new(path, RecordingErrorKind::Io(e)))?;
    let mut db3: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "db3"))
        .collect();
    db3.sort();
    match db3.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(RecordingError::new(
            path,
            RecordingErrorKind::UnknownFormat("a folder without a .db3 file".into()),
        )),
        _ => Err(RecordingError::new(
            path,
            RecordingErrorKind::UnknownFormat(format!("a folder with {} .db3 files; name one", db3.len())),
        )),
    }
}

/// Tells the formats apart by their first bytes.
pub fn detect_format(path: &Path) -> Result<RecordingFormat, RecordingError> {
    let io = |e| RecordingError::new(path, RecordingErrorKind::Io(e));
    let mut head = Vec::new();
    std::fs::File::open(path).map_err(io)?.take(MAGIC_BYTES).read_to_end(&mut head).map_err(io)?;
    if head.starts_with(bag::BAG_MAGIC) {
        return Ok(RecordingFormat::Ros1Bag);
    }
    if head.starts_with(db3::SQLITE_MAGIC) {
        return Ok(RecordingFormat::Ros2Db3);
    }
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let expected = match ext {
        "bag" => "a .bag file should start with '#ROSBAG V2.0'",
        "db3" => "a .db3 file should start with 'SQLite format 3'",
        _ => "expected a ROS1 .bag or a ROS2 .db3 file",
    };
    let shown: String = head.iter().map(|&b| if b.is_ascii_graphic() { b as char } else { '.' }).collect();
    Err(RecordingError::new(
        path,
        RecordingErrorKind::UnknownFormat(format!("{expected}; it starts with {shown:?} ({} bytes read)", head.len())),
    ))
}

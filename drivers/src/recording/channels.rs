//! Every channel of a Dorsal session recording, in one place: topic, message encoding, schema,
//! nominal rate, and the record types Dorsal defines for them. `docs/recording-format.md`
//! documents the same list field by field; [`Channel::ALL`] is the source of truth.
//!
//! Channel and schema ids are fixed ([`Channel::id`], [`Channel::schema_id`]): a file cut off
//! after its first chunk can still be decoded by topic even if a later chunk lost its channel
//! records, and two recordings of the same messages are byte-identical (see the writer).
//!
//! Encodings:
//! - `json` messages with a `jsonschema` schema (MCAP well-known encodings), used by every
//!   Dorsal channel except the depth stream and by the Foxglove well-known schemas
//!   (`foxglove.RawImage`, ...), so the file opens in Foxglove / Lichtblick with a 3-D view.
//! - `dorsal.z16` for `/dorsal/depth/z16`: the raw depth frame in a small binary layout
//!   ([`encode_depth_z16`]), compact and bit-exact, read back by Dorsal's replay.

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use dorsal_core::camera::Intrinsics;
use dorsal_core::control::trial::TrialSummary;
use dorsal_core::depth::DepthFrame;
use dorsal_core::geometry::Isometry3;
use dorsal_core::perception::aimed_face::AimedFace;
use dorsal_core::perception::model_select::ModelFit;
use dorsal_core::perception::pipeline::{PerceptionResult, SegmentSummary, StageTimings, TargetSummary};
use dorsal_core::shapes::{ModelKind, Primitive};
use dorsal_core::time::Timestamp;

use super::RecordingError;
use super::foxglove;

/// MCAP message encoding of JSON channels (MCAP registry, well-known message encodings).
pub const JSON_ENCODING: &str = "json";
/// MCAP schema encoding of JSON Schema schemas (MCAP registry).
pub const JSONSCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of the compact depth channel (Dorsal's own, see [`encode_depth_z16`]).
pub const Z16_ENCODING: &str = "dorsal.z16";
/// Frame id of the camera frame (x right, y down, z forward), as Foxglove sees it.
pub const CAMERA_FRAME_ID: &str = "camera";
/// Frame id of the socket (forearm) frame.
pub const SOCKET_FRAME_ID: &str = "socket";
/// Frame id of the simulated room.
pub const WORLD_FRAME_ID: &str = "world";

/// One channel of a session recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Channel {
    /// Raw depth frames, every frame (90 Hz on the D435 at 424 x 240), [`Z16_ENCODING`].
    DepthZ16,
    /// Intrinsics and depth unit ([`CameraInfoRecord`]), written with the first frame and
    /// whenever they change.
    CameraInfo,
    /// The hand's state ([`dorsal_core::hand::HandState`]), 100 Hz.
    HandState,
    /// The two EMG channels, counts and normalised ([`EmgRecord`]), 100 Hz.
    Emg,
    /// Velocity commands sent to the hand ([`dorsal_core::hand::VelocityCommand`]), 100 Hz.
    Command,
    /// Perception results ([`PerceptionRecord`]), one per processed frame (5-16 Hz, paper 3).
    Perception,
    /// Grasp decisions before the filters, with the tree path ([`DecisionRecord`]).
    DecisionRaw,
    /// Grasp decisions after the filters ([`DecisionRecord`]).
    DecisionFiltered,
    /// Controller mode transitions ([`dorsal_core::control::mode::ModeEvent`]).
    ControllerMode,
    /// Parameter changes ([`ParamChange`]).
    ParamChange,
    /// Trial events ([`TrialEvent`]).
    Trial,
    /// Bookmarks with a note ([`Bookmark`]).
    Bookmark,
    /// Depth as `foxglove.RawImage` (`16UC1`) for viewing, at a lower rate than the raw stream.
    FoxgloveDepthImage,
    /// Intrinsics as `foxglove.CameraCalibration`, with every Foxglove depth image.
    FoxgloveCalibration,
    /// The (voxelised) cloud coloured by segment, `foxglove.PointCloud`.
    FoxgloveCloud,
    /// Fitted primitive, crop box and aimed face, `foxglove.SceneUpdate`.
    FoxgloveScene,
    /// `world_from_socket` and `socket_from_camera`, `foxglove.FrameTransform`.
    FoxgloveTransform,
}

/// What a channel is, as written into the MCAP channel and schema records.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChannelSpec {
    /// MCAP topic.
    pub topic: &'static str,
    /// MCAP message encoding.
    pub message_encoding: &'static str,
    /// Schema name (`""` = schemaless, schema id 0).
    pub schema_name: &'static str,
    /// Schema encoding (`""` when schemaless).
    pub schema_encoding: &'static str,
    /// Nominal rate, human readable (documentation and channel metadata).
    pub rate: &'static str,
    /// One line on what the channel holds.
    pub description: &'static str,
}

impl Channel {
    /// Every channel, in id order.
    pub const ALL: [Self; 17] = [
        Self::DepthZ16,
        Self::CameraInfo,
        Self::HandState,
        Self::Emg,
        Self::Command,
        Self::Perception,
        Self::DecisionRaw,
        Self::DecisionFiltered,
        Self::ControllerMode,
        Self::ParamChange,
        Self::Trial,
        Self::Bookmark,
        Self::FoxgloveDepthImage,
        Self::FoxgloveCalibration,
        Self::FoxgloveCloud,
        Self::FoxgloveScene,
        Self::FoxgloveTransform,
    ];

    /// The channel's description.
    pub fn spec(self) -> ChannelSpec {
        let dorsal = |topic, schema_name, rate, description| ChannelSpec {
            topic,
            message_encoding: JSON_ENCODING,
            schema_name,
            schema_encoding: JSONSCHEMA_ENCODING,
            rate,
            description,
        };
        match self {
            Self::DepthZ16 => ChannelSpec {
                topic: "/dorsal/depth/z16",
                message_encoding: Z16_ENCODING,
                schema_name: "",
                schema_encoding: "",
                rate: "every frame (90 Hz)",
                description: "raw Z16 depth frames, little-endian, with intrinsics, depth unit, index",
            },
            Self::CameraInfo => dorsal(
                "/dorsal/camera/info",
                "dorsal.CameraInfo",
                "first frame and on change",
                "intrinsics and depth unit",
            ),
            Self::HandState => dorsal("/dorsal/hand/state", "dorsal.HandState", "100 Hz", "hand state"),
            Self::Emg => dorsal("/dorsal/emg", "dorsal.Emg", "100 Hz", "EMG counts and normalised values"),
            Self::Command => {
                dorsal("/dorsal/hand/command", "dorsal.VelocityCommand", "100 Hz", "velocity commands sent")
            }
            Self::Perception => dorsal(
                "/dorsal/perception/result",
                "dorsal.PerceptionResult",
                "per processed frame (5-16 Hz)",
                "segments, fits with scores, chosen model, aimed face, timings",
            ),
            Self::DecisionRaw => dorsal(
                "/dorsal/decision/raw",
                "dorsal.DecisionRaw",
                "per processed frame",
                "grasp decision before the filters, with the tree path",
            ),
            Self::DecisionFiltered => dorsal(
                "/dorsal/decision/filtered",
                "dorsal.DecisionFiltered",
                "per processed frame",
                "grasp decision after the moving averages and the vote",
            ),
            Self::ControllerMode => {
                dorsal("/dorsal/control/mode", "dorsal.ModeEvent", "on event", "controller mode transitions")
            }
            Self::ParamChange => {
                dorsal("/dorsal/params", "dorsal.ParamChange", "on event", "parameter changes")
            }
            Self::Trial => dorsal("/dorsal/trial", "dorsal.TrialEvent", "on event", "trial events"),
            Self::Bookmark => {
                dorsal("/dorsal/bookmark", "dorsal.Bookmark", "on event", "bookmarks with a note")
            }
            Self::FoxgloveDepthImage => dorsal(
                "/camera/depth/image",
                "foxglove.RawImage",
                "10 Hz (WriterParams::foxglove_image_interval_ns)",
                "depth for viewing, 16UC1, data base64",
            ),
            Self::FoxgloveCalibration => dorsal(
                "/camera/depth/calibration",
                "foxglove.CameraCalibration",
                "with every /camera/depth/image",
                "intrinsics for Foxglove",
            ),
            Self::FoxgloveCloud => dorsal(
                "/perception/cloud",
                "foxglove.PointCloud",
                "per processed frame",
                "voxelised cloud coloured by segment",
            ),
            Self::FoxgloveScene => dorsal(
                "/perception/scene",
                "foxglove.SceneUpdate",
                "per processed frame",
                "fitted primitive, crop box, aimed face",
            ),
            Self::FoxgloveTransform => dorsal(
                "/tf",
                "foxglove.FrameTransform",
                "per hand state or on change",
                "world_from_socket and socket_from_camera",
            ),
        }
    }

    /// MCAP topic.
    pub fn topic(self) -> &'static str {
        self.spec().topic
    }

    /// The channel with this topic.
    pub fn from_topic(topic: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.topic() == topic)
    }

    /// Position in [`Channel::ALL`].
    pub fn index(self) -> usize {
        Self::ALL.iter().position(|&c| c == self).unwrap_or(0)
    }

    /// Fixed MCAP channel id (position in [`Channel::ALL`] plus one).
    pub fn id(self) -> u16 {
        self.index() as u16 + 1
    }

    /// The channel with this fixed id.
    pub fn from_id(id: u16) -> Option<Self> {
        (id as usize).checked_sub(1).and_then(|i| Self::ALL.get(i).copied())
    }

    /// Fixed MCAP schema id (same as the channel id), or 0 for a schemaless channel.
    pub fn schema_id(self) -> u16 {
        if self.spec().schema_name.is_empty() { 0 } else { self.id() }
    }

    /// True for channels whose messages are JSON.
    pub fn is_json(self) -> bool {
        self.spec().message_encoding == JSON_ENCODING
    }

    /// The JSON Schema of the channel's messages (`None` for the schemaless depth channel).
    pub fn schema(self) -> Option<Value> {
        Some(match self {
            Self::DepthZ16 => return None,
            Self::CameraInfo => camera_info_schema(),
            Self::HandState => hand_state_schema(),
            Self::Emg => emg_schema(),
            Self::Command => command_schema(),
            Self::Perception => perception_schema(),
            Self::DecisionRaw => decision_schema(raw_decision_schema(), "GraspDecision, before the filters"),
            Self::DecisionFiltered => {
                decision_schema(filtered_decision_schema(), "FilteredDecision, after the filters")
            }
            Self::ControllerMode => mode_event_schema(),
            Self::ParamChange => param_change_schema(),
            Self::Trial => trial_schema(),
            Self::Bookmark => bookmark_schema(),
            Self::FoxgloveDepthImage => foxglove::raw_image_schema(),
            Self::FoxgloveCalibration => foxglove::camera_calibration_schema(),
            Self::FoxgloveCloud => foxglove::point_cloud_schema(),
            Self::FoxgloveScene => foxglove::scene_update_schema(),
            Self::FoxgloveTransform => foxglove::frame_transform_schema(),
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Record types Dorsal defines for its channels.

/// `/dorsal/camera/info`: the camera's intrinsics and depth unit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraInfoRecord {
    /// Time of the first frame with these values.
    pub timestamp: Timestamp,
    /// Pinhole intrinsics, pixels.
    pub intrinsics: Intrinsics,
    /// Metres per Z16 count.
    pub depth_unit_m: f32,
}

/// `/dorsal/emg`: the two EMG channels Dorsal uses.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EmgRecord {
    /// When they were measured.
    pub timestamp: Timestamp,
    /// Raw counts 0-856, `[flexor, extensor]`.
    pub counts: [u16; 2],
    /// Smoothed and normalised, `[flexor, extensor]` in `[0, 1]`; `None` before calibration.
    pub normalised: Option<[f32; 2]>,
}

/// `/dorsal/perception/result`: what the pipeline made of one frame (paper 2.3), summarised
/// with the pipeline's own types ([`dorsal_core::perception::pipeline::PerceptionResult`]
/// without the per-voxel segmentation), plus what the stage was given for the frame, so that
/// a replay can run the same frame again ([`PerceptionRecord::seed`],
/// [`PerceptionRecord::socket_from_camera`], [`PerceptionRecord::params_generation`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerceptionRecord {
    /// The frame's timestamp (capture time).
    pub timestamp: Timestamp,
    /// The frame's index.
    pub frame_index: u64,
    /// When the result was ready (`None` when unknown).
    #[serde(default)]
    pub produced_at: Option<Timestamp>,
    /// The wrist angle perception was told for the frame, radians (NaN = unknown, written as
    /// `null`).
    #[serde(default = "nan", deserialize_with = "nullable_f32")]
    pub wrist_rad: f32,
    /// `socket_from_camera` the frame was perceived with (from the wrist angle, paper 2.3).
    #[serde(default)]
    pub socket_from_camera: Isometry3,
    /// The RANSAC seed the pipeline used for this frame (the frame's fork of the session seed).
    #[serde(default)]
    pub seed: u64,
    /// Where the primitive came from: `"pipeline"` or `"truth"` (simulated ground truth).
    #[serde(default = "pipeline_source")]
    pub source: String,
    /// The ground-truth primitive the frame carried, when the source is `"truth"`.
    #[serde(default)]
    pub truth: Option<Primitive>,
    /// The ground-truth aimed face, when the source is `"truth"` and the target is a cuboid.
    #[serde(default)]
    pub truth_face: Option<AimedFace>,
    /// How many parameter updates the stage had applied before this frame (the `n`-th
    /// `/dorsal/params` update is the `n`-th applied).
    #[serde(default)]
    pub params_generation: u64,
    /// Segments above the minimum size.
    pub segments: Vec<SegmentSummary>,
    /// The target segment, or `None`.
    pub target: Option<TargetSummary>,
    /// One fit per model that could be fitted.
    pub fits: Vec<ModelFit>,
    /// The chosen model.
    pub chosen: Option<ModelKind>,
    /// The aimed cuboid face when the chosen model is a cuboid.
    pub face: Option<AimedFace>,
    /// Why the decision refused the primitive, if it did.
    #[serde(default)]
    pub decision_error: Option<String>,
    /// Stage timings.
    pub timings: StageTimings,
}

fn nan() -> f32 {
    f32::NAN
}

fn pipeline_source() -> String {
    "pipeline".into()
}

fn nullable_f32<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::NAN))
}

impl PerceptionRecord {
    /// The summary of a pipeline result for frame `frame_index` (inputs left at their
    /// defaults: the caller fills in what it knows).
    pub fn from_result(result: &PerceptionResult, frame_index: u64) -> Self {
        Self {
            timestamp: result.timestamp,
            frame_index,
            produced_at: None,
            wrist_rad: f32::NAN,
            socket_from_camera: Isometry3::IDENTITY,
            seed: 0,
            source: pipeline_source(),
            truth: None,
            truth_face: None,
            params_generation: 0,
            segments: result.segments.clone(),
            target: result.target,
            fits: result.fits.clone(),
            chosen: result.model().map(|m| m.primitive.kind()),
            face: result.face,
            decision_error: None,
            timings: result.timings,
        }
    }

    /// The chosen model's fit, if any.
    pub fn chosen_fit(&self) -> Option<&ModelFit> {
        let kind = self.chosen?;
        self.fits.iter().find(|f| f.primitive.kind() == kind)
    }
}

/// `/dorsal/decision/raw` and `/dorsal/decision/filtered`: a decision of any serialisable type
/// (normally `dorsal_core::decision::GraspDecision` before and `FilteredDecision` after the
/// filters) with the time of the frame it was decided on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DecisionRecord<T> {
    /// The frame's timestamp.
    pub timestamp: Timestamp,
    /// The decision.
    pub decision: T,
}

/// `/dorsal/params`: one parameter change.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamChange {
    /// When it took effect.
    pub timestamp: Timestamp,
    /// Dotted path of the parameter, e.g. `"decision.size_offset_mm"`.
    pub name: String,
    /// Value before (`null` when unknown).
    pub old: Value,
    /// Value after.
    pub new: Value,
    /// Who changed it, e.g. `"gui"`, `"cli"`, `"script"`.
    pub source: String,
}

/// What happened in a trial.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialEventKind {
    /// The experimenter's start command (paper 2.7).
    Start,
    /// The user took over (wrist-extension EMG command).
    Takeover,
    /// The object was released (loss of contact force, the beep).
    Release,
    /// The trial ended with its summary.
    End,
    /// The trial was abandoned.
    Abort,
    /// Any other event of the session's event log (user phases, object contact, link, mode);
    /// `note` is `<source>/<kind>` with `: <detail>` when there is one.
    Event,
}

/// `/dorsal/trial`: one trial event.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialEvent {
    /// When it happened.
    pub timestamp: Timestamp,
    /// Trial number within the session.
    pub trial: u32,
    /// What happened.
    pub kind: TrialEventKind,
    /// Object id from Table 1 (e.g. `"07"`) or scene (`"A"`), if known.
    pub object: Option<String>,
    /// The trial's measurements so far (TAT etc.), if any.
    pub summary: Option<TrialSummary>,
    /// Free text.
    pub note: String,
}

/// `/dorsal/bookmark`: a moment worth coming back to.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Bookmark {
    /// When it was set.
    pub timestamp: Timestamp,
    /// What the user wrote.
    pub note: String,
}

// ---------------------------------------------------------------------------------------------
// The compact depth layout.

/// Magic at the start of a `dorsal.z16` message.
pub const Z16_MAGIC: [u8; 4] = *b"DZ16";
/// Layout version written.
pub const Z16_VERSION: u16 = 1;
/// Header length of version 1, bytes; the pixels follow.
pub const Z16_HEADER_LEN: usize = 56;

/// How the pixels of a `dorsal.z16` message are laid out (header field `filter`, u32 at
/// offset 36). Both are lossless; the filter only helps the chunk compressor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthFilter {
    /// Code 0: the counts as little-endian u16, row-major.
    Raw,
    /// Code 1: each count minus its prediction, the left neighbour (for the first pixel of a
    /// row the pixel above; for the very first pixel 0), as a wrapping i16 residual `r`,
    /// zigzag-mapped to `u = (r << 1) ^ (r >> 15)` (0, -1, 1, -2, ... become 0, 1, 2, 3, ...),
    /// then split into two planes: the low bytes of all pixels, then the high bytes. Depth
    /// changes by a few counts between neighbours, so `u` is small and its high byte almost
    /// always 0: zstd packs this far better than the raw counts (measured in
    /// `docs/recording-format.md`).
    #[default]
    DeltaPlanes,
}

impl DepthFilter {
    /// The header code.
    pub fn code(self) -> u32 {
        match self {
            Self::Raw => 0,
            Self::DeltaPlanes => 1,
        }
    }

    /// From the header code.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(Self::Raw),
            1 => Some(Self::DeltaPlanes),
            _ => None,
        }
    }
}

/// Encodes a depth frame as a `dorsal.z16` message: a 56-byte little-endian header (magic
/// `DZ16`, version u16, header length u16, width u32, height u32, fx, fy, ppx, ppy f32 pixels,
/// depth unit f32 metres, filter u32 ([`DepthFilter::code`]), frame index u64, timestamp u64
/// ns) followed by the `width * height` counts laid out by `filter` (`2 * width * height`
/// bytes). Every value is kept bit-exact.
pub fn encode_depth_z16(frame: &DepthFrame, filter: DepthFilter) -> Vec<u8> {
    let k = &frame.intrinsics;
    let n = frame.z16.len();
    let mut out = Vec::with_capacity(Z16_HEADER_LEN + 2 * n);
    out.extend_from_slice(&Z16_MAGIC);
    out.extend_from_slice(&Z16_VERSION.to_le_bytes());
    out.extend_from_slice(&(Z16_HEADER_LEN as u16).to_le_bytes());
    out.extend_from_slice(&k.width_px.to_le_bytes());
    out.extend_from_slice(&k.height_px.to_le_bytes());
    for v in [k.fx_px, k.fy_px, k.ppx_px, k.ppy_px, frame.depth_unit_m] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&filter.code().to_le_bytes());
    out.extend_from_slice(&frame.frame_index.to_le_bytes());
    out.extend_from_slice(&frame.timestamp.as_ns().to_le_bytes());
    match filter {
        DepthFilter::Raw => {
            for &d in &frame.z16 {
                out.extend_from_slice(&d.to_le_bytes());
            }
        }
        DepthFilter::DeltaPlanes => {
            let w = (k.width_px as usize).max(1);
            out.resize(Z16_HEADER_LEN + 2 * n, 0);
            let (lo, hi) = out[Z16_HEADER_LEN..].split_at_mut(n);
            for (i, &d) in frame.z16.iter().enumerate() {
                let pred = if i % w != 0 {
                    frame.z16[i - 1]
                } else if i >= w {
                    frame.z16[i - w]
                } else {
                    0
                };
                let [l, h] = zigzag(d.wrapping_sub(pred)).to_le_bytes();
                lo[i] = l;
                hi[i] = h;
            }
        }
    }
    out
}

/// Zigzag map of a wrapping residual: `r` read as i16, then `(r << 1) ^ (r >> 15)`.
fn zigzag(residual: u16) -> u16 {
    let r = residual as i16;
    ((r << 1) ^ (r >> 15)) as u16
}

/// Inverse of [`zigzag`].
fn unzigzag(u: u16) -> u16 {
    (u >> 1) ^ 0u16.wrapping_sub(u & 1)
}

fn read_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn read_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn read_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// Decodes a `dorsal.z16` message back into the frame, bit-exact. Errors name the field.
pub fn decode_depth_z16(bytes: &[u8]) -> Result<DepthFrame, RecordingError> {
    let bad = |problem: String| RecordingError::Decode { topic: Channel::DepthZ16.topic().into(), problem };
    if bytes.len() < Z16_HEADER_LEN {
        return Err(bad(format!("{} bytes, shorter than the {Z16_HEADER_LEN}-byte header", bytes.len())));
    }
    if bytes[0..4] != Z16_MAGIC {
        return Err(bad("magic is not DZ16".into()));
    }
    let version = read_u16(bytes, 4);
    if version != Z16_VERSION {
        return Err(bad(format!("layout version {version}, only {Z16_VERSION} is known")));
    }
    let header_len = read_u16(bytes, 6) as usize;
    if header_len < Z16_HEADER_LEN || header_len > bytes.len() {
        return Err(bad(format!("header_len = {header_len} is out of range")));
    }
    let f = |at| f32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    let intrinsics = Intrinsics {
        width_px: read_u32(bytes, 8),
        height_px: read_u32(bytes, 12),
        fx_px: f(16),
        fy_px: f(20),
        ppx_px: f(24),
        ppy_px: f(28),
    };
    let depth_unit_m = f(32);
    let code = read_u32(bytes, 36);
    let filter = DepthFilter::from_code(code).ok_or_else(|| bad(format!("filter = {code} is unknown")))?;
    let frame_index = read_u64(bytes, 40);
    let timestamp = Timestamp::from_ns(read_u64(bytes, 48));
    let pixels = &bytes[header_len..];
    let n = intrinsics.pixel_count();
    if n.checked_mul(2) != Some(pixels.len()) {
        return Err(bad(format!(
            "{} pixel bytes for {}x{} (expected {})",
            pixels.len(),
            intrinsics.width_px,
            intrinsics.height_px,
            n.saturating_mul(2)
        )));
    }
    let z16: Vec<u16> = match filter {
        DepthFilter::Raw => pixels.chunks_exact(2).map(|p| u16::from_le_bytes([p[0], p[1]])).collect(),
        DepthFilter::DeltaPlanes => {
            let w = (intrinsics.width_px as usize).max(1);
            let (lo, hi) = pixels.split_at(n);
            let mut z = Vec::with_capacity(n);
            for i in 0..n {
                let pred = if i % w != 0 {
                    z[i - 1]
                } else if i >= w {
                    z[i - w]
                } else {
                    0
                };
                z.push(unzigzag(u16::from_le_bytes([lo[i], hi[i]])).wrapping_add(pred));
            }
            z
        }
    };
    DepthFrame::new(intrinsics, z16, depth_unit_m, timestamp, frame_index).map_err(|e| bad(e.0))
}

// ---------------------------------------------------------------------------------------------
// JSON Schemas of the Dorsal channels. They describe the serde shape of the record types;
// every number's unit is in its name and in its description.

fn num(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn int(description: &str) -> Value {
    json!({ "type": "integer", "minimum": 0, "description": description })
}

fn boolean(description: &str) -> Value {
    json!({ "type": "boolean", "description": description })
}

fn string(description: &str) -> Value {
    json!({ "type": "string", "description": description })
}

fn nullable(mut v: Value) -> Value {
    if let Some(t) = v.get("type").cloned() {
        v["type"] = json!([t, "null"]);
    }
    v
}

fn vec3(description: &str) -> Value {
    json!({ "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3,
            "description": description })
}

fn object(title: &str, description: &str, properties: Value) -> Value {
    json!({ "title": title, "description": description, "type": "object", "properties": properties })
}

/// Dorsal's `Timestamp`: `{"ns": u64}` nanoseconds since the session epoch.
pub fn timestamp_schema() -> Value {
    json!({ "type": "object", "title": "dorsal.Timestamp",
            "description": "nanoseconds since the session epoch",
            "properties": { "ns": { "type": "integer", "minimum": 0 } } })
}

fn intrinsics_schema() -> Value {
    object(
        "dorsal.Intrinsics",
        "pinhole intrinsics, pixels; x right, y down, z forward",
        json!({
            "width_px": int("image width, pixels"),
            "height_px": int("image height, pixels"),
            "fx_px": num("focal length x, pixels"),
            "fy_px": num("focal length y, pixels"),
            "ppx_px": num("principal point x, pixels"),
            "ppy_px": num("principal point y, pixels"),
        }),
    )
}

fn camera_info_schema() -> Value {
    object(
        "dorsal.CameraInfo",
        "depth camera intrinsics and depth unit",
        json!({
            "timestamp": timestamp_schema(),
            "intrinsics": intrinsics_schema(),
            "depth_unit_m": num("metres per Z16 count"),
        }),
    )
}

fn hand_state_schema() -> Value {
    object(
        "dorsal.HandState",
        "the hand's state as reported, physical units",
        json!({
            "timestamp": timestamp_schema(),
            "wrist_rad": num("wrist angle, radians, pronation positive"),
            "aperture_mm": num("aperture between thumb and fingers, millimetres"),
            "grasp_type": { "type": "string", "enum": ["palmar", "lateral"] },
            "thumb_in_transition": boolean("true while the thumb moves between grips"),
            "grip_force_n": num("grip force, newtons"),
            "main_drive_raw": int("main drive position byte 0-255"),
            "emg_counts": { "type": "array", "items": { "type": "integer" }, "minItems": 8, "maxItems": 8,
                            "description": "eight EMG channels, counts 0-856" },
        }),
    )
}

fn emg_schema() -> Value {
    object(
        "dorsal.Emg",
        "the two EMG channels [flexor, extensor]",
        json!({
            "timestamp": timestamp_schema(),
            "counts": { "type": "array", "items": { "type": "integer" }, "minItems": 2, "maxItems": 2,
                        "description": "raw counts 0-856, [flexor, extensor]" },
            "normalised": { "type": ["array", "null"], "items": { "type": "number" },
                            "description": "smoothed, normalised to [0, 1]; null before calibration" },
        }),
    )
}

fn command_schema() -> Value {
    let ch = |d: &str| num(&format!("{d}, fraction of full speed [0, 1]"));
    object(
        "dorsal.VelocityCommand",
        "velocity command sent to the hand",
        json!({
            "timestamp": timestamp_schema(),
            "palmar_close": ch("close in palmar grip"),
            "palmar_open": ch("open in palmar grip"),
            "lateral_close": ch("close in lateral grip"),
            "lateral_open": ch("open in lateral grip"),
            "pronation": ch("turn towards pronation"),
            "supination": ch("turn towards supination"),
            "flexion": ch("wrist flexion"),
            "extension": ch("wrist extension"),
        }),
    )
}

fn primitive_schema() -> Value {
    object(
        "dorsal.Primitive",
        "a fitted primitive, tagged by kind; camera frame, metres",
        json!({
            "kind": { "type": "string", "enum": ["sphere", "cylinder", "cuboid"] },
            "center_m": vec3("centre, metres"),
            "radius_m": num("sphere / cylinder radius, metres"),
            "axis": vec3("cylinder axis, unit"),
            "length_m": num("cylinder length, metres"),
            "axes": { "type": "array", "items": vec3("unit axis"), "description": "cuboid axes" },
            "dims_m": vec3("cuboid edge lengths along its axes, metres"),
        }),
    )
}

fn aimed_face_schema() -> Value {
    nullable(object(
        "dorsal.AimedFace",
        "the cuboid face the socket z axis points at; camera frame",
        json!({
            "normal_axis": int("which cuboid axis is the normal (0-2)"),
            "center_m": vec3("face centre, metres"),
            "normal": vec3("outward unit normal"),
            "length_axis": vec3("longer edge direction"),
            "width_axis": vec3("shorter edge direction"),
            "length_m": num("longer edge, metres"),
            "width_m": num("shorter edge, metres"),
            "hit_m": vec3("where the socket z axis meets the face plane, metres"),
        }),
    ))
}

fn perception_schema() -> Value {
    object(
        "dorsal.PerceptionResult",
        "perception result of one frame (paper 2.3)",
        json!({
            "timestamp": timestamp_schema(),
            "frame_index": int("index of the depth frame"),
            "produced_at": nullable(timestamp_schema()),
            "wrist_rad": nullable(num("wrist angle perception was told, radians (null = unknown)")),
            "socket_from_camera": object("dorsal.Isometry3", "socket_from_camera of the frame", json!({
                "rotation": { "type": "array", "items": { "type": "number" }, "minItems": 4, "maxItems": 4,
                              "description": "unit quaternion [x, y, z, w]" },
                "translation_m": vec3("camera origin in the socket frame, metres"),
            })),
            "seed": int("RANSAC seed used for this frame"),
            "source": { "type": "string", "enum": ["pipeline", "truth"] },
            "truth": nullable(primitive_schema()),
            "truth_face": aimed_face_schema(),
            "params_generation": int("parameter updates applied before this frame"),
            "decision_error": { "type": ["string", "null"], "description": "why the decision refused the primitive" },
            "segments": { "type": "array", "items": object("dorsal.Segment", "one segment", json!({
                "label": int("LCCP label"),
                "points": int("voxels"),
                "centroid_m": vec3("centroid, metres, camera frame"),
            })) },
            "target": nullable(object("dorsal.Target", "the target segment", json!({
                "segment": int("index into segments"),
                "label": int("LCCP label"),
                "points": int("voxels"),
                "centroid_m": vec3("centroid, metres, camera frame"),
                "aim_distance_m": num("centroid distance from the aim point on X'Y', metres"),
            }))),
            "fits": { "type": "array", "items": object("dorsal.Fit", "one fitted model", json!({
                "primitive": primitive_schema(),
                "score": num("selection score [0, 1]"),
                "inlier_fraction": num("fraction of points within the inlier distance"),
                "inliers": int("number of inliers"),
                "rms_m": num("RMS inlier distance, metres"),
                "cuboid_faces": int("planes a cuboid was fitted from (1-3; 1 = thin object); 0 otherwise"),
            })) },
            "chosen": { "type": ["string", "null"], "enum": ["sphere", "cylinder", "cuboid", null] },
            "face": aimed_face_schema(),
            "timings": object("dorsal.Timings", "wall time per stage", json!({
                "crop_ms": num("crop box, ms"),
                "voxel_ms": num("voxel grid, ms"),
                "segment_ms": num("normals, supervoxels, LCCP, ms"),
                "target_ms": num("target selection, ms"),
                "fit_ms": num("RANSAC fits, model choice, aimed face, ms"),
                "total_ms": num("everything, ms"),
            })),
        }),
    )
}

fn raw_decision_schema() -> Value {
    object(
        "dorsal.GraspDecision",
        "decision for one primitive (paper 2.4)",
        json!({
            "model": { "type": "string", "enum": ["sphere", "cylinder", "cuboid"] },
            "grasp_type": { "type": "string", "enum": ["palmar", "lateral"] },
            "grasp_dim_m": num("grasping dimension d or w, metres"),
            "length_m": nullable(num("length l the tree compared, metres")),
            "approach": { "type": ["string", "null"], "enum": ["frontal", "top", null] },
            "size_mm": num("grasp size (x2), millimetres"),
            "size_clamped": boolean("size clamped to the aperture"),
            "wrist_rad": num("wrist reference (x1), radians, pronation positive"),
            "wrist_required_rad": num("wrist angle before clamping, radians"),
            "wrist_flipped": boolean("direction flipped by 180 deg"),
            "wrist_clamped": boolean("wrist reference clamped into the range"),
            "direction_socket": vec3("grasp direction, socket frame, unit"),
            "direction_source": string("where the direction came from"),
            "path": { "type": "array", "description": "the rules evaluated, in order",
                      "items": object("dorsal.RuleFired", "value <comparison> threshold gave outcome", json!({
                          "rule": string("which rule"),
                          "value": num("measured value, SI unit"),
                          "threshold": num("threshold, SI unit"),
                          "unit": { "type": "string", "enum": ["metre", "radian"] },
                          "comparison": { "type": "string", "enum": ["less", "greater"] },
                          "outcome": boolean("whether the comparison held"),
                      })) },
            "fallbacks": { "type": "array", "items": { "type": "string" }, "description": "fallbacks taken" },
        }),
    )
}

fn filtered_decision_schema() -> Value {
    object(
        "dorsal.FilteredDecision",
        "smoothed reference: moving average of 20 (wrist, size), vote of 10 (type), paper 2.4",
        json!({
            "timestamp": timestamp_schema(),
            "grasp_type": { "type": "string", "enum": ["palmar", "lateral"] },
            "vote": object("dorsal.Vote", "majority vote", json!({
                "winner": string("winning grasp type"),
                "votes": int("votes for the winner"),
                "margin": int("winner minus strongest other"),
                "total": int("samples in the window"),
            })),
            "size_mm": num("mean grasp size, millimetres"),
            "wrist_rad": num("mean wrist reference, radians"),
            "wrist_clamped": boolean("mean wrist line outside the range"),
            "wrist_concentration": num("mean resultant length of the wrist samples, 0..1"),
        }),
    )
}

fn decision_schema(inner: Value, description: &str) -> Value {
    object("dorsal.Decision", description, json!({ "timestamp": timestamp_schema(), "decision": inner }))
}

fn mode_event_schema() -> Value {
    let modes = json!(["autonomous", "volitional", "holding", "released", "stopped"]);
    object(
        "dorsal.ModeEvent",
        "one controller mode transition",
        json!({
            "timestamp": timestamp_schema(),
            "from": { "type": "string", "enum": modes.clone() },
            "to": { "type": "string", "enum": modes },
            "cause": object("dorsal.ModeCause", "why, tagged by `cause`", json!({
                "cause": string("extension_command, grip_force, contact_released, relaxed, cancelled, stop_pressed, stop_released"),
                "contact_lost_at": timestamp_schema(),
            })),
            "hand": nullable(hand_state_schema()),
        }),
    )
}

fn param_change_schema() -> Value {
    object(
        "dorsal.ParamChange",
        "one parameter change",
        json!({
            "timestamp": timestamp_schema(),
            "name": string("dotted parameter path"),
            "old": { "description": "value before (any JSON; null when unknown)" },
            "new": { "description": "value after (any JSON)" },
            "source": string("who changed it"),
        }),
    )
}

fn trial_schema() -> Value {
    let opt_secs = |d: &str| nullable(num(d));
    object(
        "dorsal.TrialEvent",
        "one trial event (paper 2.6-2.7)",
        json!({
            "timestamp": timestamp_schema(),
            "trial": int("trial number in the session"),
            "kind": { "type": "string", "enum": ["start", "takeover", "release", "end", "abort", "event"] },
            "object": { "type": ["string", "null"], "description": "object (Table 1) or scene id" },
            "summary": nullable(object("dorsal.TrialSummary", "what the trial measured", json!({
                "started_at": nullable(timestamp_schema()),
                "takeover_at": nullable(timestamp_schema()),
                "takeover_secs": opt_secs("start to takeover, seconds"),
                "takeovers": int("takeovers in the trial"),
                "contact_lost_at": nullable(timestamp_schema()),
                "tat_secs": opt_secs("time to accomplish the task, seconds"),
            }))),
            "note": string("free text"),
        }),
    )
}

fn bookmark_schema() -> Value {
    object(
        "dorsal.Bookmark",
        "a bookmark",
        json!({ "timestamp": timestamp_schema(), "note": string("what the user wrote") }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_topics_and_schemas_are_consistent() {
        for (i, c) in Channel::ALL.into_iter().enumerate() {
            assert_eq!(c.index(), i);
            assert_eq!(Channel::from_id(c.id()), Some(c));
            assert_eq!(Channel::from_topic(c.topic()), Some(c));
            assert_eq!(c.schema().is_some(), c.schema_id() != 0, "{c:?}");
            if let Some(s) = c.schema() {
                assert_eq!(s["type"], "object", "{c:?}");
                assert!(c.is_json());
            }
        }
        assert_eq!(Channel::from_id(0), None);
        assert_eq!(Channel::from_id(99), None);
        let mut topics: Vec<_> = Channel::ALL.iter().map(|c| c.topic()).collect();
        topics.sort_unstable();
        topics.dedup();
        assert_eq!(topics.len(), Channel::ALL.len());
    }

    #[test]
    fn zigzag_is_a_bijection() {
        assert_eq!(zigzag(0), 0);
        assert_eq!(zigzag(u16::MAX), 1, "-1");
        assert_eq!(zigzag(1), 2);
        assert_eq!(zigzag(0x8000), u16::MAX, "i16::MIN");
        for v in 0..=u16::MAX {
            assert_eq!(unzigzag(zigzag(v)), v);
        }
    }

    #[test]
    fn z16_rejects_bad_messages() {
        let k = Intrinsics { width_px: 2, height_px: 2, fx_px: 1.0, fy_px: 1.0, ppx_px: 1.0, ppy_px: 1.0 };
        let f = DepthFrame::new(k, vec![1, 2, 3, 65535], 0.001, Timestamp::from_ns(5), 7).expect("valid");
        for filter in [DepthFilter::Raw, DepthFilter::DeltaPlanes] {
            assert_eq!(decode_depth_z16(&encode_depth_z16(&f, filter)).expect("round trip"), f);
        }
        let b = encode_depth_z16(&f, DepthFilter::DeltaPlanes);
        let mut unknown = b.clone();
        unknown[36] = 9;
        assert!(decode_depth_z16(&unknown).unwrap_err().to_string().contains("filter"));
        assert!(decode_depth_z16(&b[..b.len() - 1]).is_err());
        assert!(decode_depth_z16(&b[..10]).is_err());
        let mut bad = b.clone();
        bad[0] = b'X';
        assert!(decode_depth_z16(&bad).unwrap_err().to_string().contains("magic"));
        let mut huge = b.clone();
        huge[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
        huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode_depth_z16(&huge).is_err());
    }
}

//! Foxglove well-known schemas in their JSON encoding, so a Dorsal session opens in Foxglove or
//! Lichtblick with a useful 3-D view: `foxglove.RawImage` (depth, `16UC1`),
//! `foxglove.CameraCalibration`, `foxglove.PointCloud` (the cloud coloured by segment),
//! `foxglove.SceneUpdate` (fitted primitive, crop box, aimed face) and `foxglove.FrameTransform`.
//!
//! Conventions followed (Foxglove documentation, "Message schemas" and "Custom schema
//! encodings"): schema encoding `jsonschema`, message encoding `json`, schema names exactly
//! `foxglove.<Name>`; times are `{"sec", "nsec"}`; `bytes` fields are base64 strings (standard
//! alphabet with `=` padding) marked `"contentEncoding": "base64"` in the schema; colours are
//! `r, g, b, a` in `[0, 1]`; a `FrameTransform` gives the child frame's pose in the parent frame
//! (`parent_from_child` in Dorsal's naming). The schemas below are written for the fields
//! Dorsal fills; Foxglove accepts them because it keys on the schema name.

use glam::{Mat3, Quat, Vec3};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use dorsal_core::camera::Intrinsics;
use dorsal_core::depth::DepthFrame;
use dorsal_core::geometry::Isometry3;
use dorsal_core::perception::aimed_face::AimedFace;
use dorsal_core::shapes::Primitive;
use dorsal_core::time::Timestamp;

use super::channels::{CAMERA_FRAME_ID, SOCKET_FRAME_ID, WORLD_FRAME_ID};

// ---------------------------------------------------------------------------------------------
// Inputs the caller gives the writer.

/// A named frame of reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Frame {
    /// The simulated room (z up).
    World,
    /// The prosthesis socket (forearm).
    Socket,
    /// The depth camera on the back of the hand.
    Camera,
}

impl Frame {
    /// The frame id written into Foxglove messages.
    pub fn id(self) -> &'static str {
        match self {
            Self::World => WORLD_FRAME_ID,
            Self::Socket => SOCKET_FRAME_ID,
            Self::Camera => CAMERA_FRAME_ID,
        }
    }

    /// Parses a frame id.
    pub fn from_id(id: &str) -> Option<Self> {
        [Self::World, Self::Socket, Self::Camera].into_iter().find(|f| f.id() == id)
    }
}

/// A rigid transform to publish: `parent_from_child` (e.g. `world_from_socket`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransformRecord {
    /// When the transform held.
    pub timestamp: Timestamp,
    /// The parent frame.
    pub parent: Frame,
    /// The child frame.
    pub child: Frame,
    /// Maps child-frame points into the parent frame (metres).
    pub parent_from_child: Isometry3,
}

/// A cloud with one segment label per point, for `foxglove.PointCloud`.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentedCloud {
    /// When the points were captured.
    pub timestamp: Timestamp,
    /// The frame the points are in.
    pub frame: Frame,
    /// Points, metres; non-finite points are left out of the message.
    pub points_m: Vec<Vec3>,
    /// One label per point ([`SegmentedCloud::UNLABELLED`] = no segment); when the lengths
    /// differ, missing labels count as unlabelled.
    pub labels: Vec<u32>,
    /// The target segment's label, drawn opaque (others are drawn at [`SEGMENT_ALPHA`]).
    pub target_label: Option<u32>,
}

impl SegmentedCloud {
    /// Label of points in no segment.
    pub const UNLABELLED: u32 = u32::MAX;
}

/// An axis-aligned box in a frame (the perception crop box).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CropBoxMarker {
    /// Smallest corner, metres.
    pub min_m: Vec3,
    /// Largest corner, metres.
    pub max_m: Vec3,
}

/// What to draw in the 3-D scene for one processed frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneMarkers {
    /// The frame's timestamp.
    pub timestamp: Timestamp,
    /// The frame the shapes are in (normally the camera frame).
    pub frame: Frame,
    /// The fitted primitive, or `None` (a previously drawn one is deleted).
    pub primitive: Option<Primitive>,
    /// The crop box, or `None`.
    pub crop_box: Option<CropBoxMarker>,
    /// The aimed cuboid face, or `None`.
    pub face: Option<AimedFace>,
}

/// Opacity of non-target segments in the cloud.
pub const SEGMENT_ALPHA: u8 = 160;
/// Thickness of the aimed-face plate drawn in the scene, metres (thin enough to sit on the
/// cuboid's face, thick enough to be seen edge-on).
pub const FACE_PLATE_THICKNESS_M: f32 = 0.001;
/// Diameter of the marker at the aimed face's hit point, metres.
pub const HIT_MARKER_DIAMETER_M: f32 = 0.006;
/// Crop-box line thickness, screen pixels.
pub const CROP_LINE_PX: f32 = 1.5;

// Colours (r, g, b, a in [0, 1]) of the scene entities.
const PRIMITIVE_COLOR: [f32; 4] = [0.1, 0.8, 0.3, 0.45];
const FACE_COLOR: [f32; 4] = [1.0, 0.55, 0.0, 0.8];
const HIT_COLOR: [f32; 4] = [1.0, 0.1, 0.1, 1.0];
const CROP_COLOR: [f32; 4] = [0.7, 0.7, 0.7, 1.0];

/// `foxglove.NumericType` codes used in the point cloud's fields.
const NUMERIC_UINT8: u32 = 1;
/// See [`NUMERIC_UINT8`].
const NUMERIC_UINT32: u32 = 5;
/// See [`NUMERIC_UINT8`].
const NUMERIC_FLOAT32: u32 = 7;
/// `foxglove.LineType::LINE_LIST`: individual segments 0-1, 2-3, ...
const LINE_LIST: u32 = 2;
/// `foxglove.SceneEntityDeletionType::MATCHING_ID`.
const DELETE_MATCHING_ID: u32 = 0;

/// Entity ids in `/perception/scene`.
pub const ENTITY_PRIMITIVE: &str = "primitive";
/// See [`ENTITY_PRIMITIVE`].
pub const ENTITY_CROP_BOX: &str = "crop_box";
/// See [`ENTITY_PRIMITIVE`].
pub const ENTITY_FACE: &str = "aimed_face";

// ---------------------------------------------------------------------------------------------
// base64 (RFC 4648, standard alphabet, padded), as Foxglove expects for JSON `bytes` fields.

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Encodes bytes as standard padded base64.
pub fn base64_encode(bytes: &[u8]) -> String {
    let mut out = Vec::with_capacity(bytes.len().div_ceil(3) * 4);
    let mut chunks = bytes.chunks_exact(3);
    for c in &mut chunks {
        let n = (u32::from(c[0]) << 16) | (u32::from(c[1]) << 8) | u32::from(c[2]);
        out.extend_from_slice(&[
            B64[(n >> 18) as usize & 63],
            B64[(n >> 12) as usize & 63],
            B64[(n >> 6) as usize & 63],
            B64[n as usize & 63],
        ]);
    }
    match *chunks.remainder() {
        [a] => {
            let n = u32::from(a) << 16;
            out.extend_from_slice(&[B64[(n >> 18) as usize & 63], B64[(n >> 12) as usize & 63], b'=', b'=']);
        }
        [a, b] => {
            let n = (u32::from(a) << 16) | (u32::from(b) << 8);
            out.extend_from_slice(&[
                B64[(n >> 18) as usize & 63],
                B64[(n >> 12) as usize & 63],
                B64[(n >> 6) as usize & 63],
                b'=',
            ]);
        }
        _ => {}
    }
    // Every byte pushed is from the ASCII alphabet or '='.
    String::from_utf8(out).unwrap_or_default()
}

fn b64_value(c: u8) -> Option<u32> {
    Some(match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => return None,
    } as u32)
}

/// Decodes standard padded base64; `None` on any malformed input.
pub fn base64_decode(text: &str) -> Option<Vec<u8>> {
    let b = text.as_bytes();
    if !b.len().is_multiple_of(4) {
        return None;
    }
    let mut out = Vec::with_capacity(b.len() / 4 * 3);
    let quads = b.len() / 4;
    for (qi, q) in b.chunks_exact(4).enumerate() {
        let last = qi + 1 == quads;
        let pad = if last { q.iter().rev().take_while(|&&c| c == b'=').count() } else { 0 };
        if pad > 2 {
            return None;
        }
        let mut n = 0u32;
        for (i, &c) in q.iter().enumerate() {
            let v = if i >= 4 - pad { 0 } else { b64_value(c)? };
            n = (n << 6) | v;
        }
        let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&bytes[..3 - pad]);
    }
    Some(out)
}

// ---------------------------------------------------------------------------------------------
// Message builders.

/// A Foxglove time `{"sec", "nsec"}` from a timestamp (seconds saturate at `u32::MAX`).
pub fn time_json(t: Timestamp) -> Value {
    let ns = t.as_ns();
    json!({ "sec": (ns / 1_000_000_000).min(u64::from(u32::MAX)), "nsec": ns % 1_000_000_000 })
}

fn vec3_json(v: Vec3) -> Value {
    json!({ "x": v.x, "y": v.y, "z": v.z })
}

fn quat_json(q: Quat) -> Value {
    json!({ "x": q.x, "y": q.y, "z": q.z, "w": q.w })
}

fn pose_json(position: Vec3, orientation: Quat) -> Value {
    json!({ "position": vec3_json(position), "orientation": quat_json(orientation) })
}

fn color_json(c: [f32; 4]) -> Value {
    json!({ "r": c[0], "g": c[1], "b": c[2], "a": c[3] })
}

#[derive(Serialize)]
struct RawImageMsg<'a> {
    timestamp: Value,
    frame_id: &'a str,
    width: u32,
    height: u32,
    encoding: &'a str,
    step: u32,
    data: String,
}

/// `foxglove.RawImage` of a depth frame: encoding `16UC1` (little endian), step `2 * width`,
/// data = the Z16 counts as little-endian bytes, base64. Decoding `data` gives back the exact
/// counts.
pub fn raw_image_json(frame: &DepthFrame) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(frame.z16.len() * 2);
    for &d in &frame.z16 {
        bytes.extend_from_slice(&d.to_le_bytes());
    }
    let msg = RawImageMsg {
        timestamp: time_json(frame.timestamp),
        frame_id: CAMERA_FRAME_ID,
        width: frame.intrinsics.width_px,
        height: frame.intrinsics.height_px,
        encoding: "16UC1",
        step: frame.intrinsics.width_px.saturating_mul(2),
        data: base64_encode(&bytes),
    };
    serde_json::to_vec(&msg).unwrap_or_default()
}

/// `foxglove.CameraCalibration` of the depth stream (no distortion: the D435 depth stream is
/// rectified; `plumb_bob` with zero coefficients).
pub fn camera_calibration_json(timestamp: Timestamp, k: &Intrinsics) -> Vec<u8> {
    let (fx, fy, cx, cy) = (k.fx_px, k.fy_px, k.ppx_px, k.ppy_px);
    let msg = json!({
        "timestamp": time_json(timestamp),
        "frame_id": CAMERA_FRAME_ID,
        "width": k.width_px,
        "height": k.height_px,
        "distortion_model": "plumb_bob",
        "D": [0.0, 0.0, 0.0, 0.0, 0.0],
        "K": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "P": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    });
    serde_json::to_vec(&msg).unwrap_or_default()
}

/// `foxglove.FrameTransform`: the child frame's pose in the parent frame.
pub fn frame_transform_json(t: &TransformRecord) -> Vec<u8> {
    let msg = json!({
        "timestamp": time_json(t.timestamp),
        "parent_frame_id": t.parent.id(),
        "child_frame_id": t.child.id(),
        "translation": vec3_json(t.parent_from_child.translation_m),
        "rotation": quat_json(t.parent_from_child.rotation),
    });
    serde_json::to_vec(&msg).unwrap_or_default()
}

/// Reads a `foxglove.FrameTransform` message back (as written by [`frame_transform_json`]).
pub fn parse_frame_transform(json: &[u8]) -> Option<TransformRecord> {
    let v: Value = serde_json::from_slice(json).ok()?;
    let f = |o: &Value, k: &str| o.get(k).and_then(Value::as_f64).map(|x| x as f32);
    let t = &v["translation"];
    let r = &v["rotation"];
    let sec = v["timestamp"]["sec"].as_u64()?;
    let nsec = v["timestamp"]["nsec"].as_u64()?;
    Some(TransformRecord {
        timestamp: Timestamp::from_ns(sec.saturating_mul(1_000_000_000).saturating_add(nsec)),
        parent: Frame::from_id(v["parent_frame_id"].as_str()?)?,
        child: Frame::from_id(v["child_frame_id"].as_str()?)?,
        parent_from_child: Isometry3 {
            rotation: Quat::from_xyzw(f(r, "x")?, f(r, "y")?, f(r, "z")?, f(r, "w")?),
            translation_m: Vec3::new(f(t, "x")?, f(t, "y")?, f(t, "z")?),
        },
    })
}

/// Colour of a segment label: hues spread by the golden angle so neighbouring labels differ,
/// full saturation; unlabelled points are grey. Deterministic.
pub fn segment_color(label: u32) -> [u8; 3] {
    if label == SegmentedCloud::UNLABELLED {
        return [128, 128, 128];
    }
    // The golden angle as a fraction of a turn, (3 - sqrt 5) / 2.
    const GOLDEN_TURN: f64 = 0.381_966_011_250_105;
    let h = (f64::from(label) * GOLDEN_TURN).fract() * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    let to = |c: f64| (c * 255.0).round() as u8;
    [to(r), to(g), to(b)]
}

/// Bytes per point in the `foxglove.PointCloud` Dorsal writes: x, y, z f32 (offsets 0, 4, 8),
/// red, green, blue, alpha u8 (12-15), segment label u32 (16).
pub const CLOUD_POINT_STRIDE: usize = 20;

/// `foxglove.PointCloud` of a segmented cloud. Non-finite points are skipped.
pub fn point_cloud_json(cloud: &SegmentedCloud) -> Vec<u8> {
    let mut data = Vec::with_capacity(cloud.points_m.len() * CLOUD_POINT_STRIDE);
    for (i, p) in cloud.points_m.iter().enumerate() {
        if !p.is_finite() {
            continue;
        }
        let label = cloud.labels.get(i).copied().unwrap_or(SegmentedCloud::UNLABELLED);
        let [r, g, b] = segment_color(label);
        let a = if cloud.target_label == Some(label) { 255 } else { SEGMENT_ALPHA };
        for c in [p.x, p.y, p.z] {
            data.extend_from_slice(&c.to_le_bytes());
        }
        data.extend_from_slice(&[r, g, b, a]);
        data.extend_from_slice(&label.to_le_bytes());
    }
    let msg = json!({
        "timestamp": time_json(cloud.timestamp),
        "frame_id": cloud.frame.id(),
        "pose": pose_json(Vec3::ZERO, Quat::IDENTITY),
        "point_stride": CLOUD_POINT_STRIDE,
        "fields": [
            { "name": "x", "offset": 0, "type": NUMERIC_FLOAT32 },
            { "name": "y", "offset": 4, "type": NUMERIC_FLOAT32 },
            { "name": "z", "offset": 8, "type": NUMERIC_FLOAT32 },
            { "name": "red", "offset": 12, "type": NUMERIC_UINT8 },
            { "name": "green", "offset": 13, "type": NUMERIC_UINT8 },
            { "name": "blue", "offset": 14, "type": NUMERIC_UINT8 },
            { "name": "alpha", "offset": 15, "type": NUMERIC_UINT8 },
            { "name": "segment", "offset": 16, "type": NUMERIC_UINT32 },
        ],
        "data": base64_encode(&data),
    });
    serde_json::to_vec(&msg).unwrap_or_default()
}

/// A right-handed orthonormal rotation whose columns follow `a` and `b` (Gram-Schmidt), so a
/// slightly non-orthogonal fit still gives a valid quaternion; identity when degenerate.
fn rotation_from_axes(a: Vec3, b: Vec3) -> Quat {
    let x = a.normalize_or_zero();
    let y = (b - x * x.dot(b)).normalize_or_zero();
    if x == Vec3::ZERO || y == Vec3::ZERO {
        return Quat::IDENTITY;
    }
    Quat::from_mat3(&Mat3::from_cols(x, y, x.cross(y))).normalize()
}

fn entity(timestamp: Timestamp, frame: Frame, id: &str, mut prims: Value) -> Value {
    let mut e = json!({
        "timestamp": time_json(timestamp),
        "frame_id": frame.id(),
        "id": id,
        "lifetime": { "sec": 0, "nsec": 0 },
        "frame_locked": true,
        "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": [], "models": [],
    });
    if let (Some(e), Some(p)) = (e.as_object_mut(), prims.as_object_mut()) {
        e.append(p);
    }
    e
}

fn primitive_entity(timestamp: Timestamp, frame: Frame, p: &Primitive) -> Value {
    let color = color_json(PRIMITIVE_COLOR);
    let prims = match p {
        Primitive::Sphere(s) => {
            let d = s.radius_m * 2.0;
            json!({ "spheres": [{ "pose": pose_json(s.center_m, Quat::IDENTITY),
                                  "size": vec3_json(Vec3::splat(d)), "color": color }] })
        }
        Primitive::Cylinder(c) => {
            let d = c.radius_m * 2.0;
            let q = Quat::from_rotation_arc(Vec3::Z, c.axis.get());
            json!({ "cylinders": [{ "pose": pose_json(c.center_m, q),
                                    "size": vec3_json(Vec3::new(d, d, c.length_m)),
                                    "bottom_scale": 1.0, "top_scale": 1.0, "color": color }] })
        }
        Primitive::Cuboid(b) => {
            let q = rotation_from_axes(b.axes[0].get(), b.axes[1].get());
            json!({ "cubes": [{ "pose": pose_json(b.center_m, q),
                                "size": vec3_json(Vec3::from_array(b.dims_m)), "color": color }] })
        }
    };
    entity(timestamp, frame, ENTITY_PRIMITIVE, prims)
}

fn crop_entity(timestamp: Timestamp, frame: Frame, b: &CropBoxMarker) -> Value {
    let (lo, hi) = (b.min_m.min(b.max_m), b.min_m.max(b.max_m));
    let corner = |i: u32| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    };
    // The 12 edges join corners differing in one bit.
    let mut points = Vec::with_capacity(24);
    for i in 0..8u32 {
        for bit in [1u32, 2, 4] {
            if i & bit == 0 {
                points.push(vec3_json(corner(i)));
                points.push(vec3_json(corner(i | bit)));
            }
        }
    }
    entity(
        timestamp,
        frame,
        ENTITY_CROP_BOX,
        json!({ "lines": [{ "type": LINE_LIST, "pose": pose_json(Vec3::ZERO, Quat::IDENTITY),
                            "thickness": CROP_LINE_PX, "scale_invariant": true, "points": points,
                            "color": color_json(CROP_COLOR), "colors": [], "indices": [] }] }),
    )
}

fn face_entity(timestamp: Timestamp, frame: Frame, f: &AimedFace) -> Value {
    let q = rotation_from_axes(f.length_axis.get(), f.width_axis.get());
    entity(
        timestamp,
        frame,
        ENTITY_FACE,
        json!({
            "cubes": [{ "pose": pose_json(f.center_m, q),
                        "size": vec3_json(Vec3::new(f.length_m, f.width_m, FACE_PLATE_THICKNESS_M)),
                        "color": color_json(FACE_COLOR) }],
            "spheres": [{ "pose": pose_json(f.hit_m, Quat::IDENTITY),
                          "size": vec3_json(Vec3::splat(HIT_MARKER_DIAMETER_M)),
                          "color": color_json(HIT_COLOR) }],
        }),
    )
}

/// `foxglove.SceneUpdate` for one frame: entities `primitive`, `crop_box` and `aimed_face`;
/// an absent one is deleted (deletion type `MATCHING_ID` = 0) so stale shapes disappear.
pub fn scene_update_json(s: &SceneMarkers) -> Vec<u8> {
    let mut entities = Vec::new();
    let mut deletions = Vec::new();
    let mut delete = |id: &str| {
        deletions.push(json!({ "timestamp": time_json(s.timestamp), "type": DELETE_MATCHING_ID, "id": id }))
    };
    match &s.primitive {
        Some(p) => entities.push(primitive_entity(s.timestamp, s.frame, p)),
        None => delete(ENTITY_PRIMITIVE),
    }
    match &s.crop_box {
        Some(b) => entities.push(crop_entity(s.timestamp, s.frame, b)),
        None => delete(ENTITY_CROP_BOX),
    }
    match &s.face {
        Some(f) => entities.push(face_entity(s.timestamp, s.frame, f)),
        None => delete(ENTITY_FACE),
    }
    serde_json::to_vec(&json!({ "deletions": deletions, "entities": entities })).unwrap_or_default()
}

// ---------------------------------------------------------------------------------------------
// JSON Schemas (field names and types from the Foxglove schema reference).

fn time_schema(description: &str) -> Value {
    json!({ "type": "object", "title": "time", "description": description, "properties": {
        "sec": { "type": "integer", "minimum": 0 },
        "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 } } })
}

fn xyz_schema(title: &str) -> Value {
    json!({ "type": "object", "title": title, "properties": {
        "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } } })
}

fn quat_schema() -> Value {
    json!({ "type": "object", "title": "foxglove.Quaternion", "properties": {
        "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" },
        "w": { "type": "number" } } })
}

fn pose_schema() -> Value {
    json!({ "type": "object", "title": "foxglove.Pose", "properties": {
        "position": xyz_schema("foxglove.Vector3"), "orientation": quat_schema() } })
}

fn color_schema() -> Value {
    json!({ "type": "object", "title": "foxglove.Color", "properties": {
        "r": { "type": "number" }, "g": { "type": "number" }, "b": { "type": "number" },
        "a": { "type": "number" } } })
}

fn bytes_schema(description: &str) -> Value {
    json!({ "type": "string", "contentEncoding": "base64", "description": description })
}

fn numbers(n: usize) -> Value {
    json!({ "type": "array", "items": { "type": "number" }, "minItems": n, "maxItems": n })
}

/// Schema of `foxglove.RawImage`.
pub fn raw_image_schema() -> Value {
    json!({ "title": "foxglove.RawImage", "description": "A raw image", "type": "object", "properties": {
        "timestamp": time_schema("Timestamp of image"),
        "frame_id": { "type": "string" },
        "width": { "type": "integer", "minimum": 0 },
        "height": { "type": "integer", "minimum": 0 },
        "encoding": { "type": "string", "description": "16UC1: little-endian u16 depth counts" },
        "step": { "type": "integer", "minimum": 0, "description": "bytes per row" },
        "data": bytes_schema("Raw image data"),
    } })
}

/// Schema of `foxglove.CameraCalibration`.
pub fn camera_calibration_schema() -> Value {
    json!({ "title": "foxglove.CameraCalibration", "description": "Camera calibration parameters",
            "type": "object", "properties": {
        "timestamp": time_schema("Timestamp of calibration data"),
        "frame_id": { "type": "string" },
        "width": { "type": "integer", "minimum": 0 },
        "height": { "type": "integer", "minimum": 0 },
        "distortion_model": { "type": "string" },
        "D": { "type": "array", "items": { "type": "number" } },
        "K": numbers(9),
        "R": numbers(9),
        "P": numbers(12),
    } })
}

/// Schema of `foxglove.FrameTransform`.
pub fn frame_transform_schema() -> Value {
    json!({ "title": "foxglove.FrameTransform", "description": "A transform between two reference frames",
            "type": "object", "properties": {
        "timestamp": time_schema("Timestamp of transform"),
        "parent_frame_id": { "type": "string" },
        "child_frame_id": { "type": "string" },
        "translation": xyz_schema("foxglove.Vector3"),
        "rotation": quat_schema(),
    } })
}

/// Schema of `foxglove.PointCloud`.
pub fn point_cloud_schema() -> Value {
    json!({ "title": "foxglove.PointCloud", "description": "A collection of N-dimensional points",
            "type": "object", "properties": {
        "timestamp": time_schema("Timestamp of point cloud"),
        "frame_id": { "type": "string" },
        "pose": pose_schema(),
        "point_stride": { "type": "integer", "minimum": 0 },
        "fields": { "type": "array", "items": { "type": "object", "title": "foxglove.PackedElementField",
            "properties": {
                "name": { "type": "string" },
                "offset": { "type": "integer", "minimum": 0 },
                "type": { "type": "integer", "title": "foxglove.NumericType",
                          "description": "UNKNOWN 0, UINT8 1, INT8 2, UINT16 3, INT16 4, UINT32 5, INT32 6, FLOAT32 7, FLOAT64 8" } } } },
        "data": bytes_schema("Point data, interpreted using fields"),
    } })
}

/// Schema of `foxglove.SceneUpdate` (the primitives Dorsal uses: cubes, spheres, cylinders,
/// lines; the other arrays are written empty).
pub fn scene_update_schema() -> Value {
    let arr = |items: Value| json!({ "type": "array", "items": items });
    let cube = json!({ "type": "object", "title": "foxglove.CubePrimitive", "properties": {
        "pose": pose_schema(), "size": xyz_schema("foxglove.Vector3"), "color": color_schema() } });
    let sphere = json!({ "type": "object", "title": "foxglove.SpherePrimitive", "properties": {
        "pose": pose_schema(), "size": xyz_schema("foxglove.Vector3"), "color": color_schema() } });
    let cylinder = json!({ "type": "object", "title": "foxglove.CylinderPrimitive", "properties": {
        "pose": pose_schema(), "size": xyz_schema("foxglove.Vector3"),
        "bottom_scale": { "type": "number" }, "top_scale": { "type": "number" }, "color": color_schema() } });
    let line = json!({ "type": "object", "title": "foxglove.LinePrimitive", "properties": {
        "type": { "type": "integer", "description": "LINE_STRIP 0, LINE_LOOP 1, LINE_LIST 2" },
        "pose": pose_schema(), "thickness": { "type": "number" }, "scale_invariant": { "type": "boolean" },
        "points": arr(xyz_schema("foxglove.Point3")), "color": color_schema(), "colors": arr(color_schema()),
        "indices": arr(json!({ "type": "integer", "minimum": 0 })) } });
    let any_obj = json!({ "type": "object" });
    let entity = json!({ "type": "object", "title": "foxglove.SceneEntity", "properties": {
        "timestamp": time_schema("Timestamp of the entity"),
        "frame_id": { "type": "string" },
        "id": { "type": "string" },
        "lifetime": { "type": "object", "title": "duration", "properties": {
            "sec": { "type": "integer" }, "nsec": { "type": "integer", "minimum": 0 } } },
        "frame_locked": { "type": "boolean" },
        "metadata": arr(json!({ "type": "object", "title": "foxglove.KeyValuePair", "properties": {
            "key": { "type": "string" }, "value": { "type": "string" } } })),
        "arrows": arr(any_obj.clone()), "cubes": arr(cube), "spheres": arr(sphere),
        "cylinders": arr(cylinder), "lines": arr(line), "triangles": arr(any_obj.clone()),
        "texts": arr(any_obj.clone()), "models": arr(any_obj) } });
    let deletion = json!({ "type": "object", "title": "foxglove.SceneEntityDeletion", "properties": {
        "timestamp": time_schema("Only matching entities earlier than this are deleted"),
        "type": { "type": "integer", "description": "MATCHING_ID 0, ALL 1" },
        "id": { "type": "string" } } });
    json!({ "title": "foxglove.SceneUpdate", "description": "An update to the entities displayed in a 3D scene",
            "type": "object", "properties": { "deletions": arr(deletion), "entities": arr(entity) } })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips_known_vectors_and_rejects_garbage() {
        // RFC 4648 section 10 test vectors.
        for (plain, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64_encode(plain.as_bytes()), enc);
            assert_eq!(base64_decode(enc).as_deref(), Some(plain.as_bytes()));
        }
        let all: Vec<u8> = (0..=255u8).collect();
        assert_eq!(base64_decode(&base64_encode(&all)), Some(all));
        assert_eq!(base64_decode("Zm9"), None);
        assert_eq!(base64_decode("Zm9*"), None);
        assert_eq!(base64_decode("Z==="), None);
        assert_eq!(base64_decode("Zg==Zg=="), None);
    }

    #[test]
    fn segment_colours_are_distinct_for_neighbours() {
        assert_ne!(segment_color(0), segment_color(1));
        assert_ne!(segment_color(1), segment_color(2));
        assert_eq!(segment_color(SegmentedCloud::UNLABELLED), [128, 128, 128]);
        assert_eq!(segment_color(7), segment_color(7));
    }

    #[test]
    fn transforms_round_trip() {
        let t = TransformRecord {
            timestamp: Timestamp::from_ns(3_000_000_123),
            parent: Frame::World,
            child: Frame::Socket,
            parent_from_child: Isometry3::new(Quat::from_rotation_z(0.3), Vec3::new(0.1, -0.2, 0.3)),
        };
        let back = parse_frame_transform(&frame_transform_json(&t)).expect("parses");
        assert_eq!(back.timestamp, t.timestamp);
        assert_eq!((back.parent, back.child), (Frame::World, Frame::Socket));
        assert!((back.parent_from_child.translation_m - t.parent_from_child.translation_m).length() < 1e-6);
        assert!(back.parent_from_child.rotation.dot(t.parent_from_child.rotation).abs() > 1.0 - 1e-6);
    }
}

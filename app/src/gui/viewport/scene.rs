//! The render list the app fills and the viewport draws.
//!
//! World coordinates are metres with z up (the simulated room). Colours are sRGB bytes
//! (gamma space, as egui uses them); for shapes the alpha byte is the opacity (255 = opaque,
//! anything lower goes to the translucent pass).
//!
//! The viewport keeps GPU copies of this data and re-uploads only when a generation changes:
//! [`ViewportScene::generation`] covers the points and their labels,
//! [`ViewportScene::overlay_generation`] covers lines, shapes, frames and markers. Bump the one
//! you changed (any different value counts as a change).

use std::collections::BTreeMap;

use dorsal_core::{Intrinsics, Isometry3};
use glam::Vec3;

/// One point of the cloud: 16 bytes, laid out exactly as the GPU instance buffer wants it, so
/// the points upload without conversion.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ScenePoint {
    /// Position in the world, metres.
    pub position_m: [f32; 3],
    /// sRGB colour; the alpha byte is ignored (points are drawn opaque).
    pub color: [u8; 4],
}

impl ScenePoint {
    /// The position as a vector, metres.
    pub fn position(&self) -> Vec3 {
        Vec3::from_array(self.position_m)
    }
}

/// A straight line segment, drawn one pixel wide.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneLine {
    /// One end, world metres.
    pub a_m: Vec3,
    /// The other end, world metres.
    pub b_m: Vec3,
    /// sRGB colour (alpha ignored: lines are opaque).
    pub color: [u8; 4],
}

/// The geometry of a [`SceneShape`], world metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ShapeKind {
    /// An oriented box.
    Box {
        /// Centre.
        center_m: Vec3,
        /// Three orthonormal axes (need not be normalised; they are normalised when meshed).
        axes: [Vec3; 3],
        /// Full edge lengths along the three axes.
        dims_m: Vec3,
    },
    /// A closed cylinder.
    Cylinder {
        /// Centre of the axis segment.
        center_m: Vec3,
        /// Axis direction (normalised when meshed).
        axis: Vec3,
        /// Radius.
        radius_m: f32,
        /// Full length along the axis.
        length_m: f32,
    },
    /// A ball.
    Sphere {
        /// Centre.
        center_m: Vec3,
        /// Radius.
        radius_m: f32,
    },
    /// A planar quadrilateral, corners in order around its boundary.
    Quad {
        /// The four corners.
        corners_m: [Vec3; 4],
    },
}

/// A primitive drawn as a shaded mesh or as a wireframe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneShape {
    /// What to draw.
    pub kind: ShapeKind,
    /// sRGB colour; alpha below 255 = translucent (drawn after the opaque pass, depth-tested,
    /// no depth write, sorted back to front).
    pub color: [u8; 4],
    /// Edges only (one-pixel lines) instead of filled faces.
    pub wireframe: bool,
}

/// A coordinate frame drawn as three axes (x red, y green, z blue) with a text label.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneFrame {
    /// Pose of the frame in the world.
    pub world_from_frame: Isometry3,
    /// Axis length, metres.
    pub size_m: f32,
    /// Text drawn next to the origin (empty = none).
    pub label: String,
}

/// A small opaque ball marking a position (e.g. a segment centroid).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneMarker {
    /// Centre, world metres.
    pub position_m: Vec3,
    /// Radius, metres.
    pub radius_m: f32,
    /// sRGB colour (alpha ignored).
    pub color: [u8; 4],
}

/// The depth camera as the viewport needs it for [`super::ViewMode::CameraView`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneCamera {
    /// Pose of the camera (x right, y down, z forward) in the world.
    pub world_from_camera: Isometry3,
    /// Its pinhole intrinsics (the view uses the same field of view and principal point).
    pub intrinsics: Intrinsics,
}

/// Everything the viewport draws, owned by the app.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ViewportScene {
    /// Change counter of `points`, `point_labels` and `label_names`.
    pub generation: u64,
    /// The point cloud.
    pub points: Vec<ScenePoint>,
    /// Optional per-point labels (segment ids) shown on hover; ignored unless it has exactly
    /// one entry per point.
    pub point_labels: Vec<u32>,
    /// Optional names of labels (shown instead of "segment N").
    pub label_names: BTreeMap<u32, String>,
    /// Change counter of `lines`, `shapes`, `frames` and `markers`.
    pub overlay_generation: u64,
    /// Line segments.
    pub lines: Vec<SceneLine>,
    /// Boxes, cylinders, spheres and quads.
    pub shapes: Vec<SceneShape>,
    /// Coordinate frames.
    pub frames: Vec<SceneFrame>,
    /// Small balls.
    pub markers: Vec<SceneMarker>,
    /// Pose of the hand, for [`super::ViewMode::FollowHand`] (not drawn by itself).
    pub world_from_hand: Option<Isometry3>,
    /// The depth camera, for [`super::ViewMode::CameraView`] (not drawn by itself).
    pub depth_camera: Option<SceneCamera>,
    /// The view "Reset view" goes to; `None` frames the scene's bounds.
    pub home_camera: Option<super::OrbitCamera>,
}

impl ViewportScene {
    /// The label of point `index`, if labels are given for every point.
    pub fn label_of(&self, index: usize) -> Option<u32> {
        if self.point_labels.len() == self.points.len() { self.point_labels.get(index).copied() } else { None }
    }

    /// Display text of a label: its name if given, else "segment N".
    pub fn label_text(&self, label: u32) -> String {
        self.label_names.get(&label).cloned().unwrap_or_else(|| format!("segment {label}"))
    }

    /// Axis-aligned bounds of the finite points, markers and shape centres, metres; `None` if
    /// there is nothing finite.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let shape_centres = self.shapes.iter().map(|s| match s.kind {
            ShapeKind::Box { center_m, .. }
            | ShapeKind::Cylinder { center_m, .. }
            | ShapeKind::Sphere { center_m, .. } => center_m,
            ShapeKind::Quad { corners_m } => corners_m.iter().copied().sum::<Vec3>() / 4.0,
        });
        let all = self
            .points
            .iter()
            .map(ScenePoint::position)
            .chain(self.markers.iter().map(|m| m.position_m))
            .chain(shape_centres)
            .filter(|p| p.is_finite());
        all.fold(None, |acc, p| match acc {
            None => Some((p, p)),
            Some((lo, hi)) => Some((lo.min(p), hi.max(p))),
        })
    }
}

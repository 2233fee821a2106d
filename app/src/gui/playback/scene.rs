//! The viewport scene of one recorded frame: the frame's point cloud (camera frame, coloured by
//! depth), the recorded perception result on it (the chosen primitive, the aimed face, the crop
//! box), and the camera frame's axes. The viewport's world frame is the camera frame here.

use glam::Vec3;

use dorsal_core::Isometry3;
use dorsal_core::depth::DepthFrame;
use dorsal_core::perception::crop::CropBoxParams;
use dorsal_core::shapes::Primitive;
use dorsal_drivers::recording::PerceptionRecord;

use crate::gui::viewport::colors::depth_color;
use crate::gui::viewport::{SceneCamera, SceneFrame, SceneLine, ScenePoint, SceneShape, ShapeKind, ViewportScene};

/// Colour of the chosen primitive (green, translucent).
pub const PRIMITIVE_COLOR: [u8; 4] = [40, 200, 80, 110];
/// Colour of the aimed face (orange).
pub const FACE_COLOR: [u8; 4] = [255, 140, 0, 200];
/// Colour of the crop box edges (grey).
pub const CROP_COLOR: [u8; 4] = [170, 170, 170, 255];
/// Size of the camera frame's axes, metres.
pub const CAMERA_AXES_M: f32 = 0.05;
/// Nearest depth of the cloud's colormap, metres (the D435's minimum depth, facts.md).
pub const NEAR_DEPTH_M: f32 = 0.084;

fn shape_of(p: &Primitive) -> ShapeKind {
    match p {
        Primitive::Sphere(s) => ShapeKind::Sphere { center_m: s.center_m, radius_m: s.radius_m },
        Primitive::Cylinder(c) => {
            ShapeKind::Cylinder { center_m: c.center_m, axis: c.axis.get(), radius_m: c.radius_m, length_m: c.length_m }
        }
        Primitive::Cuboid(b) => ShapeKind::Box {
            center_m: b.center_m,
            axes: [b.axes[0].get(), b.axes[1].get(), b.axes[2].get()],
            dims_m: Vec3::from_array(b.dims_m),
        },
    }
}

fn crop_lines(c: &CropBoxParams) -> Vec<SceneLine> {
    let (a, b) = (c.min_m, c.max_m);
    let corner = |i: u8| {
        Vec3::new(
            if i & 1 == 0 { a.x } else { b.x },
            if i & 2 == 0 { a.y } else { b.y },
            if i & 4 == 0 { a.z } else { b.z },
        )
    };
    let mut lines = Vec::with_capacity(12);
    for i in 0..8u8 {
        for bit in [1u8, 2, 4] {
            if i & bit == 0 {
                lines.push(SceneLine { a_m: corner(i), b_m: corner(i | bit), color: CROP_COLOR });
            }
        }
    }
    lines
}

/// Builds the scene of `frame` with `perception` (if the frame was processed or the last
/// processed one is shown) and the crop box `crop`. `generation` must change with the frame.
pub fn frame_scene(
    frame: &DepthFrame,
    perception: Option<&PerceptionRecord>,
    crop: &CropBoxParams,
    max_depth_m: f32,
    generation: u64,
) -> ViewportScene {
    let cloud = frame.to_point_cloud();
    let points: Vec<ScenePoint> = cloud
        .points_m
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| ScenePoint { position_m: p.to_array(), color: depth_color(p.z, NEAR_DEPTH_M, max_depth_m) })
        .collect();
    let mut shapes = Vec::new();
    let mut markers = Vec::new();
    if let Some(fit) = perception.and_then(PerceptionRecord::chosen_fit) {
        shapes.push(SceneShape { kind: shape_of(&fit.primitive), color: PRIMITIVE_COLOR, wireframe: false });
    }
    if let Some(face) = perception.and_then(|p| p.face) {
        let (l, w) = (face.length_axis.get() * face.length_m * 0.5, face.width_axis.get() * face.width_m * 0.5);
        let c = face.center_m;
        shapes.push(SceneShape {
            kind: ShapeKind::Quad { corners_m: [c - l - w, c + l - w, c + l + w, c - l + w] },
            color: FACE_COLOR,
            wireframe: true,
        });
        markers.push(crate::gui::viewport::SceneMarker { position_m: face.hit_m, radius_m: 0.003, color: FACE_COLOR });
    }
    ViewportScene {
        generation,
        points,
        overlay_generation: generation,
        lines: crop_lines(crop),
        shapes,
        frames: vec![SceneFrame { world_from_frame: Isometry3::IDENTITY, size_m: CAMERA_AXES_M, label: "camera".into() }],
        markers,
        depth_camera: Some(SceneCamera { world_from_camera: Isometry3::IDENTITY, intrinsics: frame.intrinsics }),
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_crop_box_has_twelve_edges_of_its_three_lengths() {
        let c = CropBoxParams { min_m: Vec3::new(-0.1, -0.2, 0.1), max_m: Vec3::new(0.1, 0.2, 0.4) };
        let lines = crop_lines(&c);
        assert_eq!(lines.len(), 12);
        let mut lengths: Vec<i32> = lines.iter().map(|l| ((l.b_m - l.a_m).length() * 1000.0).round() as i32).collect();
        lengths.sort_unstable();
        assert_eq!(lengths, [200, 200, 200, 200, 300, 300, 300, 300, 400, 400, 400, 400]);
    }
}

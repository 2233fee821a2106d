//! The live 3D scene: the newest camera frame as a world-frame cloud, the perception result of
//! the newest processed frame (segments, target, fitted primitive, aimed face and its casting
//! ray), the decision's grasp direction, the camera and socket frames, the crop box, the table
//! and the hand model (wrist rotation, grasp type, aperture from the hand's newest state).
//!
//! [`SceneBuilder::update`] rebuilds the points only when a new frame, a new perception result
//! or another colouring arrived, and the overlay only when one of its inputs changed; each
//! rebuild bumps its generation in [`ViewportScene`], so the viewport re-uploads only that part.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use glam::Vec3;

use dorsal_core::Isometry3;
use dorsal_core::hand::HandState;
use dorsal_core::perception::aimed_face::AimedFace;
use dorsal_core::perception::crop::CropBoxParams;
use dorsal_core::shapes::Primitive;
use dorsal_drivers::sim::Table;

use super::settings::PointColoring;
use crate::gui::viewport::colors::{color_by_depth, color_plain, segment_color};
use crate::gui::viewport::meshes::{HandModelParams, hand_model};
use crate::gui::viewport::{SceneCamera, SceneFrame, SceneLine, SceneMarker, ScenePoint, SceneShape, ShapeKind, ViewportScene};
use crate::runtime::messages::PerceptionOutput;
use crate::runtime::world::transform_primitive;
use crate::runtime::CapturedFrame;

/// Label of frame points that are not segmented voxels.
pub const FRAME_LABEL: u32 = u32::MAX - 1;
/// Label of voxels in no kept segment (the pipeline's `u32::MAX`).
pub const NO_SEGMENT_LABEL: u32 = u32::MAX;

/// Colours and sizes of the live scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneParams {
    /// Frame points in segment colouring, sRGB. Default a dim grey: the segments stand out.
    pub frame_color: [u8; 4],
    /// Voxels in no kept segment, sRGB. Default a lighter grey than the frame.
    pub unsegmented_color: [u8; 4],
    /// Brightness factor of the non-target segments. Default 0.55: the target stays the
    /// brightest thing in the cloud.
    pub other_segment_dim: f32,
    /// Points in plain colouring. Default light grey.
    pub plain_color: [u8; 4],
    /// Far end of the depth colours, metres. Default 0.8 m: the 0.6 m approach start plus
    /// the objects' depth.
    pub max_depth_m: f32,
    /// Take every n-th pixel of the frame. Default 1: the whole 424 x 240 frame (about 100 k
    /// points).
    pub pixel_stride: usize,
    /// Primitive fill opacity. Default 90 of 255: the points inside stay visible.
    pub primitive_alpha: u8,
    /// Segment centroid marker radius, metres. Default 3 mm.
    pub centroid_radius_m: f32,
    /// Target centroid marker radius, metres. Default 6 mm.
    pub target_radius_m: f32,
    /// Length of the drawn grasp direction on each side of the primitive's centre, metres.
    /// Default 70 mm: longer than the largest target's half size (ball 10, 85 mm).
    pub grasp_direction_half_m: f32,
    /// Axis length of the camera and socket frames, metres. Default 50 mm.
    pub frame_axis_m: f32,
    /// Shortest interval between two rebuilds of the cloud from newer camera frames. Default
    /// 100 ms (10 Hz, inside the paper's 5-16 Hz perception rate): the camera's 90 fps would
    /// otherwise make the GUI re-upload and redraw 100 k points every frame, taking CPU from
    /// perception on a machine without a GPU. A new perception result rebuilds at once.
    pub cloud_interval: std::time::Duration,
    /// Frame poses kept to place a perception result at the pose its frame was taken from.
    /// Default 256 (almost 3 s of 90 fps frames, longer than any perception frame).
    pub pose_history: usize,
}

impl Default for SceneParams {
    fn default() -> Self {
        Self {
            frame_color: [95, 98, 108, 255],
            unsegmented_color: [150, 150, 150, 255],
            other_segment_dim: 0.55,
            plain_color: [200, 200, 200, 255],
            max_depth_m: 0.8,
            pixel_stride: 1,
            primitive_alpha: 90,
            centroid_radius_m: 0.003,
            target_radius_m: 0.006,
            grasp_direction_half_m: 0.07,
            frame_axis_m: 0.05,
            cloud_interval: std::time::Duration::from_millis(100),
            pose_history: 256,
        }
    }
}

/// Elevation of the framing view, radians. 30 deg: the table top and the objects' sides both
/// show.
const FRAMING_PITCH_RAD: f32 = 30.0 * std::f32::consts::PI / 180.0;
/// How much of the view direction comes from behind the hand (against the approach), as a
/// fraction of the sideways part: 0.6 shows the hand in front of the object, not covering it.
const FRAMING_BEHIND: f32 = 0.6;
/// Distance of the framing view beyond the hand-to-target span, metres: 0.35 m keeps a
/// 150 mm object and the 250 mm hand model in a 60 deg field of view.
const FRAMING_MARGIN_M: f32 = 0.35;

/// An orbit camera looking from the side and a little behind at the hand and its target:
/// the middle of the socket and the aim point, from the approach's side, 30 deg above.
pub fn framing_camera(world_from_socket: &Isometry3, aim_point_m: Vec3) -> crate::gui::viewport::OrbitCamera {
    let socket = world_from_socket.translation_m;
    let d = (aim_point_m - socket).try_normalize().unwrap_or(Vec3::Y);
    let side = Vec3::Z.cross(d).try_normalize().unwrap_or(Vec3::X);
    let horizontal = (side - d * FRAMING_BEHIND).with_z(0.0).try_normalize().unwrap_or(Vec3::X);
    crate::gui::viewport::OrbitCamera {
        target_m: socket.lerp(aim_point_m, 0.5),
        yaw_rad: horizontal.y.atan2(horizontal.x),
        pitch_rad: FRAMING_PITCH_RAD,
        distance_m: socket.distance(aim_point_m) + FRAMING_MARGIN_M,
    }
}

/// What the overlay is drawn from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverlayInputs {
    /// The socket pose, world frame.
    pub world_from_socket: Isometry3,
    /// The hand's newest state.
    pub hand: Option<HandState>,
    /// The crop box (camera frame).
    pub crop: CropBoxParams,
    /// The table.
    pub table: Option<Table>,
}

/// Builds the [`ViewportScene`] from the runtime's newest outputs.
#[derive(Debug)]
pub struct SceneBuilder {
    /// Colours and sizes.
    pub params: SceneParams,
    /// The hand model's sizes.
    pub hand: HandModelParams,
    scene: ViewportScene,
    frame: Option<Arc<CapturedFrame>>,
    perception: Option<Arc<PerceptionOutput>>,
    coloring: Option<PointColoring>,
    overlay_key: Option<OverlayInputs>,
    poses: VecDeque<(u64, Isometry3)>,
    last_cloud: Option<std::time::Instant>,
}

impl Default for SceneBuilder {
    fn default() -> Self {
        Self::new(SceneParams::default())
    }
}

fn primitive_shapes(p: &Primitive, alpha: u8) -> Vec<SceneShape> {
    let (kind, rgb) = match p {
        Primitive::Sphere(s) => (ShapeKind::Sphere { center_m: s.center_m, radius_m: s.radius_m }, [60, 220, 200]),
        Primitive::Cylinder(c) => (
            ShapeKind::Cylinder { center_m: c.center_m, axis: c.axis.get(), radius_m: c.radius_m, length_m: c.length_m },
            [200, 110, 255],
        ),
        Primitive::Cuboid(b) => (
            ShapeKind::Box {
                center_m: b.center_m,
                axes: b.axes.map(|a| a.get()),
                dims_m: Vec3::from_array(b.dims_m),
            },
            [80, 150, 255],
        ),
    };
    vec![
        SceneShape { kind, color: [rgb[0], rgb[1], rgb[2], alpha], wireframe: false },
        SceneShape { kind, color: [rgb[0], rgb[1], rgb[2], 255], wireframe: true },
    ]
}

fn face_corners(face: &AimedFace, t: &Isometry3) -> [Vec3; 4] {
    let (l, w) = (face.length_axis.get() * face.length_m * 0.5, face.width_axis.get() * face.width_m * 0.5);
    let c = face.center_m;
    [c - l - w, c + l - w, c + l + w, c - l + w].map(|p| t.transform_point(p))
}

fn dim(c: [u8; 4], f: f32) -> [u8; 4] {
    let s = |v: u8| (f32::from(v) * f).round().clamp(0.0, 255.0) as u8;
    [s(c[0]), s(c[1]), s(c[2]), c[3]]
}

impl SceneBuilder {
    /// An empty scene.
    pub fn new(params: SceneParams) -> Self {
        Self {
            params,
            hand: HandModelParams::default(),
            scene: ViewportScene::default(),
            frame: None,
            perception: None,
            coloring: None,
            overlay_key: None,
            poses: VecDeque::new(),
            last_cloud: None,
        }
    }

    /// The scene.
    pub fn scene(&self) -> &ViewportScene {
        &self.scene
    }

    /// The frame the cloud was made from.
    pub fn frame(&self) -> Option<&Arc<CapturedFrame>> {
        self.frame.as_ref()
    }

    /// Sets the view "Reset view" goes to.
    pub fn set_home_camera(&mut self, camera: crate::gui::viewport::OrbitCamera) {
        self.scene.home_camera = Some(camera);
    }

    /// Forgets everything (a new runtime) but the home view.
    pub fn clear(&mut self) {
        let (g, o) = (self.scene.generation, self.scene.overlay_generation);
        let home_camera = self.scene.home_camera;
        self.scene = ViewportScene { generation: g + 1, overlay_generation: o + 1, home_camera, ..Default::default() };
        self.frame = None;
        self.perception = None;
        self.overlay_key = None;
        self.poses.clear();
        self.last_cloud = None;
    }

    /// The camera pose of frame `index`: the remembered pose of that frame or the nearest one.
    pub fn pose_of_frame(&self, index: u64) -> Option<Isometry3> {
        self.poses.iter().min_by_key(|(i, _)| i.abs_diff(index)).map(|&(_, p)| p)
    }

    /// Takes the newest outputs; returns true when anything was rebuilt.
    pub fn update(
        &mut self,
        frame: Option<Arc<CapturedFrame>>,
        perception: Option<Arc<PerceptionOutput>>,
        coloring: PointColoring,
        overlay: OverlayInputs,
    ) -> bool {
        let new_frame = match (&frame, &self.frame) {
            (Some(a), Some(b)) => !Arc::ptr_eq(a, b),
            (Some(_), None) => true,
            _ => false,
        };
        if new_frame && let Some(f) = &frame {
            self.poses.push_back((f.frame.depth.frame_index, f.world_from_camera));
            while self.poses.len() > self.params.pose_history.max(1) {
                self.poses.pop_front();
            }
        }
        let new_perception = match (&perception, &self.perception) {
            (Some(a), Some(b)) => !Arc::ptr_eq(a, b),
            (Some(_), None) => true,
            _ => false,
        };
        let now = std::time::Instant::now();
        let due = self.last_cloud.is_none_or(|t| now.duration_since(t) >= self.params.cloud_interval);
        // A newer frame replaces the drawn one when a result arrives or the interval is up.
        let new_frame = new_frame && (due || new_perception || self.frame.is_none());
        if new_frame && let Some(f) = &frame {
            self.frame = Some(Arc::clone(f));
        }
        if new_perception {
            self.perception = perception;
        }
        let mut changed = false;
        if new_frame || new_perception || self.coloring != Some(coloring) {
            self.coloring = Some(coloring);
            self.last_cloud = Some(now);
            self.rebuild_points(coloring);
            changed = true;
        }
        if changed || self.overlay_key != Some(overlay) {
            self.overlay_key = Some(overlay);
            self.rebuild_overlay(&overlay);
            changed = true;
        }
        changed
    }

    fn perception_pose(&self) -> Option<(Arc<PerceptionOutput>, Isometry3)> {
        let p = self.perception.as_ref()?;
        Some((Arc::clone(p), self.pose_of_frame(p.frame_index)?))
    }

    fn rebuild_points(&mut self, coloring: PointColoring) {
        let params = self.params;
        let mut points = Vec::new();
        let mut labels = Vec::new();
        let mut names = BTreeMap::new();
        if let Some(f) = &self.frame {
            let depth = &f.frame.depth;
            let intr = depth.intrinsics;
            let t = f.world_from_camera;
            let stride = params.pixel_stride.max(1);
            points.reserve(depth.z16.len() / stride);
            for (i, &z) in depth.z16.iter().enumerate().step_by(stride) {
                if z == 0 {
                    continue;
                }
                let (u, v) = ((i % intr.width_px as usize) as f32, (i / intr.width_px as usize) as f32);
                let p = t.transform_point(intr.deproject(u, v, f32::from(z) * depth.depth_unit_m));
                points.push(ScenePoint { position_m: p.to_array(), color: params.frame_color });
                labels.push(FRAME_LABEL);
            }
            names.insert(FRAME_LABEL, "depth frame".to_owned());
        }
        if let Some((p, t)) = self.perception_pose()
            && let Some(detail) = &p.detail
        {
            let seg = &detail.segmentation;
            let target = detail.target.map(|t| t.label);
            for (v, &l) in seg.voxels_m.iter().zip(&seg.voxel_labels) {
                let color = if l == NO_SEGMENT_LABEL {
                    params.unsegmented_color
                } else if Some(l) == target {
                    segment_color(l)
                } else {
                    dim(segment_color(l), params.other_segment_dim)
                };
                points.push(ScenePoint { position_m: t.transform_point(*v).to_array(), color });
                labels.push(l);
            }
            names.insert(NO_SEGMENT_LABEL, "voxel in no segment".to_owned());
            for s in &detail.segments {
                let name = if Some(s.label) == target {
                    format!("segment {} (target, {} voxels)", s.label, s.points)
                } else {
                    format!("segment {} ({} voxels)", s.label, s.points)
                };
                names.insert(s.label, name);
            }
        }
        match coloring {
            PointColoring::Segment => {}
            PointColoring::Depth => {
                if let Some(f) = &self.frame {
                    let c = f.world_from_camera;
                    color_by_depth(&mut points, c.translation_m, c.transform_vector(Vec3::Z), 0.0, params.max_depth_m);
                }
            }
            PointColoring::Plain => color_plain(&mut points, params.plain_color),
        }
        self.scene.points = points;
        self.scene.point_labels = labels;
        self.scene.label_names = names;
        self.scene.generation += 1;
    }

    fn rebuild_overlay(&mut self, inputs: &OverlayInputs) {
        let params = self.params;
        let mut shapes = Vec::new();
        let mut lines = Vec::new();
        let mut markers = Vec::new();
        let mut frames = Vec::new();
        let socket = inputs.world_from_socket;
        let cam = self.frame.as_ref().map(|f| f.world_from_camera);
        if let Some(c) = cam {
            let (lo, hi) = (inputs.crop.min_m, inputs.crop.max_m);
            shapes.push(SceneShape {
                kind: ShapeKind::Box {
                    center_m: c.transform_point((lo + hi) * 0.5),
                    axes: [Vec3::X, Vec3::Y, Vec3::Z].map(|a| c.transform_vector(a)),
                    dims_m: hi - lo,
                },
                color: [255, 200, 60, 255],
                wireframe: true,
            });
            lines.push(SceneLine {
                a_m: c.translation_m,
                b_m: c.transform_point(Vec3::new(0.0, 0.0, hi.z)),
                color: [160, 130, 50, 255],
            });
            frames.push(SceneFrame { world_from_frame: c, size_m: params.frame_axis_m, label: "camera".into() });
        }
        frames.push(SceneFrame { world_from_frame: socket, size_m: params.frame_axis_m, label: "socket".into() });
        if let Some((p, t)) = self.perception_pose() {
            if let Some(detail) = &p.detail {
                let target = detail.target.map(|t| t.label);
                for s in &detail.segments {
                    let is_target = Some(s.label) == target;
                    markers.push(SceneMarker {
                        position_m: t.transform_point(s.centroid_m),
                        radius_m: if is_target { params.target_radius_m } else { params.centroid_radius_m },
                        color: if is_target { [255, 230, 0, 255] } else { [235, 235, 235, 255] },
                    });
                }
            }
            if let Some(prim) = p.primitive.as_ref().and_then(|prim| transform_primitive(prim, &t)) {
                shapes.extend(primitive_shapes(&prim, params.primitive_alpha));
                if let Some(d) = &p.decision {
                    let dir = socket.transform_vector(d.direction_socket.get());
                    let c = prim.center_m();
                    let h = dir * params.grasp_direction_half_m;
                    lines.push(SceneLine { a_m: c - h, b_m: c + h, color: [255, 60, 200, 255] });
                    markers.push(SceneMarker { position_m: c + h, radius_m: params.centroid_radius_m, color: [255, 60, 200, 255] });
                }
            }
            if let Some(face) = &p.face {
                shapes.push(SceneShape {
                    kind: ShapeKind::Quad { corners_m: face_corners(face, &t) },
                    color: [255, 140, 30, 150],
                    wireframe: false,
                });
                lines.push(SceneLine { a_m: t.translation_m, b_m: t.transform_point(face.hit_m), color: [255, 140, 30, 255] });
                markers.push(SceneMarker {
                    position_m: t.transform_point(face.hit_m),
                    radius_m: params.centroid_radius_m,
                    color: [255, 140, 30, 255],
                });
            }
        }
        if let Some(table) = inputs.table {
            let (x, y, z) = (table.x_range_m, table.y_range_m, table.z_m - 0.001);
            shapes.push(SceneShape {
                kind: ShapeKind::Quad {
                    corners_m: [Vec3::new(x[0], y[0], z), Vec3::new(x[1], y[0], z), Vec3::new(x[1], y[1], z), Vec3::new(x[0], y[1], z)],
                },
                color: [120, 100, 80, 70],
                wireframe: false,
            });
        }
        let (wrist, aperture, grasp) = inputs.hand.map_or(
            (self.hand.wrist_range.pronation_max_rad, 0.0, dorsal_core::hand::GraspType::Palmar),
            |h| (h.wrist_rad, h.aperture_mm, h.grasp_type),
        );
        shapes.extend(hand_model(&socket, wrist, aperture, grasp, &self.hand));
        let range = self.hand.wrist_range;
        self.scene.world_from_hand = Some(
            socket
                * Isometry3::from_rotation(glam::Quat::from_rotation_z(range.clamp(wrist) - range.pronation_max_rad)),
        );
        self.scene.depth_camera = self
            .frame
            .as_ref()
            .map(|f| SceneCamera { world_from_camera: f.world_from_camera, intrinsics: f.frame.depth.intrinsics });
        self.scene.shapes = shapes;
        self.scene.lines = lines;
        self.scene.markers = markers;
        self.scene.frames = frames;
        self.scene.overlay_generation += 1;
    }
}

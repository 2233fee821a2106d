//! The cuboid face the user aims at (paper 2.4, ray casting in five steps).
//!
//! The aiming ray is the socket Z axis: the line through the socket origin along socket `+z`,
//! expressed in the camera frame through `camera_from_socket = socket_from_camera.inverse()`.
//! The paper's steps:
//! 1. of each pair of opposite faces take the one closest to the ray origin (the face on the
//!    origin's side of the box: `sign((origin - centre) . axis)`), and its centre;
//! 2. intersect the ray with each such face plane;
//! 3. take the distance vector from the face centre to the intersection;
//! 4. reject a face when the intersection lies outside the face's extent (beyond
//!    `extent_tolerance_m`) in the direction of an adjacent, perpendicular face, i.e. along
//!    either in-plane edge; robin also rejects intersections nearer than 0.1 m along the ray
//!    (`min_hit_distance_m`; this also rejects faces behind the origin);
//! 5. of the remaining faces select the one with the shortest distance vector.
//!
//! Then the longer in-plane edge is the length `l`, the shorter the width `w`.
//!
//! The paper casts the ray when two or three faces of the box are seen. A box fitted from one
//! plane shows only that plane, which is then the aimed face ([`aimed_face_of_fit`]).
//!
//! Fallback (not in the paper): when no face survives (the ray misses the box, as when the user
//! aims beside it, which the paper's target selection allows, or every hit is too near), the
//! closest face whose normal is most aligned with the ray, `max |n . dir|`, is taken: it is the
//! face seen most frontally, the one the ray would reach first if it were moved onto the box.
//! Its `hit_m` is the ray's intersection with its plane (outside the face), or the face centre
//! when the ray is parallel to the plane.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::geometry::{Isometry3, UnitVec3};
use crate::shapes::{Cuboid, Plane};

/// The face of a cuboid the socket's z axis points at.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AimedFace {
    /// Which cuboid axis is the face's normal (0, 1 or 2).
    pub normal_axis: usize,
    /// Face centre, metres (camera frame).
    pub center_m: Vec3,
    /// Outward unit normal (towards the camera side).
    pub normal: UnitVec3,
    /// Direction of the face's longer edge.
    pub length_axis: UnitVec3,
    /// Direction of the face's shorter edge.
    pub width_axis: UnitVec3,
    /// Longer edge, metres (the paper's l).
    pub length_m: f32,
    /// Shorter edge, metres (the paper's w).
    pub width_m: f32,
    /// Where the socket z axis meets the face plane, metres (camera frame).
    pub hit_m: Vec3,
}

/// Ray-casting settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AimedFaceParams {
    /// Intersections nearer than this along the ray (from the socket origin) are rejected,
    /// metres. Default 0.1 m (robin, facts.md "Decision").
    pub min_hit_distance_m: f32,
    /// How far outside a face's edge an intersection may lie and still count as on the face,
    /// metres. Default 0: the paper rejects any intersection outside the face.
    pub extent_tolerance_m: f32,
}

impl Default for AimedFaceParams {
    fn default() -> Self {
        Self { min_hit_distance_m: 0.1, extent_tolerance_m: 0.0 }
    }
}

/// One of the three candidate faces (the closest of each opposite pair).
#[derive(Clone, Copy, Debug)]
struct CandidateFace {
    axis: usize,
    center_m: Vec3,
    normal: UnitVec3,
}

fn cuboid_is_valid(c: &Cuboid) -> bool {
    c.center_m.is_finite() && c.dims_m.iter().all(|d| d.is_finite() && *d > 0.0)
}

/// The aiming ray in the camera frame: its origin (the socket origin) and unit direction (socket
/// `+z`); `None` for a non-finite transform.
fn aiming_ray(socket_from_camera: &Isometry3) -> Option<(Vec3, Vec3)> {
    let camera_from_socket = socket_from_camera.inverse();
    let origin = camera_from_socket.transform_point(Vec3::ZERO);
    let dir = camera_from_socket.transform_vector(Vec3::Z).try_normalize()?;
    origin.is_finite().then_some((origin, dir))
}

/// Step 1: the face of each opposite pair on the side of `origin`, and its centre.
fn closest_faces(cuboid: &Cuboid, origin: Vec3) -> [CandidateFace; 3] {
    std::array::from_fn(|k| {
        let axis = cuboid.axes[k];
        let side = if (origin - cuboid.center_m).dot(axis.get()) >= 0.0 { 1.0 } else { -1.0 };
        CandidateFace {
            axis: k,
            center_m: cuboid.center_m + axis.get() * (side * 0.5 * cuboid.dims_m[k]),
            normal: if side > 0.0 { axis } else { axis.flipped() },
        }
    })
}

/// The face of a cuboid fitted from `cuboid_faces` planes
/// ([`super::model_select::ModelFit::cuboid_faces`]) that the socket Z axis aims at. The paper
/// casts the ray "if two or three faces of the cuboid primitive can be seen from the aiming
/// perspective" (section 2.4). A cuboid from one plane (the paper's "thin" object, whose depth
/// is the 5 mm placeholder `thin_depth_m`) shows one face, the plane itself (`axes[2]`, on the
/// ray's side): that face is the aimed one, wherever the ray meets its plane (`hit_m`; the face
/// centre when the ray is parallel to it). Casting on such a box, a ray passing beside the plane
/// met the placeholder's side and reported a 5 mm width (the 25 mm pill box from 0.30 m, the
/// 17 mm matchbox from 0.34 m). Any other count (0: unknown) is [`aimed_face`].
pub fn aimed_face_of_fit(
    cuboid: &Cuboid,
    cuboid_faces: u32,
    socket_from_camera: &Isometry3,
    params: &AimedFaceParams,
) -> Option<AimedFace> {
    if cuboid_faces != 1 {
        return aimed_face(cuboid, socket_from_camera, params);
    }
    if !cuboid_is_valid(cuboid) {
        return None;
    }
    let (origin, dir) = aiming_ray(socket_from_camera)?;
    let face = closest_faces(cuboid, origin)[2];
    let plane = Plane::through(face.center_m, face.normal);
    let hit = plane.ray_parameter(origin, dir).filter(|t| t.is_finite()).map_or(face.center_m, |t| origin + dir * t);
    Some(face_record(cuboid, face, hit))
}

/// The face of `cuboid` (camera frame) aimed at by the socket Z axis (module docs). `None` only
/// for an invalid cuboid (non-finite centre, non-positive sizes) or a non-finite transform.
pub fn aimed_face(cuboid: &Cuboid, socket_from_camera: &Isometry3, params: &AimedFaceParams) -> Option<AimedFace> {
    if !cuboid_is_valid(cuboid) {
        return None;
    }
    let (origin, dir) = aiming_ray(socket_from_camera)?;

    // Step 1: the closest face of each opposite pair, and its centre.
    let faces = closest_faces(cuboid, origin);

    // Steps 2-5.
    let mut best: Option<(f32, CandidateFace, Vec3)> = None;
    for face in faces {
        let plane = Plane::through(face.center_m, face.normal);
        // Step 2: the intersection (rejected when parallel, behind or nearer than the minimum).
        let Some(t) = plane.ray_parameter(origin, dir) else { continue };
        if t.is_nan() || t < params.min_hit_distance_m {
            continue;
        }
        let hit = origin + dir * t;
        // Step 3: the distance vector from the face centre.
        let offset = hit - face.center_m;
        // Step 4: outside the face towards an adjacent face?
        let outside = (0..3).filter(|&j| j != face.axis).any(|j| {
            offset.dot(cuboid.axes[j].get()).abs() > 0.5 * cuboid.dims_m[j] + params.extent_tolerance_m
        });
        if outside {
            continue;
        }
        // Step 5: the shortest distance vector.
        let dist = offset.length();
        if best.is_none_or(|(d, _, _)| dist < d) {
            best = Some((dist, face, hit));
        }
    }

    let (face, hit) = match best {
        Some((_, face, hit)) => (face, hit),
        None => {
            let face = faces.iter().copied().max_by(|a, b| {
                a.normal.get().dot(dir).abs().total_cmp(&b.normal.get().dot(dir).abs()).then(b.axis.cmp(&a.axis))
            })?;
            let plane = Plane::through(face.center_m, face.normal);
            let hit = plane.ray_parameter(origin, dir).map_or(face.center_m, |t| origin + dir * t);
            (face, hit)
        }
    };
    Some(face_record(cuboid, face, hit))
}

/// The chosen face with its edges: the longer in-plane edge is the length, the shorter the width.
fn face_record(cuboid: &Cuboid, face: CandidateFace, hit: Vec3) -> AimedFace {
    let [j, l] = match face.axis {
        0 => [1, 2],
        1 => [0, 2],
        _ => [0, 1],
    };
    let (long, short) = if cuboid.dims_m[j] >= cuboid.dims_m[l] { (j, l) } else { (l, j) };
    AimedFace {
        normal_axis: face.axis,
        center_m: face.center_m,
        normal: face.normal,
        length_axis: cuboid.axes[long],
        width_axis: cuboid.axes[short],
        length_m: cuboid.dims_m[long],
        width_m: cuboid.dims_m[short],
        hit_m: hit,
    }
}

#[cfg(test)]
mod tests {
    use glam::Quat;

    use super::*;
    use crate::frames::{CameraMount, WristRange, socket_from_camera};

    fn full_pronation() -> Isometry3 {
        let range = WristRange::default();
        socket_from_camera(range.pronation_max_rad, &range, &CameraMount::default())
    }

    /// A box with edges `dims` (metres) along the rotated camera axes, centred on the aiming
    /// ray at `depth_m` along it (plus `offset` across it).
    fn box_on_ray(dims: [f32; 3], rot: Quat, depth_m: f32, offset: Vec3, socket_from_cam: &Isometry3) -> Cuboid {
        let cam_from_socket = socket_from_cam.inverse();
        let origin = cam_from_socket.transform_point(Vec3::ZERO);
        let dir = cam_from_socket.transform_vector(Vec3::Z);
        Cuboid {
            center_m: origin + dir * depth_m + offset,
            axes: [UnitVec3::new(rot * Vec3::X).unwrap(), UnitVec3::new(rot * Vec3::Y).unwrap(), UnitVec3::new(rot * Vec3::Z).unwrap()],
            dims_m: dims,
        }
    }

    fn mm(x: f32) -> f32 {
        x * 1000.0
    }

    #[test]
    fn front_side_and_top_views_pick_the_face_towards_the_camera() {
        let t = full_pronation();
        let p = AimedFaceParams::default();
        // 52 x 91 x 143 box. Front: the 91 x 143 face towards the camera.
        let front = box_on_ray([0.091, 0.143, 0.052], Quat::IDENTITY, 0.3, Vec3::ZERO, &t);
        let f = aimed_face(&front, &t, &p).unwrap();
        assert_eq!(f.normal_axis, 2);
        assert!((mm(f.width_m) - 91.0).abs() < 0.01 && (mm(f.length_m) - 143.0).abs() < 0.01);
        assert!(f.normal.get().z < -0.99, "outward normal faces the camera");
        assert!((f.hit_m - f.center_m).length() < 1e-5);
        // Side: turned 90 deg about y, the 52 x 143 face is towards the camera.
        let side = box_on_ray([0.091, 0.143, 0.052], Quat::from_rotation_y(90f32.to_radians()), 0.3, Vec3::ZERO, &t);
        let f = aimed_face(&side, &t, &p).unwrap();
        assert_eq!(f.normal_axis, 0);
        assert!((mm(f.width_m) - 52.0).abs() < 0.01 && (mm(f.length_m) - 143.0).abs() < 0.01);
        // Top: the 52 x 91 end towards the camera.
        let top = box_on_ray([0.091, 0.143, 0.052], Quat::from_rotation_x(90f32.to_radians()), 0.3, Vec3::ZERO, &t);
        let f = aimed_face(&top, &t, &p).unwrap();
        assert_eq!(f.normal_axis, 1);
        assert!((mm(f.width_m) - 52.0).abs() < 0.01 && (mm(f.length_m) - 91.0).abs() < 0.01);
    }

    #[test]
    fn oblique_views_pick_the_face_the_ray_enters() {
        let t = full_pronation();
        let p = AimedFaceParams::default();
        // Yawed about y: the ray through the centre enters the front face while
        // tan(yaw) < 91/52 (yaw < 60.3 deg), the side face beyond.
        for (yaw_deg, axis, width) in [(30.0f32, 2, 91.0), (55.0, 2, 91.0), (65.0, 0, 52.0), (80.0, 0, 52.0)] {
            let b = box_on_ray([0.091, 0.143, 0.052], Quat::from_rotation_y(yaw_deg.to_radians()), 0.3, Vec3::ZERO, &t);
            let f = aimed_face(&b, &t, &p).unwrap();
            assert_eq!(f.normal_axis, axis, "yaw {yaw_deg}");
            assert!((mm(f.width_m) - width).abs() < 0.01, "yaw {yaw_deg}");
            assert!(f.normal.get().dot(f.hit_m - b.center_m) > 0.0);
        }
        // Three faces visible (yaw and pitch): seen from above the top face is entered.
        let rot = Quat::from_rotation_y(0.3) * Quat::from_rotation_x(-1.3);
        let b = box_on_ray([0.091, 0.143, 0.052], rot, 0.3, Vec3::ZERO, &t);
        let f = aimed_face(&b, &t, &p).unwrap();
        // The entered face is on the ray (its hit is inside it) whichever face is most visible.
        let off = f.hit_m - f.center_m;
        for k in (0..3).filter(|&k| k != f.normal_axis) {
            assert!(off.dot(b.axes[k].get()).abs() <= 0.5 * b.dims_m[k] + 1e-5);
        }
        assert_eq!(f.normal_axis, 1, "the ray from above enters the 52 x 91 end");
    }

    #[test]
    fn a_box_offset_from_the_axis() {
        let t = full_pronation();
        let p = AimedFaceParams::default();
        // Yawed 45 deg and shifted left: the ray now passes the box's right part and enters the
        // side face (+x of the box), not the front.
        let rot = Quat::from_rotation_y(45f32.to_radians());
        let centred = aimed_face(&box_on_ray([0.091, 0.143, 0.052], rot, 0.3, Vec3::ZERO, &t), &t, &p).unwrap();
        assert_eq!(centred.normal_axis, 2);
        let shifted_box = box_on_ray([0.091, 0.143, 0.052], rot, 0.3, Vec3::new(-0.04, 0.0, 0.0), &t);
        let shifted = aimed_face(&shifted_box, &t, &p).unwrap();
        assert_eq!(shifted.normal_axis, 0);
        assert!((mm(shifted.width_m) - 52.0).abs() < 0.01);
        // Shifted so far that the ray misses the box: the fallback takes the most frontal face.
        let missed_box = box_on_ray([0.091, 0.143, 0.052], Quat::from_rotation_y(0.2), 0.3, Vec3::new(0.2, 0.0, 0.0), &t);
        let missed = aimed_face(&missed_box, &t, &p).unwrap();
        assert_eq!(missed.normal_axis, 2);
        let off = missed.hit_m - missed.center_m;
        assert!(off.dot(missed_box.axes[0].get()).abs() > 0.5 * missed_box.dims_m[0]);
    }

    #[test]
    fn a_box_from_one_plane_is_aimed_at_that_plane_wherever_the_ray_meets_it() {
        let t = full_pronation();
        let p = AimedFaceParams::default();
        // A 61 x 27 mm plane with the 5 mm placeholder depth behind it, turned so that its edge
        // faces the ray, and shifted until the ray passes beside the plane and meets the
        // placeholder's side: cast on all faces, that 5 mm side is the aimed face.
        let rot = Quat::from_rotation_y(0.9);
        let thin = box_on_ray([0.061, 0.027, 0.005], rot, 0.25, Vec3::new(-0.045, 0.0, 0.0), &t);
        let cast = aimed_face(&thin, &t, &p).unwrap();
        assert_ne!(cast.normal_axis, 2, "the ray meets a side of the placeholder");
        assert!((mm(cast.width_m) - 5.0).abs() < 0.01, "width {} mm", mm(cast.width_m));
        // From one fitted plane the face is the plane (axis 2) on the ray's side.
        let f = aimed_face_of_fit(&thin, 1, &t, &p).unwrap();
        assert_eq!(f.normal_axis, 2);
        assert!((mm(f.length_m) - 61.0).abs() < 0.01 && (mm(f.width_m) - 27.0).abs() < 0.01);
        let origin = t.inverse().transform_point(Vec3::ZERO);
        assert!(f.normal.get().dot(origin - f.center_m) > 0.0, "the side towards the ray's origin");
        let off_plane = (f.hit_m - f.center_m).dot(f.normal.get());
        assert!(off_plane.abs() < 1e-5, "hit {:?} lies in the plane", f.hit_m);
        // Two or more planes (and 0, unknown): the paper's ray casting.
        for faces in [0, 2, 3] {
            assert_eq!(aimed_face_of_fit(&thin, faces, &t, &p), Some(cast));
        }
        let nan = Cuboid { center_m: Vec3::NAN, ..thin };
        assert!(aimed_face_of_fit(&nan, 1, &t, &p).is_none());
    }

    #[test]
    fn too_near_hits_are_rejected_and_fall_back() {
        let t = full_pronation();
        let p = AimedFaceParams::default();
        // Centre 80 mm along the ray from the socket origin: the front face at 54 mm is rejected.
        let near = box_on_ray([0.091, 0.143, 0.052], Quat::from_rotation_y(0.3), 0.08, Vec3::ZERO, &t);
        let f = aimed_face(&near, &t, &p).unwrap();
        assert_eq!(f.normal_axis, 2, "fallback: most aligned normal");
        let relaxed = AimedFaceParams { min_hit_distance_m: 0.0, ..p.clone() };
        assert_eq!(aimed_face(&near, &t, &relaxed).unwrap().normal_axis, 2);
        let bad = Cuboid { dims_m: [0.0, 0.1, 0.1], ..near };
        assert!(aimed_face(&bad, &t, &p).is_none());
        let nan = Cuboid { center_m: Vec3::NAN, ..near };
        assert!(aimed_face(&nan, &t, &p).is_none());
    }

    #[test]
    fn the_ray_turns_with_the_wrist() {
        // At neutral (0 deg) the camera is turned a quarter about socket z; the ray stays along
        // the optical axis direction but starts from the socket origin in camera coordinates.
        let range = WristRange::default();
        let t = socket_from_camera(0.0, &range, &CameraMount::default());
        let b = box_on_ray([0.091, 0.143, 0.052], Quat::IDENTITY, 0.3, Vec3::ZERO, &t);
        let f = aimed_face(&b, &t, &AimedFaceParams::default()).unwrap();
        assert_eq!(f.normal_axis, 2);
        let on_axis = t.transform_point(f.hit_m);
        assert!(on_axis.x.abs() < 1e-4 && on_axis.y.abs() < 1e-4, "hit {on_axis:?} on the socket z axis");
    }

    #[test]
    fn table1_boxes_give_their_grasp_width() {
        // (object, edges along camera x, y, z in mm, rotation, expected width): the approach face
        // of Table 1 (side/front approach: the camera looks horizontally at the standing box;
        // top approach: it looks down on the lying box) is towards the camera.
        let t = full_pronation();
        let p = AimedFaceParams::default();
        let cases: [(&str, [f32; 3], Quat, f32); 6] = [
            ("01 box_rs_front", [91.0, 143.0, 52.0], Quat::from_rotation_y(0.35), 91.0),
            ("07 box_slim_white", [34.0, 175.0, 67.0], Quat::from_rotation_y(-0.3), 34.0),
            ("08 box_rs_top", [52.0, 143.0, 91.0], Quat::from_rotation_z(0.4), 52.0),
            ("11 mini_milk_carton", [55.0, 95.0, 55.0], Quat::from_rotation_y(0.5), 55.0),
            ("13 box_brufen_pills", [101.0, 25.0, 65.0], Quat::from_rotation_x(-0.12), 25.0),
            ("15 box_matches", [17.0, 58.0, 36.0], Quat::from_rotation_y(0.25), 17.0),
        ];
        for (name, dims_mm, rot, width) in cases {
            let b = box_on_ray(dims_mm.map(|d| d / 1000.0), rot, 0.28, Vec3::new(0.004, -0.003, 0.0), &t);
            let f = aimed_face(&b, &t, &p).unwrap();
            assert!((mm(f.width_m) - width).abs() < 0.01, "{name}: width {} mm", mm(f.width_m));
            assert_eq!(f.normal_axis, 2, "{name}");
        }
    }
}

//! Target selection: which segment the user aims at (paper 2.3).
//!
//! ## The paper's rule
//! "The target selection step uses the list of labeled centroids and infers the aimed target by
//! projecting all centroids onto the X'Y'-plane of the camera and selecting the one that is
//! closest to the origin." With centroid `c_s = (x, y, z)` and aim point `a` on the X'Y' plane
//! (the origin, i.e. the optical axis, by default) the paper's choice is
//! `argmin_s |(c_s.x, c_s.y) - a|`.
//!
//! ## The failure it has, and the fix
//! A support surface (a table, a wall, a large box face) that extends beyond the crop box is cut
//! by the box, so its centroid lands near the box's centre, i.e. near the optical axis, wherever
//! the surface really is. It then beats a small object that the user aims at but misses by a few
//! millimetres: the paper reports exactly this for the 33 mm ball (object 04), "mixed up with
//! the larger point cloud of the table surface in the background".
//!
//! The rule here keeps the paper's choice `P` except when `P` is such a background surface and
//! the user aims near an object standing in front of it:
//!
//! 1. A segment is a **background surface** when it is planar (RMS distance of its voxels to their
//!    best-fit plane at most `background_max_thickness_m`) and reaches at least
//!    `background_min_crop_faces` faces of the crop box (within `crop_face_tolerance_m`): the
//!    crop truncates it, so its centroid says nothing about where it is.
//! 2. A segment **stands in front of** a background surface when its centroid lies on the camera
//!    side of the surface's plane by at least `min_clearance_m`.
//! 3. The aim is **near** a segment when the aim point is within `aim_margin_m` of the segment's
//!    footprint (the X'Y' projection of its voxels).
//! 4. If `P` is a background surface and some segments stand in front of it with the aim near
//!    them, the target is the one among those whose centroid is nearest the aim (the paper's
//!    metric); otherwise it is `P`.
//! 5. If the aim point lies off the footprint of the segment so chosen (farther than
//!    `on_aim_tolerance_m` from its voxels) but on the footprints of other segments that are not
//!    background surfaces, the target is the one among those whose centroid is nearest the aim.
//!    The aim ray then meets those segments and passes beside the chosen one, which the user
//!    does not point at: the 7 mm strip of a box's top face seen at a grazing angle beside the
//!    end face under the aim, or a small segment by a mug's handle (the PCL mug aimed at
//!    `(0.08, 0.06)` m), whose centroids lie nearer the aim than those of the face or the mug.
//!    Measured on the pose sweeps (3 pill-box views mended of 4290, none worse) and the clutter
//!    sweep (1 of 1146, none worse); `dorsal eval` and the random objects are unchanged.
//!
//! So aiming at a small object on a table selects the object even when the table's centroid is
//! nearer the axis; aiming at empty table selects the table (the paper's choice, as the table's
//! centroid is then nearest, or any object whose centroid is nearer, also as in the paper); with
//! no table in the crop box nothing changes. A large flat face seen close up is also cut by the
//! crop box, but the other faces of the same object lie behind its plane, not in front of it
//! (and LCCP keeps the faces of a convex object in one segment anyway). No rule uses object
//! sizes from Table 1.
//!
//! There is no target only when there are no segments.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use super::crop::CropBoxParams;
use super::normals::plane_fit;
use crate::geometry::outer_product_sums;
use super::segmentation::Segmentation;

/// Parameters of target selection.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TargetParams {
    /// The aim point on the camera X'Y' plane, metres.
    pub aim_m: Vec2,
    /// Largest RMS distance to the best-fit plane of a background surface, metres.
    pub background_max_thickness_m: f32,
    /// Fewest crop-box faces a background surface reaches.
    pub background_min_crop_faces: u32,
    /// A voxel within this distance of a crop-box face reaches it, metres.
    pub crop_face_tolerance_m: f32,
    /// Least height of an object's centroid above a background surface's plane, metres.
    pub min_clearance_m: f32,
    /// The aim is near a segment when it is within this distance of its footprint, metres.
    pub aim_margin_m: f32,
    /// The aim is on a segment's footprint when it is within this distance of its voxels on the
    /// X'Y' plane, metres (rule 5).
    pub on_aim_tolerance_m: f32,
}

impl Default for TargetParams {
    /// - `aim_m = (0, 0)`: the optical axis (paper 2.3: "closest to the origin").
    /// - `background_max_thickness_m = 3 mm`: a flat surface's voxel centroids scatter by the
    ///   depth noise (0.7 mm RMS at 300 mm, facts.md) plus the 1 mm depth steps (0.3 mm RMS)
    ///   plus half-voxel rounding; 3 mm is three times that. The flattest curved part of Table 1,
    ///   the 85 mm ball's visible cap within a 150 mm box, has an RMS depth spread above 8 mm,
    ///   and a 53 mm can seen from the side about 7 mm.
    /// - `background_min_crop_faces = 2`: a surface cut on two sides extends across the scene;
    ///   an object standing in the scene touches at most the face it stands out of.
    /// - `crop_face_tolerance_m = 4 mm`: two 2 mm voxels (the voxel centroids of a surface that
    ///   runs through a face lie within one voxel of it).
    /// - `min_clearance_m = 5 mm`: the lowest centroid of a Table 1 object lying flat (the 17 mm
    ///   matches box, 15) is 8 mm above the table; surface noise stays within about 1 mm.
    /// - `aim_margin_m = 30 mm`: robin opens the hand 30 mm wider than the object (facts.md
    ///   "Decision"), so an aim off by up to that still brings the object into the grasp.
    /// - `on_aim_tolerance_m = 4 mm`: two 2 mm voxels; the voxel centroids of a surface the aim
    ///   ray meets lie within one voxel diagonal of it, and more where depth is missing.
    fn default() -> Self {
        Self {
            aim_m: Vec2::ZERO,
            background_max_thickness_m: 0.003,
            background_min_crop_faces: 2,
            crop_face_tolerance_m: 0.004,
            min_clearance_m: 0.005,
            aim_margin_m: 0.03,
            on_aim_tolerance_m: 0.004,
        }
    }
}

/// The chosen segment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// Index into [`Segmentation::segments`].
    pub segment: usize,
    /// Its label.
    pub label: u32,
    /// Distance from the aim point to its centroid on the X'Y' plane, metres.
    pub aim_distance_m: f32,
}

/// A segment seen as a possible background surface: its plane, when it is one.
#[derive(Clone, Copy, Debug)]
struct Background {
    point_m: Vec3,
    /// Unit normal pointing to the camera side.
    normal: Vec3,
}

/// The plane of segment `indices` if it is a background surface (see the module docs).
fn background_plane(
    seg: &Segmentation,
    indices: &[u32],
    centroid_m: Vec3,
    crop: &CropBoxParams,
    params: &TargetParams,
) -> Option<Background> {
    if indices.iter().any(|&v| v as usize >= seg.voxels_m.len()) {
        return None;
    }
    let points = || indices.iter().filter_map(|&v| seg.voxels_m.get(v as usize).copied());
    if crop.faces_reached(points(), params.crop_face_tolerance_m) < params.background_min_crop_faces
        || indices.len() < 3
    {
        return None;
    }
    let c = outer_product_sums(points().map(|p| (p - centroid_m).as_dvec3()));
    let inv = 1.0 / indices.len() as f64;
    let fit = plane_fit(c.map(|x| x * inv))?;
    let thickness = fit.values[0].max(0.0).sqrt() as f32;
    if thickness > params.background_max_thickness_m {
        return None;
    }
    let mut normal = fit.normal.as_vec3();
    // The camera (the origin) is on the positive side.
    if normal.dot(-centroid_m) < 0.0 {
        normal = -normal;
    }
    Some(Background { point_m: centroid_m, normal })
}

/// Distance on the X'Y' plane from `aim` to the nearest voxel of `indices`, metres.
fn footprint_distance_m(seg: &Segmentation, indices: &[u32], aim: Vec2) -> f32 {
    indices
        .iter()
        .filter_map(|&v| seg.voxels_m.get(v as usize))
        .map(|p| (Vec2::new(p.x, p.y) - aim).length())
        .fold(f32::INFINITY, f32::min)
}

/// True when the aim is near the segment of voxels `indices`: the aim point lies within
/// `aim_margin_m` of its footprint on the X'Y' plane (rule 3 of the module docs).
pub(crate) fn aim_is_near(seg: &Segmentation, indices: &[u32], params: &TargetParams) -> bool {
    footprint_distance_m(seg, indices, params.aim_m) <= params.aim_margin_m
}

/// Selects the aimed segment of `seg` (segmented with the crop box `crop`); `None` when there
/// are no segments.
pub fn select_target(seg: &Segmentation, crop: &CropBoxParams, params: &TargetParams) -> Option<Target> {
    let aim = params.aim_m;
    let projected = |s: usize| {
        let c = seg.segments[s].centroid_m;
        (Vec2::new(c.x, c.y) - aim).length()
    };
    let nearest = |candidates: &mut dyn Iterator<Item = usize>| {
        candidates
            .filter(|&s| projected(s).is_finite())
            .min_by(|&a, &b| projected(a).total_cmp(&projected(b)).then(a.cmp(&b)))
    };
    let paper = nearest(&mut (0..seg.segments.len()))?;
    let p = &seg.segments[paper];
    let chosen = match background_plane(seg, &p.indices, p.centroid_m, crop, params) {
        None => paper,
        Some(bg) => {
            let mut in_front = (0..seg.segments.len()).filter(|&s| {
                let other = &seg.segments[s];
                s != paper
                    && (other.centroid_m - bg.point_m).dot(bg.normal) >= params.min_clearance_m
                    && aim_is_near(seg, &other.indices, params)
            });
            nearest(&mut in_front).unwrap_or(paper)
        }
    };
    let on_aim = |s: usize| footprint_distance_m(seg, &seg.segments[s].indices, aim) <= params.on_aim_tolerance_m;
    let chosen = if on_aim(chosen) {
        chosen
    } else {
        let mut under_aim = (0..seg.segments.len()).filter(|&s| {
            let other = &seg.segments[s];
            s != chosen && on_aim(s) && background_plane(seg, &other.indices, other.centroid_m, crop, params).is_none()
        });
        nearest(&mut under_aim).unwrap_or(chosen)
    };
    Some(Target { segment: chosen, label: seg.segments[chosen].label, aim_distance_m: projected(chosen) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::segmentation::synthetic_scene::{CameraPose, GAUSSIAN_HALF_MM, Scene, Solid, orbit};
    use crate::perception::segmentation::tests::{matches, seeded_render};
    use crate::perception::segmentation::{Segment, SegmentationParams, segment};

    /// A ball of 33 mm (object 04) on a table, seen from above; the camera is moved so that the
    /// ball sits `offset_m` to the side of the optical axis (in the world x direction).
    fn ball_scene(offset_m: f32) -> (Scene, CameraPose) {
        let scene = Scene { table_z_m: Some(0.0), solids: vec![Solid::ball_on_table(offset_m, 0.0, 0.0, 0.033)] };
        (scene, orbit(Vec3::new(0.0, 0.0, 0.0165), 0.22, 65f32.to_radians(), 0.0))
    }

    fn table_and_ball_segments(scene: &Scene, pose: &CameraPose, seg: &Segmentation) -> (usize, usize) {
        let m = matches(scene, pose, seg);
        (m[0].segment.expect("table segment"), m[1].segment.expect("ball segment"))
    }

    /// [`ball_scene`] on the axis rendered with noise seed `seed` and segmented, with its table
    /// and ball segments.
    fn segmented_ball(seed: u64) -> (Segmentation, usize, usize) {
        let (scene, pose) = ball_scene(0.0);
        let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, seed), &SegmentationParams::default());
        let (table, ball) = table_and_ball_segments(&scene, &pose, &seg);
        (seg, table, ball)
    }

    #[test]
    fn aiming_near_a_small_ball_picks_it_over_the_table() {
        let crop = CropBoxParams::default();
        let params = TargetParams::default();
        for (k, offset) in [0.0f32, 0.012, 0.02, -0.02].into_iter().enumerate() {
            let (scene, pose) = ball_scene(offset);
            let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 40 + k as u64), &SegmentationParams::default());
            let (table, ball) = table_and_ball_segments(&scene, &pose, &seg);
            assert_ne!(table, ball);
            let t = select_target(&seg, &crop, &params).expect("segments exist");
            assert_eq!(t.segment, ball, "offset {offset}: chose {t:?}");
            assert_eq!(t.label, seg.segments[ball].label);
            // Whether the paper's rule alone would have failed here: the table's centroid nearer.
            let d = |s: usize| Vec2::new(seg.segments[s].centroid_m.x, seg.segments[s].centroid_m.y).length();
            if offset.abs() >= 0.02 {
                assert!(d(table) < d(ball), "offset {offset}: the paper's rule would pick the table");
            }
            assert!((t.aim_distance_m - d(ball)).abs() < 1e-6);
        }
    }

    #[test]
    fn aiming_at_empty_table_picks_the_table() {
        let (seg, table, ball) = segmented_ball(50);
        // Aim 60 mm to the side of the ball, over the table (camera frame), on the side of the
        // table's centroid (which the crop box puts near the ball: aiming the other way could
        // leave the ball's centroid the nearer one, which the paper's rule rightly picks).
        let ball_c = seg.segments[ball].centroid_m;
        let table_c = seg.segments[table].centroid_m;
        let towards_table = Vec2::new(table_c.x - ball_c.x, table_c.y - ball_c.y).try_normalize().unwrap_or(Vec2::X);
        let aim = Vec2::new(ball_c.x, ball_c.y) + 0.06 * towards_table;
        let params = TargetParams { aim_m: aim, ..TargetParams::default() };
        let t = select_target(&seg, &CropBoxParams::default(), &params).expect("segments");
        assert_eq!(t.segment, table, "{t:?}");
        // Aim at the ball itself again: the ball.
        let params = TargetParams { aim_m: Vec2::new(ball_c.x, ball_c.y), ..TargetParams::default() };
        assert_eq!(select_target(&seg, &CropBoxParams::default(), &params).expect("segments").segment, ball);
    }

    #[test]
    fn without_a_background_surface_the_paper_rule_holds() {
        // Two floating balls, no table: the one whose centroid is nearest the aim wins.
        let scene = Scene {
            table_z_m: None,
            solids: vec![
                Solid::Sphere { centre_m: Vec3::new(-0.025, 0.0, 0.0), radius_m: 0.02 },
                Solid::Sphere { centre_m: Vec3::new(0.03, 0.0, 0.0), radius_m: 0.02 },
            ],
        };
        let pose = orbit(Vec3::ZERO, 0.22, 80f32.to_radians(), 0.0);
        let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 51), &SegmentationParams::default());
        assert_eq!(seg.segments.len(), 2);
        let t = select_target(&seg, &CropBoxParams::default(), &TargetParams::default()).expect("segments");
        let d = |s: usize| Vec2::new(seg.segments[s].centroid_m.x, seg.segments[s].centroid_m.y).length();
        let expected = if d(0) < d(1) { 0 } else { 1 };
        assert_eq!(t.segment, expected);
        for s in 0..2 {
            let c = seg.segments[s].centroid_m;
            let params = TargetParams { aim_m: Vec2::new(c.x, c.y), ..TargetParams::default() };
            assert_eq!(select_target(&seg, &CropBoxParams::default(), &params).expect("segments").segment, s);
        }
    }

    #[test]
    fn the_table_is_a_background_surface_and_objects_are_not() {
        let crop = CropBoxParams::default();
        let params = TargetParams::default();
        // A ball and a standing can on a table.
        let scene = Scene {
            table_z_m: Some(0.0),
            solids: vec![Solid::ball_on_table(-0.03, 0.0, 0.0, 0.033), Solid::upright_cylinder(0.03, 0.02, 0.0, 0.053, 0.1)],
        };
        let pose = orbit(Vec3::new(0.0, 0.0, 0.03), 0.24, 50f32.to_radians(), 0.0);
        let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 53), &SegmentationParams::default());
        let m = matches(&scene, &pose, &seg);
        let is_bg = |s: usize| {
            let p = &seg.segments[s];
            background_plane(&seg, &p.indices, p.centroid_m, &crop, &params)
        };
        let table = is_bg(m[0].segment.expect("table")).expect("the table is a background surface");
        // Its normal faces the camera and is the table's normal.
        let up_in_camera = pose.world_from_camera_rot.transpose() * Vec3::Z;
        assert!(table.normal.dot(up_in_camera) > 0.99);
        assert!(is_bg(m[1].segment.expect("ball")).is_none());
        assert!(is_bg(m[2].segment.expect("can")).is_none());
        // Both objects stand in front of it by more than the clearance.
        for id in [1, 2] {
            let c = seg.segments[m[id].segment.expect("object")].centroid_m;
            assert!((c - table.point_m).dot(table.normal) > params.min_clearance_m);
        }
    }

    /// Voxel centroids on a 2 mm grid filling the square of side `side_m` centred on `centre_m`
    /// (in x and y, at its depth z).
    fn square_patch(centre_m: Vec3, side_m: f32) -> Vec<Vec3> {
        let n = (side_m / 0.002).round() as i32;
        let start = centre_m - Vec3::new(side_m / 2.0, side_m / 2.0, 0.0);
        (0..n)
            .flat_map(|i| (0..n).map(move |j| start + Vec3::new(i as f32 * 0.002 + 0.001, j as f32 * 0.002 + 0.001, 0.0)))
            .collect()
    }

    #[test]
    fn a_segment_beside_the_aim_loses_to_the_one_under_it_though_its_centroid_is_nearer() {
        // As the PCL mug aimed at (0.08, 0.06) m: the aim passes over a 60 mm object whose
        // centroid lies 27 mm from it, and beside a 10 mm segment whose centroid lies 23 mm from
        // it (the paper's choice).
        let object = square_patch(Vec3::new(0.0, 0.027, 0.25), 0.06);
        let piece = square_patch(Vec3::new(0.02, -0.012, 0.30), 0.01);
        let voxels_m: Vec<Vec3> = object.iter().chain(&piece).copied().collect();
        let n_object = object.len() as u32;
        let segments = vec![
            Segment::new(0, (n_object..voxels_m.len() as u32).collect(), &voxels_m),
            Segment::new(1, (0..n_object).collect(), &voxels_m),
        ];
        let seg = Segmentation { voxels_m, segments, ..Segmentation::default() };
        let params = TargetParams::default();
        // Centroid on the X'Y' plane.
        let xy = |s: usize| seg.segments[s].centroid_m.truncate();
        let d = |s: usize| xy(s).length();
        assert!(d(0) < d(1), "the paper's rule picks the piece: {} vs {} m", d(0), d(1));
        assert!(footprint_distance_m(&seg, &seg.segments[0].indices, params.aim_m) > params.on_aim_tolerance_m);
        let t = select_target(&seg, &CropBoxParams::default(), &params).expect("segments");
        assert_eq!(t.segment, 1, "{t:?}");
        assert!((t.aim_distance_m - d(1)).abs() < 1e-6);
        // Aimed at the piece itself, the piece.
        let at_piece = TargetParams { aim_m: xy(0), ..params };
        assert_eq!(select_target(&seg, &CropBoxParams::default(), &at_piece).expect("segments").segment, 0);
        // Aimed where neither lies (off both footprints), the paper's choice again.
        let beside = TargetParams { aim_m: Vec2::new(0.04, -0.012), ..params };
        let paper = if xy(0).distance(beside.aim_m) < xy(1).distance(beside.aim_m) { 0 } else { 1 };
        assert_eq!(select_target(&seg, &CropBoxParams::default(), &beside).expect("segments").segment, paper);
    }

    #[test]
    fn a_background_surface_under_the_aim_does_not_take_the_target_from_an_object_beside_it() {
        // Aiming 10 mm beside the ball, onto the table: the ball, as before rule 5 (the table is a
        // background surface, and the aim is near the ball).
        let (seg, table, ball) = segmented_ball(52);
        let ball_c = seg.segments[ball].centroid_m;
        let radius_m = 0.0165;
        let aim = Vec2::new(ball_c.x, ball_c.y) + Vec2::new(radius_m + 0.01, 0.0);
        let params = TargetParams { aim_m: aim, ..TargetParams::default() };
        assert!(footprint_distance_m(&seg, &seg.segments[table].indices, aim) <= params.on_aim_tolerance_m);
        assert!(footprint_distance_m(&seg, &seg.segments[ball].indices, aim) > params.on_aim_tolerance_m);
        assert_eq!(select_target(&seg, &CropBoxParams::default(), &params).expect("segments").segment, ball);
    }

    #[test]
    fn no_segments_no_target() {
        assert!(select_target(&Segmentation::default(), &CropBoxParams::default(), &TargetParams::default()).is_none());
    }
}

//! Splitting the objects off a support surface that LCCP merged them with.
//!
//! LCCP separates an object from the table it stands on at the concave crease between them
//! (Stein et al. 2014, section 3). Where the crease is not resolved (a thin object seen from low
//! elevation, objects seen from 0.3 m or more where the crease spans few supervoxels, clutter
//! touching the object) the table and the objects on it come out as one segment, and that
//! segment, cut by the crop box near its centre, is chosen as the target: the hand would
//! pre-shape for a 150 mm "box", the crop box itself. Re-segmenting on finer cells
//! ([`super::segmentation::FallbackParams`]) resolves some of these creases; this step handles
//! the rest geometrically, as tabletop segmentation does (a dominant plane, then the connected
//! clusters above it: Rusu et al., "Close-range scene segmentation and reconstruction of 3D
//! point cloud maps for mobile manipulation in domestic environments", IROS 2009, section IV).
//!
//! ## The rule
//! For a segment `S` (its 2 mm voxels; when the target reaches the crop box's faces,
//! [`super::pipeline::perceive`] tries the target and every segment within the target rule's aim
//! margin of the aim point, as the support that holds the aimed object need not be the target: a
//! far piece of the table may have the nearer centroid):
//! 1. `S` must reach at least `min_crop_faces` faces of the crop box (it extends across the
//!    scene), and at least `min_object_voxels` voxels must lie farther than `min_clearance_m`
//!    from its least-squares plane (a flat segment, the table alone, has nothing on it);
//!    otherwise nothing is done.
//! 2. RANSAC fits the dominant plane `P` of `S` (default [`RansacParams`], the seeded stream
//!    [`SUPPORT_SPLIT_STREAM`] of the frame's seed), its normal turned towards the camera.
//! 3. `S` is a support with objects on it when the voxels within `max_planar_thickness_m` of
//!    `P` hold at least `split_min_support_fraction` of `S` and reach `min_crop_faces` crop
//!    faces, and at least `min_object_voxels` voxels lie more than `min_clearance_m` in front of
//!    `P`.
//! 4. The voxels in front are grouped into 26-connected clusters on cells of the VCCS grid (4 mm,
//!    [`super::segmentation::DEFAULT_VCCS_VOXEL_M`]: a face seen at a grazing angle is sampled
//!    in depth steps of several millimetres, which 2 mm cells would cut into strips); each
//!    cluster of at least the minimum segment size becomes a new segment. The voxels within
//!    `min_clearance_m` of `P` stay in `S` (now the support alone, planar, which target selection
//!    recognises as a background surface); the rest of `S` (behind `P`, or in smaller clusters)
//!    is left out of every segment, as LCCP's small regions are.
//!
//! Why this does not split a convex object: every point of a convex solid lies on the far side
//! of the plane of any of its faces, so a box (whose face may well reach two crop faces when seen
//! close up) has no voxel in front of its dominant plane beyond the noise. On a curved solid the
//! plane with the most voxels within 3 mm is tangent to it (a plane through it keeps only the
//! thin strips where it crosses the surface), again with the solid behind it
//! (`convex_objects_and_supports_alone_are_not_split`: the best plane of a 60 mm tube lying
//! across the crop box holds 46 % of its voxels, above the default share of a quarter, and
//! nothing lies in front of it).

use glam::Vec3;

use super::crop::CropBoxParams;
use super::fit_plane::{PlaneEstimator, fit_plane, pca_plane, plane_sample_for};
use super::ransac::{PointSet, RansacParams};
use super::segmentation::{FallbackParams, Segment, Segmentation};
use super::voxel::{VoxelGridParams, voxel_adjacency, voxel_grid_indexed};
use crate::rng::SeededRng;

/// The RNG stream ([`SeededRng::fork`] of the frame's seed) of the support plane's RANSAC; the
/// three primitive fits use streams 0-2.
pub const SUPPORT_SPLIT_STREAM: u64 = 16;

/// How to split one segment into its support and the objects in front of it.
#[derive(Clone, Debug, PartialEq)]
pub struct SupportSplit {
    /// Index of the split segment in [`Segmentation::segments`].
    pub segment: usize,
    /// Its voxels that stay the support (indices into [`Segmentation::voxels_m`]; never empty:
    /// the support plane holds at least `split_min_support_fraction` of the segment).
    pub support: Vec<u32>,
    /// The voxels of each cluster in front of the support, each a new segment (never empty).
    pub objects: Vec<Vec<u32>>,
}

/// The split of segment `segment` of `seg` into the support and the clusters in front of it
/// (module docs), or `None` when that segment is not a support with objects on it. The clusters
/// are 26-connected on a grid of cells of `cluster_cell_m`, and the smallest kept has
/// `min_segment_voxels` voxels.
pub fn find_support_split(
    seg: &Segmentation,
    segment: usize,
    crop: &CropBoxParams,
    params: &FallbackParams,
    cluster_cell_m: f32,
    min_segment_voxels: u32,
    rng: &mut SeededRng,
) -> Option<SupportSplit> {
    let target = seg.segments.get(segment)?;
    let voxel = |i: u32| seg.voxels_m.get(i as usize).copied();
    if !params.spans_crop(crop, target.indices.iter().filter_map(|&i| voxel(i))) {
        return None;
    }
    let indices: Vec<u32> =
        target.indices.iter().copied().filter(|&i| voxel(i).is_some_and(|p| p.is_finite())).collect();
    let points: Vec<Vec3> = indices.iter().filter_map(|&i| voxel(i)).collect();
    // A segment with fewer than `min_object_voxels` voxels farther than `min_clearance_m` from
    // its least-squares plane has no object on it (the table alone, every frame it is a segment
    // of its own; the count, not the farthest voxel, as noise tails reach the clearance): no
    // RANSAC needed.
    let flat = pca_plane(points.iter().copied()).is_none_or(|p| {
        let off = points.iter().filter(|&&q| p.signed_distance_m(q).abs() > params.min_clearance_m).count();
        (off as u32) < params.min_object_voxels
    });
    if flat {
        return None;
    }
    let normals: Vec<Vec3> =
        indices.iter().map(|&i| seg.normals.get(i as usize).copied().unwrap_or(Vec3::NAN)).collect();
    let data = PointSet::new(&points, &normals)?;
    let pool: Vec<usize> = (0..points.len()).collect();
    let estimator = PlaneEstimator::free().with_sample(plane_sample_for(&data, &pool));
    let plane = fit_plane(&data, &pool, &estimator, &RansacParams::default(), rng)?.model;
    // Positive towards the camera at the origin (whose signed distance is the offset).
    let side = if plane.offset_m >= 0.0 { 1.0 } else { -1.0 };
    let height_m: Vec<f32> = points.iter().map(|&p| side * plane.signed_distance_m(p)).collect();
    let on_plane = |h: f32| h.abs() <= params.max_planar_thickness_m;
    let on = height_m.iter().filter(|&&h| on_plane(h)).count();
    if (on as f32) < params.split_min_support_fraction * points.len() as f32
        || !params.spans_crop(crop, points.iter().zip(&height_m).filter(|(_, h)| on_plane(**h)).map(|(p, _)| *p))
    {
        return None;
    }
    let front: Vec<usize> = (0..points.len()).filter(|&k| height_m[k] > params.min_clearance_m).collect();
    if (front.len() as u32) < params.min_object_voxels {
        return None;
    }
    let clusters =
        clusters_of(&front.iter().map(|&k| points[k]).collect::<Vec<_>>(), cluster_cell_m, min_segment_voxels);
    if clusters.is_empty() {
        return None;
    }
    let support: Vec<u32> =
        indices.iter().zip(&height_m).filter(|(_, h)| h.abs() <= params.min_clearance_m).map(|(&i, _)| i).collect();
    if support.is_empty() {
        // Only with `split_min_support_fraction = 0`: an empty segment would have its centroid at
        // the origin, on the camera axis.
        return None;
    }
    let objects = clusters.iter().map(|c| c.iter().map(|&k| indices[front[k as usize]]).collect()).collect();
    Some(SupportSplit { segment, support, objects })
}

impl SupportSplit {
    /// `seg` with the split applied (taken and given back, not copied): the segment keeps its
    /// label and holds the support, each object becomes a segment with the next free label (so
    /// labels stay increasing), the segment's other voxels are in no segment, and
    /// [`Segmentation::support_split`] is set. A split of a segment that `seg` does not have
    /// leaves `seg` unchanged.
    pub fn apply(self, mut seg: Segmentation) -> Segmentation {
        let Some(old) = seg.segments.get(self.segment) else { return seg };
        let label = old.label;
        for &i in &old.indices {
            if let Some(l) = seg.voxel_labels.get_mut(i as usize) {
                *l = u32::MAX;
            }
        }
        let mut next_label = seg.segments.iter().map(|s| s.label).max().map_or(0, |l| l.saturating_add(1));
        let first_new = seg.segments.len();
        seg.segments[self.segment] = Segment::new(label, self.support, &seg.voxels_m);
        for object in self.objects {
            let s = Segment::new(next_label, object, &seg.voxels_m);
            seg.segments.push(s);
            next_label = next_label.saturating_add(1);
        }
        let Segmentation { segments, voxel_labels, .. } = &mut seg;
        for s in std::iter::once(&segments[self.segment]).chain(&segments[first_new..]) {
            for &i in &s.indices {
                if let Some(l) = voxel_labels.get_mut(i as usize) {
                    *l = s.label;
                }
            }
        }
        seg.support_split = true;
        seg
    }
}

/// The 26-connected clusters (on the grid of edge `cell_m`) of `points_m` with at least
/// `min_points` points, each as indices into `points_m`, in order of their first point.
fn clusters_of(points_m: &[Vec3], cell_m: f32, min_points: u32) -> Vec<Vec<u32>> {
    let (grid, voxel_of) = voxel_grid_indexed(points_m, &VoxelGridParams { leaf_m: cell_m });
    let adjacency = voxel_adjacency(&grid);
    let mut cluster_of_voxel = vec![u32::MAX; grid.len()];
    let mut count = 0u32;
    let mut stack: Vec<u32> = Vec::new();
    for start in 0..grid.len() {
        if cluster_of_voxel[start] != u32::MAX {
            continue;
        }
        cluster_of_voxel[start] = count;
        stack.push(start as u32);
        while let Some(v) = stack.pop() {
            for &w in adjacency.of(v as usize) {
                if cluster_of_voxel[w as usize] == u32::MAX {
                    cluster_of_voxel[w as usize] = count;
                    stack.push(w);
                }
            }
        }
        count += 1;
    }
    let mut members = vec![Vec::new(); count as usize];
    let mut order = Vec::new();
    for (p, &v) in voxel_of.iter().enumerate() {
        if let Some(&c) = cluster_of_voxel.get(v as usize) {
            if members[c as usize].is_empty() {
                order.push(c);
            }
            members[c as usize].push(p as u32);
        }
    }
    order
        .into_iter()
        .map(|c| std::mem::take(&mut members[c as usize]))
        .filter(|m| m.len() as u32 >= min_points)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::lccp::LccpParams;
    use crate::perception::segmentation::synthetic_scene::{
        CameraPose, GAUSSIAN_HALF_MM, Scene, Solid, nearest_surface, orbit,
    };
    use crate::perception::segmentation::tests::seeded_render;
    use crate::perception::segmentation::{SegmentationParams, segment};
    use crate::perception::target::{TargetParams, select_target};

    /// LCCP that calls every connection convex: whatever touches is one segment.
    fn merging_params() -> SegmentationParams {
        let d = SegmentationParams::default();
        SegmentationParams {
            lccp: LccpParams {
                concavity_tolerance_rad: std::f32::consts::PI,
                smoothness_check: false,
                use_sanity_criterion: false,
                ..d.lccp
            },
            ..d
        }
    }

    fn split(seg: &Segmentation, segment: usize, seed: u64) -> Option<Segmentation> {
        let p = SegmentationParams::default();
        let mut rng = SeededRng::new(seed).fork(SUPPORT_SPLIT_STREAM);
        find_support_split(seg, segment, &p.crop, &p.fallback, p.vccs_voxel_m, p.lccp.min_segment_voxels, &mut rng)
            .map(|plan| plan.apply(seg.clone()))
    }

    /// Voxels of segment `s` on surface `id` (0 = table, k + 1 = solid k), and `id`'s voxels.
    fn on_surface(scene: &Scene, pose: &CameraPose, seg: &Segmentation, s: usize, id: i32) -> (usize, usize) {
        let of = |p: Vec3| nearest_surface(scene, pose, p) == id;
        let inside = seg.segments[s].indices.iter().filter(|&&i| of(seg.voxels_m[i as usize])).count();
        (inside, seg.voxels_m.iter().filter(|&&p| of(p)).count())
    }

    #[test]
    fn a_box_merged_with_the_table_is_split_off_it_and_becomes_the_target() {
        let scene = Scene {
            table_z_m: Some(0.0),
            solids: vec![Solid::box_on_table(0.0, 0.0, 0.0, Vec3::new(0.04, 0.06, 0.03), 0.3)],
        };
        let crop = CropBoxParams::default();
        for (k, elevation_deg) in [30.0f32, 45.0, 60.0].into_iter().enumerate() {
            let pose = orbit(Vec3::new(0.0, 0.0, 0.015), 0.22, elevation_deg.to_radians(), 0.2);
            let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 60 + k as u64), &merging_params());
            let merged = select_target(&seg, &crop, &TargetParams::default()).expect("a target").segment;
            let (box_in_merged, box_total) = on_surface(&scene, &pose, &seg, merged, 1);
            assert!(box_in_merged as f32 >= 0.9 * box_total as f32, "{elevation_deg} deg: the box is not merged");
            let (table_in_merged, _) = on_surface(&scene, &pose, &seg, merged, 0);
            assert!(table_in_merged > box_in_merged, "{elevation_deg} deg: the table is not merged");

            let out = split(&seg, merged, 1).unwrap_or_else(|| panic!("{elevation_deg} deg: not split"));
            assert!(out.support_split);
            let target = select_target(&out, &crop, &TargetParams::default()).expect("a target").segment;
            let (box_in_target, _) = on_surface(&scene, &pose, &out, target, 1);
            let n = out.segments[target].indices.len();
            assert!(
                box_in_target as f32 >= 0.95 * n as f32,
                "{elevation_deg} deg: target {box_in_target} of {n} on the box"
            );
            assert!(
                box_in_target as f32 >= 0.7 * box_total as f32,
                "{elevation_deg} deg: {box_in_target} of {box_total} box voxels"
            );
            // Labels stay unique and increasing, and every voxel's label names its segment.
            assert!(out.segments.windows(2).all(|w| w[0].label < w[1].label));
            for s in &out.segments {
                assert!(s.indices.iter().all(|&i| out.voxel_labels[i as usize] == s.label));
            }
            // The same seed gives the same split.
            assert_eq!(split(&seg, merged, 1), Some(out));
        }
    }

    #[test]
    fn convex_objects_and_supports_alone_are_not_split() {
        let crop = CropBoxParams::default();
        let params = SegmentationParams::default();
        let views = [
            // A 300 x 300 x 100 mm box seen from above at 0.2 m: its top face fills the crop box.
            (
                Scene {
                    table_z_m: None,
                    solids: vec![Solid::box_on_table(0.0, 0.0, 0.0, Vec3::new(0.3, 0.3, 0.1), 0.3)],
                },
                orbit(Vec3::new(0.0, 0.0, 0.1), 0.2, 75f32.to_radians(), 0.0),
            ),
            // The same box aimed at its top front edge from 35 deg: two faces, across the crop box.
            (
                Scene {
                    table_z_m: None,
                    solids: vec![Solid::box_on_table(0.0, 0.0, 0.0, Vec3::new(0.3, 0.3, 0.1), 0.0)],
                },
                orbit(Vec3::new(0.0, -0.15, 0.1), 0.2, 35f32.to_radians(), 0.0),
            ),
            // A 60 mm tube lying across the crop box.
            (
                Scene {
                    table_z_m: None,
                    solids: vec![Solid::Cylinder {
                        base_m: Vec3::new(-0.2, 0.0, 0.03),
                        axis: Vec3::X,
                        radius_m: 0.03,
                        height_m: 0.4,
                    }],
                },
                orbit(Vec3::new(0.0, 0.0, 0.03), 0.2, 60f32.to_radians(), 0.0),
            ),
            // An empty table.
            (Scene { table_z_m: Some(0.0), solids: vec![] }, orbit(Vec3::ZERO, 0.25, 60f32.to_radians(), 0.0)),
        ];
        for (k, (scene, pose)) in views.iter().enumerate() {
            let seg = segment(&seeded_render(scene, pose, GAUSSIAN_HALF_MM, 70 + k as u64), &params);
            let target = select_target(&seg, &crop, &TargetParams::default()).expect("a target").segment;
            let faces =
                crop.faces_reached(seg.segments[target].indices.iter().map(|&i| seg.voxels_m[i as usize]), 0.004);
            assert!(faces >= 2, "view {k}: the target reaches {faces} crop faces, the test needs 2");
            assert!(split(&seg, target, 1).is_none(), "view {k} was split");
        }
    }

    #[test]
    fn an_object_inside_the_crop_box_is_left_alone_and_bad_input_gives_none() {
        let scene = Scene { table_z_m: Some(0.0), solids: vec![Solid::ball_on_table(0.0, 0.0, 0.0, 0.065)] };
        let pose = orbit(Vec3::new(0.0, 0.0, 0.0325), 0.22, 60f32.to_radians(), 0.0);
        let seg = segment(&seeded_render(&scene, &pose, GAUSSIAN_HALF_MM, 80), &SegmentationParams::default());
        let ball = (0..seg.segments.len()).max_by_key(|&s| on_surface(&scene, &pose, &seg, s, 1).0).expect("segments");
        assert!(split(&seg, ball, 1).is_none());
        assert!(split(&seg, seg.segments.len(), 1).is_none(), "no such segment");
        assert!(split(&Segmentation::default(), 0, 1).is_none(), "empty");
        let mut nan = seg.clone();
        nan.voxels_m.iter_mut().for_each(|p| *p = Vec3::NAN);
        assert!(split(&nan, 0, 1).is_none(), "all NaN");
    }
}
